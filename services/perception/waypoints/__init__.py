"""Waypoint predictors: a weight-free geometric one and a learned CWP-style one, behind one interface."""

"""Fitting the CWP-style waypoint predictor and measuring it against the nav graph."""

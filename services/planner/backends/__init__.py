"""Planner backends, one per kind of reasoner, chosen by configuration."""

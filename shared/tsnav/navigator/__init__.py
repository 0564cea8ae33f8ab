"""The navigator: the three-step loop as a client of the sim, perception, planner and judge services."""

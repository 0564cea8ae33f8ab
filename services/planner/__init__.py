"""The planner service: look forward (instruction to sub-goals) and look now (the next waypoint)."""

"""The perception service: candidate waypoints from the RGB-D panorama, a view and description each."""

"""Fitting and measuring perception's models from generated houses: the segmenter, the tagger and the
waypoint predictor. Training renders houses with the sim's world and reads the splits, so it lives here,
above the services, and the perception service holds only what it runs."""

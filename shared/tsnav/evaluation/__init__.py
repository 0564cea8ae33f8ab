"""Evaluating the navigator: an episode run and scored, a split run resumably over N workers,
the VLN-CE metrics and the reports."""

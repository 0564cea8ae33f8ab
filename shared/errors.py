"""Errors that describe a user's mistake: the CLI prints them as one line, without a traceback."""


class UserError(Exception):
    """Something the user asked for cannot be done as asked (a bad seed, pose, split or file)."""

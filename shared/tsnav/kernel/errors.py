"""Errors that describe a user's mistake: the CLI prints them as one line, without a traceback."""

import re


class UserError(Exception):
    """Something the user asked for cannot be done as asked (a bad seed, pose, split or file)."""


def zenoh_message(exc: Exception) -> str:
    """Zenoh's error text without the Rust source location it appends (`… at src/x.rs:12.`)."""
    return re.sub(r"\s+at \S+\.rs:\d+\.?\s*$", "", str(exc)).strip()

"""tsnav: Three-Step Nav."""

__version__ = "0.1.0"

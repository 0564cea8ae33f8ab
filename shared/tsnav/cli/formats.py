"""The `--format` choices the commands share, so each output style has one name everywhere."""

from enum import StrEnum


class TableFormat(StrEnum):
    """A rich table for people, or JSON for tools."""

    table = "table"
    json = "json"


class LineFormat(StrEnum):
    """One text line a message, or one JSON object a line (tap's streams)."""

    text = "text"
    json = "json"

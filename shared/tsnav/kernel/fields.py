"""`setting(help, default)`: a configuration field with its help text, for every section's dataclass.

Its own module, not tsnav.kernel.config, because that module loads the sections' dataclasses through
entry points when it is imported: a section importing it back would be a cycle.
"""

from __future__ import annotations

from dataclasses import MISSING, field
from typing import Any


def setting(text: str, default: Any = MISSING, **kw: Any) -> Any:
    """A dataclass field whose help `tsnav config show` and docs/CONFIGURATION.md print."""
    return field(default=default, metadata={"help": text}, **kw)

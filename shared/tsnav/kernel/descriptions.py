"""The grammar of a candidate's description: perception's describers write it, the navigator and the
rules reasoner read it back. One home, so that the writers and the readers agree (docs/PROTOCOL.md).

    a doorway into a kitchen 2.3 m slightly left; a white sofa 3.1 m ahead; a lamp 4.0 m left
    1.5 m ahead in the bedroom; a bed 2.0 m ahead

The first part is the way itself: the doorway it leads into when another room fills it, else its
distance and direction in the agent's room (or bare, when no room is known). The objects seen towards
it follow, nearest direction first as the describer ranks them.
"""

from __future__ import annotations

import math
import re
from collections.abc import Sequence
from typing import Protocol

from tsnav.kernel.protocol import wrap

DOORWAY_RE = re.compile(r"doorway into an? ([a-z ]+?) (\d+(?:\.\d+)?) m")


class Seen(Protocol):
    """An object as a description names it."""

    name: str
    heading: float
    distance: float


def article(word: str) -> str:
    """The indefinite article for `word`: `an` before a vowel, else `a`."""
    return "an" if word[:1].lower() in "aeiou" else "a"


def heading_word(heading: float) -> str:
    """A clockwise-positive relative heading (radians) in words."""
    deg = math.degrees(wrap(heading))
    a = abs(deg)
    side = "right" if deg > 0 else "left"
    if a < 15:
        return "ahead"
    if a < 45:
        return f"slightly {side}"
    if a < 135:
        return side
    if a < 165:
        return f"behind {side}"
    return "behind"


def description(
    heading: float,
    distance: float,
    seen: Sequence[Seen],
    here: str | None,
    leads: tuple[str, float] | None,
) -> str:
    """The text for a way at `heading`, `distance` m off, with the objects `seen` towards it, in the
    room `here`, leading into the room and distance `leads` (None: it stays in this room)."""
    if leads is not None:
        room, d = leads
        parts = [f"a doorway into {article(room)} {room} {d:.1f} m {heading_word(heading)}"]
    elif here is not None:
        parts = [f"{distance:.1f} m {heading_word(heading)} in the {here}"]
    else:
        parts = [f"{distance:.1f} m {heading_word(heading)}"]
    parts += [f"{article(o.name)} {o.name} {o.distance:.1f} m {heading_word(o.heading)}" for o in seen]
    return "; ".join(parts)


def doorway(text: str) -> tuple[str, float] | None:
    """The room and distance of the doorway a description (any case) names first, if it names one."""
    found = DOORWAY_RE.search(text.lower())
    return (found.group(1), float(found.group(2))) if found else None

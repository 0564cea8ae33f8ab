"""The history lines the navigator writes for look now, and what a reasoner may read back from them.

The history is text because an MLLM reads it as text; this module is its grammar, so the writer (the
navigator loop) and the readers (the rules reasoner) agree. docs/PROTOCOL.md lists the line forms:

    began sub-instruction 3: 'Turn right and stop at the sink.'      (again, after a backtrack)
    step 7: turned 90° right and went 1.5 m towards <description>
    step 8: went straight 2.0 m towards <description>
    step 9: no way on; turned 180° around
    looked around from step 9: beyond <way>: <description>; …
    stayed at step 10: <why the sub-goal is done where the agent stands>
    passed at step 11: a doorway on the left into a bedroom

The same goes for the notes the navigator appends to a candidate's description (`visited`, `tried`,
`remembered_doorway`): what the agent's own odometry and earlier descriptions tell about that way, with
how often a way was walked or abandoned, so a reader can tell a second pass from a fourth.

A sub-instruction's turn ("turn right and stop at the sink") is made once: the turns logged since its
`began` line say whether it has been. The last step line also says what the agent walked towards and how
far, so a reader can tell how near a landmark described there now is (`last_step`).
"""

from __future__ import annotations

import math
import re
from collections.abc import Sequence
from dataclasses import dataclass

from tsnav.kernel.descriptions import article

BEGAN = "began sub-instruction"
LOOKED_AROUND = "looked around from step"  # the agent came back to where it stood
STAYED = "stayed at step"  # look now found the sub-goal done where the agent stands: no move
PASSED = "passed at step"  # a step walked by a doorway the agent had seen, without going through it
WENT_BACK = "went back to where step"  # a backtrack: the agent stands where that step ended
VISITED = "been here before"  # the candidate's waypoint is a viewpoint the agent stood at
TRIED = "tried before and went back: not this way"  # a backtrack abandoned the way from here
_TRIES = re.compile(rf"{re.escape(TRIED)}(?: \((\d+) times\))?")
_VISITS = re.compile(rf"{re.escape(VISITED)}(?: \((\d+) times\))?")
# a remembered doorway's note (`remembered_doorway`): the room, and the metres by the way walked if given
REMEMBERED_RE = re.compile(r"towards the doorway into an? ([a-z ]+?) seen before(?:, (\d+(?:\.\d+)?) m\b)?")
_BEGAN_LINE = re.compile(rf"^{BEGAN} \d+(?: again)?: '(.*)'$")
_PASSED_LINE = re.compile(rf"^{PASSED} \d+: a doorway on the (left|right) into an? ([a-z ]+)$")
_TURNED = re.compile(r"\bturned (\d+(?:\.\d+)?)° (left|right|around)\b")
_STEP = re.compile(
    r"^step \d+: (?:turned (\d+(?:\.\d+)?)° (left|right) and went|went straight) (\d+(?:\.\d+)?) m towards "
    r"(.*?)(?: \(blocked on the way\))?$"
)


@dataclass(frozen=True)
class Step:
    """The move a step line records: the turn (radians, clockwise-positive), the metres walked, and the
    description of the way taken as it was seen before the turn."""

    turn: float
    metres: float
    towards: str


def began(number: int, text: str, again: bool = False) -> str:
    """The line that opens sub-instruction `number` (1-based)."""
    return f"{BEGAN} {number}{' again' if again else ''}: '{text}'"


def sub_instructions_begun(history: Sequence[str]) -> list[str]:
    """The texts of the sub-instructions the history's `began` lines open, oldest first."""
    return [m.group(1) for line in history if (m := _BEGAN_LINE.match(line))]


def _counted(note: str, times: int) -> str:
    return note if times <= 1 else f"{note} ({times} times)"


def _count(pattern: re.Pattern[str], text: str) -> int:
    found = pattern.search(text)
    return 0 if found is None else int(found.group(1) or 1)


def visited(times: int) -> str:
    """The note on a candidate whose waypoint the agent has stood at `times` times: a way walked over and
    over is a loop, and the count lets a reader tell a second pass from a fourth."""
    return _counted(VISITED, times)


def tried(times: int) -> str:
    """The note on a candidate along the first step of a way that a backtrack abandoned `times` times."""
    return _counted(TRIED, times)


def tries(text: str) -> int:
    """How often a note says a candidate's way was tried and abandoned (0 when it says nothing)."""
    return _count(_TRIES, text)


def visits(text: str) -> int:
    """How often a note says the agent stood at a candidate's waypoint (0 when it says nothing)."""
    return _count(_VISITS, text)


def remembered_doorway(room: str, distance: float | None = None, via: str | None = None) -> str:
    """The note on a candidate that sets off towards a doorway into `room` described earlier: `distance`
    m away by the way walked, or through `via`, the room this candidate leads into on the way there."""
    note = f"towards the doorway into {article(room)} {room} seen before"
    return f"{note}, through the {via}" if via else f"{note}, {distance:.1f} m"


def turn_phrase(heading: float) -> str:
    """How a move towards `heading` (radians, clockwise-positive) reads: 'turned 35° left and went'."""
    deg = math.degrees(heading)
    if abs(deg) < 10:
        return "went straight"
    return f"turned {abs(deg):.0f}° {'right' if deg > 0 else 'left'} and went"


def turns_since_began(history: Sequence[str]) -> list[float] | None:
    """The turns (radians, clockwise-positive, oldest first) of the steps since the last `began` line;
    None when the history holds no `began` line (it may have been cut)."""
    turns: list[float] = []
    for line in reversed(history):
        if line.startswith(BEGAN):
            return turns[::-1]
        if line.startswith("step "):
            found = _TURNED.search(line)
            if found is None:
                turns.append(0.0)
            else:
                side = {"left": -1.0, "right": 1.0, "around": 1.0}[found.group(2)]
                turns.append(side * math.radians(float(found.group(1))))
    return None


def steps_since_began(history: Sequence[str]) -> list[Step]:
    """The walks logged since the last `began` line, oldest first (turn-only and dead-end lines carry no
    walk and are left out); all walks in the history when it holds no `began` line."""
    steps: list[Step] = []
    for line in reversed(history):
        if line.startswith(BEGAN):
            break
        if (step := _parse_step(line)) is not None:
            steps.append(step)
    return steps[::-1]


def recent_steps(history: Sequence[str], n: int) -> list[Step]:
    """The last `n` walks of the history, oldest first, across sub-goals, up to the last backtrack line
    (``WENT_BACK``: a backtrack leaves the agent where those walks began, not where they ended)."""
    steps: list[Step] = []
    for line in reversed(history):
        if len(steps) == n or line.startswith(WENT_BACK):
            break
        if (step := _parse_step(line)) is not None:
            steps.append(step)
    return steps[::-1]


def _parse_step(line: str) -> Step | None:
    found = _STEP.match(line)
    if found is None:
        return None
    side = {"left": -1.0, "right": 1.0, None: 0.0}[found.group(2)]
    turn = side * math.radians(float(found.group(1) or 0.0))
    return Step(turn, float(found.group(3)), found.group(4))


def passed_doorway(number: int, side: str, room: str) -> str:
    """The line for a step (`number`) that walked by a doorway into `room` on its `side` (left/right)."""
    return f"{PASSED} {number}: a doorway on the {side} into {'an' if room[:1] in 'aeiou' else 'a'} {room}"


def doorways_passed(history: Sequence[str]) -> list[tuple[str, str]]:
    """(side, room) of each doorway walked by since the last `began` line, oldest first: what "the second
    door on the left" counts."""
    out: list[tuple[str, str]] = []
    for line in reversed(history):
        if line.startswith(BEGAN):
            break
        if found := _PASSED_LINE.match(line):
            out.append((found.group(1), found.group(2)))
    return out[::-1]


def last_step(history: Sequence[str]) -> Step | None:
    """The step that brought the agent where it stands: the last step line, looking past `began`,
    look-around and stayed lines (none leaves the agent elsewhere); None when a backtrack or a dead end
    came after it, or the history holds no step."""
    for line in reversed(history):
        if line.startswith((BEGAN, LOOKED_AROUND, STAYED, PASSED)):
            continue
        return _parse_step(line)
    return None

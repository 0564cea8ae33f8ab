"""Rules "look backward" backend: audit the replay against the sub-instructions, offline.

A transparent, deterministic judge for offline runs and tests (not an LLM). It reads only the
``BackwardRequest``: the finished sub-instructions, the current one and its landmarks, and the replay (what
was described at each visited viewpoint, the room, the distance walked and the turn made). It answers the
paper's two questions and picks one of the four meta-abilities:

1. ``followed_in_order`` — for each finished sub-instruction with landmarks, the first replay step where one
   of them was seen; the order holds when those steps never go down.
2. ``missed`` — landmarks of finished sub-instructions never seen, and a required turn never made; the
   last ``BACK_IN_STEPS`` steps in a room a finished one said to leave (and no later one entered again)
   are reported there but not undone.

Decision, first rule that fires:

- backtrack — counting only the steps taken on the current sub-instruction (``sub_goal``; all steps
  when the replay does not say): the agent is still (last ``STUCK_STEPS`` steps) in a room the current
  sub-instruction says to leave, having come into it on this sub-goal (when the sub-goal began in that
  room, going back to where it began undoes nothing: stay, and look on for the way out); the current
  landmark was seen on this sub-goal and then lost for ``LOST_STEPS`` steps (walked past it and away) —
  unless it is a landmark to walk by ("head past the sofa"): then walking on past it is what was asked,
  and the answer is continue; the current sub-instruction's one turn (not "left … right", not "turn
  left at X", not "the lamp on your left") is opposite to every clear turn of its last steps, and the
  room it sends the agent to (into, or out of) is not reached yet — once it is, the way the agent
  turned was the way there; a room to reach not reached, the agent has left the room the sub-goal
  began in for one no sub-instruction names and no route crosses (``PASSAGES``);
- continue — "turn left at X": a step of this sub-goal made the turn where X was within ``NEAR_M``;
  the current landmark (or its target room) is in the last ``RECENT_STEPS`` steps, within
  ``NEAR_M`` (when the description gives a distance; what was walked towards counts from where the
  walk ended); a bare turn that was made;
- stay — the landmark is in the last steps but farther than ``NEAR_M``;
- continue, with a low confidence — the landmark was never seen in ``WANDER_STEPS`` or more steps on
  this sub-goal (going back would only spend more path: the look-around it may turn into is cheaper);
- look_around — the landmark was never seen in fewer steps and nothing contradicts (confidence at most 5).

Confidence (0..10) rises with close, recent evidence and an in-order audit, and falls with missed landmarks.
"""

from __future__ import annotations

import itertools
import math
import re
from collections.abc import Sequence
from dataclasses import dataclass

from tsnav.kernel.descriptions import DOORWAY_RE
from tsnav.llm.schemas import BackwardAnswer
from tsnav.llm.stages import BackwardRequest, ReplayStep
from tsnav.services.planner.backends.rules_forward import landmarks as text_landmarks
from tsnav.services.planner.backends.rules_now import (
    BEYOND,
    HEAD_MATCH,
    TURN_MIN_DEG,
    TURN_SEARCH_STEPS,
    Direction,
    Similarity,
    after_walking,
    all_landmarks,
    colour_factor,
    described_bearings,
    described_names,
    destinations,
    direction_of,
    is_description,
    is_room,
    lexical_similarity,
    names_another,
    room_goals,
    sort_marks,
    turns_at_landmark,
    walks_by,
    without_emphasis,
)

RECENT_STEPS = 2
# rooms a route crosses without naming them: halls, and the living room most houses open onto
PASSAGES = ("hallway", "corridor", "living room")
DOOR_CROSSED_M = 1.0  # a step this far past a doorway it walked towards stood beyond the room it opens on
DOOR_NAMES = ("doorway", "door")  # what a landmark may call a doorway the replay describes
LOST_STEPS = 3
STUCK_STEPS = 3
NEAR_M = 3.0
AT_LANDMARK_TRIES = 3  # steps at a landmark on its sub-goal after which a turn not seen is let go
# steps on a sub-goal without ever seeing its landmark: going on beats going back (as many as look now
# walks a turn at an unseen landmark before letting it go, so that the audit then agrees)
WANDER_STEPS = TURN_SEARCH_STEPS
BACK_IN_STEPS = 2  # steps in a room the plan left before the judge calls it a return there


def _seen_names(step: ReplayStep) -> list[tuple[str, float | None]]:
    """(name, distance or None) of what a replay step shows: its objects, rooms and description parts.
    The description was seen before the step's walk, so a part that gives its bearing counts from where
    the walk ended ("went 3.0 m towards a painting 3.9 m ahead": the painting is about 0.9 m off), unless
    the objects measured around the viewpoint give its distance from there."""
    seen = step.seen.split(BEYOND, 1)[0]
    walked = {
        n: after_walking(d, b, math.radians(step.turn_deg), step.distance_m)
        for n, d, b in described_bearings(seen)
    }
    out = [(n, walked.get(n, d)) for n, d in described_names(seen)]
    # "a doorway into a kitchen 1.5 m right" shows a doorway as well as the kitchen
    out += [
        (w, walked.get(m.group(1), float(m.group(2)))) for m in DOORWAY_RE.finditer(seen) for w in DOOR_NAMES
    ]
    # what was around where the agent stood ("a white sofa 1.2 m", or a bare name) was measured there: it
    # beats the estimate from a description seen before the walk
    around = {n: d for o in step.objects for n, d in (described_names(o) or [(o.lower(), None)])}
    out = [(n, d if around.get(n) is None else around[n]) for n, d in out]
    named = {n for n, _ in out}
    out += [(n, d) for n, d in around.items() if n not in named]
    if step.room:
        out.append((step.room.lower(), 0.0))
    return out


def _matches(mark: str, name: str, similarity: Similarity) -> bool:
    """A sighting of ``mark``: the same concept, or a shared head noun ("a grey side table" for "the hall
    table"), as look now scores it. A stricter judge than look now disputes every landmark look now walked
    to by its head noun and sends the agent searching for the exact name it may never see."""
    return similarity(mark, name) >= HEAD_MATCH and colour_factor(mark, name) >= 1.0


def _sightings(
    marks: Sequence[str], replay: Sequence[ReplayStep], similarity: Similarity
) -> list[tuple[int, float | None]]:
    """(step index, distance or None) of every step where one of ``marks`` shows."""
    out = []
    for i, step in enumerate(replay):
        hits = [d for n, d in _seen_names(step) for m in marks if _matches(m, n, similarity)]
        if hits:
            known = [d for d in hits if d is not None]
            out.append((i, min(known) if known else None))
    return out


def _in_room(mark: str, step: ReplayStep, similarity: Similarity) -> bool:
    return bool(step.room) and similarity(mark, step.room) >= 0.99  # type: ignore[arg-type]


def _changed_room(prev: ReplayStep, step: ReplayStep, similarity: Similarity) -> bool:
    """`step` walked from one known room into another."""
    return bool(prev.room and step.room) and similarity(prev.room, step.room) < 0.99  # type: ignore[arg-type]


def _walked_through(mark: str, step: ReplayStep, similarity: Similarity) -> bool:
    """`step` went through the doorway into the ``mark`` room that its view showed, and beyond it: the
    room was crossed (a waypoint past a narrow hall's doorway stands in the room across the hall)."""
    return any(
        similarity(mark, m.group(1)) >= 0.99 and step.distance_m >= float(m.group(2)) + DOOR_CROSSED_M
        for m in DOORWAY_RE.finditer(step.seen.lower())
    )


def _along(text: str, room: str) -> bool:
    """ "Down the hallway", "along the corridor": a walk along the room's length, not across it."""
    return (
        re.search(
            rf"\b(?:down|along|up|the length of)\s+(?:the\s+|this\s+|that\s+)?{re.escape(room)}\b",
            text.lower(),
        )
        is not None
    )


def _strayed(room: str, began_in: str | None, texts: Sequence[str], similarity: Similarity) -> bool:
    """The agent walked out of the room the sub-goal began in into ``room``, which no sub-instruction so
    far names and no route needs to cross: a wrong turn (the bathroom on the way to the bedroom), undone
    by going back rather than searched onwards from."""
    named = [m for text in texts for m in all_landmarks(text, ()) if is_room(m)]
    return (
        began_in is not None
        and similarity(room, began_in) < 0.99
        and not any(similarity(m, room) >= 0.99 for m in named)
        and not any(similarity(room, p) >= 0.99 for p in PASSAGES)
    )


def _audit(
    finished: Sequence[str], replay: Sequence[ReplayStep], similarity: Similarity
) -> tuple[bool, str, list[str]]:
    """(in order, the answer to question 1, what was missed)."""
    firsts: list[tuple[str, int]] = []
    missed: list[str] = []
    for text in finished:
        marks = list(text_landmarks(text))
        if not marks:
            continue
        seen = _sightings(marks, replay, similarity)
        if seen:
            firsts.append((text, seen[0][0]))
        else:
            missed.append(f"'{marks[-1]}' of '{text}' never seen")
    order = [i for _, i in firsts]
    in_order = all(a <= b for a, b in itertools.pairwise(order))
    if not finished:
        answer = "Nothing is finished yet."
    elif not firsts:
        answer = "No landmark of the finished sub-instructions shows in the replay, so the order cannot be checked."
    else:
        steps = ", ".join(f"'{t}' at step {i}" for t, i in firsts)
        answer = ("Yes, in order: " if in_order else "No, out of order: ") + steps + "."
    return in_order, answer, missed


def _turned(replay: Sequence[ReplayStep], target: float) -> bool:
    """Whether one of the steps turned the way `target` (radians, clockwise-positive) asks."""
    want = math.degrees(target)
    return any(
        (
            abs(s.turn_deg) >= 135
            if abs(want) > 135
            else s.turn_deg * want > 0 and abs(s.turn_deg) >= TURN_MIN_DEG
        )
        for s in replay
    )


def _turned_at(
    marks: Sequence[str], replay: Sequence[ReplayStep], start: int, target: float, similarity: Similarity
) -> int | None:
    """Index of the last step from ``start`` on that turned the way ``target`` asks where one of
    ``marks`` was within ``NEAR_M``: in the description seen where the turn was made (the step's own, as
    it was seen before its walk), or where the walk before it ended. "Turn right at the painting" is done
    there, however far the walk after the turn took the agent from the painting."""
    for j in range(len(replay) - 1, start - 1, -1):
        if not _turned([replay[j]], target):
            continue
        near = described_names(replay[j].seen.split(BEYOND, 1)[0]) + (_seen_names(replay[j - 1]) if j else [])
        if any(d is not None and d <= NEAR_M and _matches(m, n, similarity) for n, d in near for m in marks):
            return j
    return None


def _turns(replay: Sequence[ReplayStep]) -> list[float]:
    return [s.turn_deg for s in replay if abs(s.turn_deg) >= TURN_MIN_DEG]


@dataclass
class _Trail:
    """What the audit reads from the plan and the replay: the current sub-goal's landmarks and way, this
    sub-goal's own steps, and what the finished ones followed or missed (``missed`` grows rule by rule)."""

    request: BackwardRequest
    similarity: Similarity
    followed: str
    missed: list[str]
    bonus: int  # added to each confidence: the finished sub-goals in order, few missed
    marks: list[str]
    enter: list[str]
    leave: list[str]
    objects: list[str]
    targets: list[str]  # what should show: the object landmarks, else any landmark not left
    direction: Direction | None
    current: int  # the current sub-goal's index
    mine: list[ReplayStep]  # this sub-goal's steps
    began_in: str | None  # the room this sub-goal began in
    entered_then: bool  # the step that ended the sub-goal before walked from another room into this one
    seen: list[tuple[int, float | None]]  # the steps (and distances) a target showed at
    own: list[int]  # those while on this sub-goal
    passing: bool  # the text walks by its object landmarks
    deferred: bool  # "turn left at X", "at X, turn left"

    @property
    def replay(self) -> Sequence[ReplayStep]:
        return self.request.replay

    @property
    def last(self) -> ReplayStep | None:
        return self.request.replay[-1] if self.request.replay else None

    def answer(self, decision: str, confidence: int, reason: str) -> BackwardAnswer:
        """The verdict, its confidence clamped to 0..10 (a look-around never above 5)."""
        c = max(0, min(10, confidence))
        if decision == "look_around":
            c = min(c, 5)
        return BackwardAnswer(self.followed, "; ".join(self.missed) or "nothing", decision, c, reason)


def _trail(request: BackwardRequest, similarity: Similarity) -> _Trail:
    replay = request.replay
    in_order, followed, missed = _audit(request.finished, replay, similarity)
    marks = all_landmarks(request.current, request.current_landmarks)
    enter, leave, _, objects = sort_marks(request.current, marks)
    targets = objects or [m for m in marks if m not in leave]
    # only this sub-goal's steps count against it: the steps before it began were right for the sub-goals
    # they followed (a short "exit the bathroom" has not failed yet because the steps that walked into
    # the bathroom are in it)
    current = len(request.finished)
    mine = [s for s in replay if s.sub_goal in (None, current)]
    start = len(replay) - len(mine)  # the first step of this sub-goal
    before = replay[start - 1] if start >= 1 else None
    seen = _sightings(targets, replay, similarity) if targets else []
    return _Trail(
        request=request,
        similarity=similarity,
        followed=followed,
        missed=missed,
        bonus=(1 if in_order else -2) - min(2, len(missed)),
        marks=marks,
        enter=enter,
        leave=leave,
        objects=objects,
        targets=targets,
        direction=direction_of(request.current),
        current=current,
        mine=mine,
        began_in=before.room if before is not None else (mine[0].room if mine else None),
        entered_then=start >= 2 and _changed_room(replay[start - 2], replay[start - 1], similarity),
        seen=seen,
        own=[i for i, _ in seen if replay[i].sub_goal in (None, current)],
        passing=walks_by(request.current, objects),
        deferred=bool(objects) and turns_at_landmark(request.current),
    )


def _left_rooms(t: _Trail) -> BackwardAnswer | None:
    """A room the text says to leave, still around the agent: backtrack (or stay, if the sub-goal began
    there); a room the plan left, walked back into: reported."""
    similarity, mine = t.similarity, t.mine
    for mark in t.leave:
        tail = mine[-STUCK_STEPS:]
        if len(tail) >= STUCK_STEPS and all(_in_room(mark, s, similarity) for s in tail):
            t.missed.append(f"still in the {mark} after {len(tail)} steps")
            if t.began_in is not None and similarity(mark, t.began_in) >= 0.99:
                # the sub-goal began in this room: going back to where it began leaves nothing behind
                return t.answer(
                    "stay",
                    5 + t.bonus,
                    f"Still in the {mark} after {len(tail)} steps: the way out is not found yet.",
                )
            return t.answer(
                "backtrack",
                7 + t.bonus,
                f"Told to leave the {mark} but the last {len(tail)} steps are in it.",
            )
    if t.last is not None:
        left_behind: dict[str, str] = {}  # rooms the plan left and did not enter again: room -> why
        for text in (*t.request.finished, t.request.current):
            entered, left, _ = room_goals(text, all_landmarks(text, ()))
            for e in entered:  # "enter the other bedroom" brings a bedroom back into the route
                left_behind = {m: w for m, w in left_behind.items() if similarity(m, e) < 0.99}
            if text is not t.request.current:
                left_behind.update({m: text for m in left})
        tail = mine[-BACK_IN_STEPS:]
        for mark, text in left_behind.items():
            if len(tail) == BACK_IN_STEPS and all(_in_room(mark, s, similarity) for s in tail):
                # reported, not undone: back at x_r, look now (which already shuns doorways into rooms
                # the route left) would take the same way in again, and the retrace only adds path
                t.missed.append(f"back in the {mark} that '{text}' said to leave")
    return None


def _passed_or_lost(t: _Trail) -> BackwardAnswer | None:
    """A landmark seen on this sub-goal: passed (continue), or lost for LOST_STEPS steps (backtrack)."""
    if t.own and t.passing:
        return t.answer("continue", 6 + t.bonus, f"The {t.targets[-1]} was passed at step {t.own[-1]}.")
    lost = len(t.replay) - 1 - t.own[-1] if t.own else 0
    if t.own and lost >= LOST_STEPS:
        t.missed.append(f"walked past the {t.targets[-1]}")
        return t.answer(
            "backtrack",
            6 + t.bonus,
            f"The {t.targets[-1]} was seen at step {t.own[-1]} and lost for {lost} steps.",
        )
    return None


def _wrong_turn(t: _Trail) -> BackwardAnswer | None:
    """A turn asked, and the last steps all turned the other way: backtrack."""
    direction, last, similarity = t.direction, t.last, t.similarity
    both_ways = {"left", "right"} <= set(re.findall(r"\b(left|right)\b", without_emphasis(t.request.current)))
    rooms_done = last is not None and (
        any(_in_room(m, last, similarity) for m in t.enter)
        or (
            not t.enter
            and bool(t.leave)
            and bool(last.room)
            and not any(_in_room(m, last, similarity) for m in t.leave)
        )
    )
    if (
        direction is not None
        and direction.word != "straight"
        and not (t.deferred or both_ways or direction.side)  # "the lamp on your left" asks no turn
        and not rooms_done  # in the room it was sent to, the way it turned was the way there
    ):
        made = _turns(t.mine[-STUCK_STEPS:])
        want = direction.target
        if made and want != math.pi and all(x * want < 0 for x in made):
            t.missed.append(f"a {direction.word} turn (turned the other way)")
            return t.answer(
                "backtrack",
                6 + t.bonus,
                f"'{direction.word}' was asked but the last turns went the other way.",
            )
    return None


def _rooms_reached(t: _Trail) -> BackwardAnswer | None:
    """A room to arrive in: in it (continue), crossed on the way, still in the one it began in or not
    there yet (stay), or strayed into one the route never names (backtrack)."""
    last, similarity, began_in = t.last, t.similarity, t.began_in
    if last is None:
        return None
    arrive = destinations(t.request.current, t.enter)  # not a room to pass through on the way
    for mark in arrive:
        if (
            names_another(mark)
            and began_in is not None
            and similarity(mark, began_in) >= 0.99
            and not t.entered_then
            and not any(s.room and not _in_room(mark, s, similarity) for s in t.mine)
        ):  # "the other bedroom": still in the one it began in, not one the step before entered
            t.missed.append(f"not in the {mark} yet")
            return t.answer(
                "stay", 5 + t.bonus, f"The agent is still in the {began_in} it began in, not the {mark}."
            )
        if _in_room(mark, last, similarity) and not t.objects:
            return t.answer("continue", 8 + t.bonus, f"The agent is in the {mark}.")
    if not (
        t.enter and not t.objects and last.room and not any(_in_room(m, last, similarity) for m in arrive)
    ):
        return None
    crossed = next(
        (m for m in arrive if not _along(t.request.current, m) and _walked_through(m, last, similarity)), None
    )
    if any(similarity(last.room, r) >= 0.99 for r in (began_in, *t.leave) if r):
        crossed = None  # back in the room it was to leave, or began in: no crossing
    # a narrow hall, crossed in one step: it was entered, and the walk went on
    if crossed is not None:
        return t.answer(
            "continue", 6 + t.bonus, f"The agent went through the {crossed} into the {last.room}."
        )
    t.missed.append(f"not in the {arrive[-1]} yet")
    if _strayed(last.room, began_in, (*t.request.finished, t.request.current), similarity):
        t.missed.append(f"walked into the {last.room}")
        return t.answer(
            "backtrack", 6 + t.bonus, f"The agent walked into the {last.room}, which the route never names."
        )
    return t.answer("stay", 5 + t.bonus, f"The agent is in the {last.room}, not yet in the {arrive[-1]}.")


def _landmark_in_view(t: _Trail) -> BackwardAnswer | None:
    """A turn asked at a landmark, made there (continue); a landmark in the last steps: near enough
    (continue), far (stay), or reached with its turn still to make (stay)."""
    direction, replay, targets = t.direction, t.replay, t.targets
    turn_asked = t.deferred and direction is not None and direction.word != "straight"
    if turn_asked:
        j = _turned_at(targets, replay, len(replay) - len(t.mine), direction.target, t.similarity)
        if j is not None:
            return t.answer(
                "continue",
                7 + t.bonus,
                f"The '{direction.word}' turn was made at the {targets[-1]} (step {j}).",
            )
    recent_seen = [(i, d) for i, d in t.seen if i >= len(replay) - RECENT_STEPS]
    if not recent_seen:
        return None
    i, d = recent_seen[-1]
    if d is not None and d > NEAR_M:
        return t.answer("stay", 5 + t.bonus, f"The {targets[-1]} shows at step {i} but {d:.1f} m away.")
    if (
        turn_asked
        and not _turned(replay[-RECENT_STEPS:], direction.target)
        and len(t.own) < AT_LANDMARK_TRIES  # it has tried the turn there often enough: accept
    ):
        return t.answer(
            "stay", 6 + t.bonus, f"At the {targets[-1]}, but the '{direction.word}' turn is still to make."
        )
    near = 2 if d is not None and d <= 1.5 else 1
    return t.answer("continue", 6 + near + t.bonus, f"The {targets[-1]} shows in the last steps (step {i}).")


def _turn_only(t: _Trail) -> BackwardAnswer | None:
    """Nothing to see, only a way to go: whether the turn (or the way on) was made."""
    direction, bonus = t.direction, t.bonus
    if t.targets or direction is None:
        return None
    if not t.mine and (direction.bare or direction.word == "straight"):
        # look now took no step for a lone turn or way on: it handed it on to the next sub-goal, whose
        # first step makes it on the way (`rules_now.hands_on_turn`)
        return t.answer(
            "continue", 6 + bonus, "No step of its own: it goes with the next sub-goal's first step."
        )
    made = _turns(t.replay[-RECENT_STEPS:])
    if direction.target == math.pi and any(abs(x) >= 135 for x in made):
        return t.answer("continue", 7 + bonus, "The agent turned around.")
    if direction.word != "straight" and any(x * direction.target > 0 for x in made):
        return t.answer("continue", 7 + bonus, f"The {direction.word} turn was made.")
    if direction.word == "straight" and t.replay:
        return t.answer("continue", 6 + bonus, "The agent walked on.")
    if t.mine and not any(x * direction.target < 0 for x in _turns(t.mine)):
        # no way the waypoints offered turned that way, and look now let the turn go: waiting here
        # for one that never shows only adds path; the next sub-goal's landmarks lead on
        return t.answer("continue", 4 + bonus, f"No way turned {direction.word}; the agent kept its line.")
    return t.answer("stay", 4 + bonus, f"No clear '{direction.word}' turn in the last steps.")


def _not_seen(t: _Trail) -> BackwardAnswer:
    """The landmark never seen: walk on past a thing to walk by or after WANDER_STEPS, else look around."""
    if not t.targets:
        return t.answer(
            "continue", 5 + t.bonus, "Nothing to check in this sub-instruction; the agent moved on."
        )
    if t.passing:  # a thing to walk by, not in view: walking on is all it asks; searching only adds path
        return t.answer("continue", 5, f"The {t.targets[-1]} was not seen; walking by it asks nothing more.")
    t.missed.append(f"the {t.targets[-1]} not seen yet")
    walked = sum(1 for s in t.replay if s.sub_goal == t.current)
    if walked >= WANDER_STEPS:
        return t.answer(
            "continue",
            3 + min(0, t.bonus),
            f"The {t.targets[-1]} was never seen in {walked} steps; going on.",
        )
    return t.answer(
        "look_around", 4 + min(0, t.bonus), f"The {t.targets[-1]} was never seen; nothing contradicts."
    )


def decide_backward(request: BackwardRequest, similarity: Similarity = lexical_similarity) -> BackwardAnswer:
    """Audit ``request.replay`` and pick continue / stay / backtrack / look_around with a confidence.

    The rules run in order, the first to answer decides: contradictions first (a room not left, a
    landmark walked past, a turn the wrong way: backtrack), then the evidence for the current sub-goal
    (the room reached, the landmark in view, the turn made), and last what was never seen."""
    t = _trail(request, similarity)
    if is_description(request.current):  # "the TV will be in front of you": nothing was asked to do
        seen = bool(_sightings(t.targets, request.replay[-RECENT_STEPS:], similarity))
        return t.answer(
            "continue", (7 if seen else 6) + t.bonus, "A description of what is there; no move asked."
        )
    for rule in (_left_rooms, _passed_or_lost, _wrong_turn, _rooms_reached, _landmark_in_view, _turn_only):
        answer = rule(t)
        if answer is not None:
            return answer
    return _not_seen(t)

"""One episode as a watcher sees it: its events (PROTOCOL.md, "episode events") folded into a view.

The live dashboard and the static viewer (`tsnav view`) both fold events with `EpisodeView.apply` and
draw `snapshot()`, so a run looks the same live and afterwards. The view holds only what the events
say, which is what the navigator knows; the goal and the reference path come in `outcome`, given by
the evaluator once the episode has ended (`eval/progress`), never before.
"""

from __future__ import annotations

import math
from collections import Counter
from dataclasses import dataclass, field
from typing import Any

from tsnav.world.topdown import strip_place

SKILL_MARKS = ("stay", "backtrack", "look_around")  # meta-skills drawn on the map where they were chosen
MAX_VERDICTS = 50  # the page lists the latest; an endless episode must not grow its pushes without end


@dataclass
class EpisodeView:
    """The state of one episode, from its events; `snapshot()` is what a page draws."""

    episode_id: str
    scene: Any = None
    instruction: str = ""
    worker: int | None = None
    plan: list[dict[str, Any]] = field(default_factory=list)
    active: int = 0  # the sub-goal pursued; those before it are finished
    path: list[list[float]] = field(default_factory=list)  # [x, y, sub-goal] of each waypoint reached
    marks: list[dict[str, Any]] = field(default_factory=list)  # {x, y, kind}: stays, backtracks, looks
    pose: dict[str, float] | None = None
    candidates: list[dict[str, Any]] = field(default_factory=list)  # those of the latest perception
    frame: int | None = None  # the latest perception's frame number
    decision: dict[str, Any] | None = None  # the latest look-now decision
    decisions: int = 0
    verdicts: list[dict[str, Any]] = field(default_factory=list)
    result: dict[str, Any] | None = None
    outcome: dict[str, Any] | None = None  # the evaluator's: status, metrics, goal, reference path
    errors: list[str] = field(default_factory=list)  # `error` events: the episode ended by a fault
    problems: list[str] = field(default_factory=list)  # events that could not be read, retries
    unknown: Counter = field(default_factory=Counter)  # event types this watcher does not know
    events: int = 0
    updated: float = 0.0
    _audit_at: list[float] | None = None  # where the agent stood when the judge last spoke

    def apply(self, event: dict[str, Any]) -> None:
        """Folds one event in; a malformed or unknown event is counted and noted, never raised."""
        self.events += 1
        kind = event.get("type")
        handler = _HANDLERS.get(kind) if isinstance(kind, str) else None
        if handler is None:
            self.unknown[str(kind)[:40]] += 1
            return
        try:
            t = event.get("t")
            if t is not None:
                self.updated = _number(t)
            handler(self, event)
        except (KeyError, TypeError, ValueError, IndexError, ArithmeticError) as exc:
            self.problems.append(f"a {kind} event that cannot be read ({type(exc).__name__}: {exc})"[:300])

    # -- the event types
    def _start(self, e: dict[str, Any]) -> None:
        self._move_to(e["pose"])
        worker = e.get("worker")
        scene = e.get("scene")
        self.scene = scene if isinstance(scene, int) and not isinstance(scene, bool) else _text(scene)
        self.instruction = str(e.get("instruction", ""))
        self.worker = None if worker is None else int(worker)

    def _plan(self, e: dict[str, Any]) -> None:
        self.plan = [
            {"text": str(s["text"]), "landmarks": list(s.get("landmarks", []))} for s in e["sub_instructions"]
        ]

    def _candidates(self, e: dict[str, Any]) -> None:
        self.frame = e.get("frame")
        self.pose = _pose(e["pose"])
        self.candidates = [_placed(c) for c in e["candidates"]]
        self.decision = None  # a new view: the choice on it is still to come

    def _decision(self, e: dict[str, Any]) -> None:
        choice, distance = e.get("choice"), e.get("distance_m")
        self.decision = {
            "sub_goal": int(e.get("sub_goal", self.active)),
            "choice": None if choice is None else int(choice),
            "thought": str(e.get("thought", "")),
            "distance_m": None if distance is None else _finite_or_none(distance),
            "complete": bool(e.get("complete")),
        }
        self.decisions += 1
        self.active = self.decision["sub_goal"]

    def _move(self, e: dict[str, Any]) -> None:
        self._move_to(e["pose"])

    def _verdict(self, e: dict[str, Any]) -> None:
        confidence = e.get("confidence")
        verdict: dict[str, Any] = {
            k: str(e.get(k, "")) for k in ("decision", "applied", "reasoning", "missed")
        }
        verdict["sub_goal"] = int(e["sub_goal"])
        verdict["confidence"] = None if confidence is None else _finite_or_none(confidence)
        self.verdicts = [*self.verdicts, verdict][-MAX_VERDICTS:]
        self._audit_at = self.path[-1][:2] if self.path else None

    def _skill(self, e: dict[str, Any]) -> None:
        skill = e["skill"]
        if skill == "continue":
            self.active = int(e.get("sub_goal", self.active)) + 1
        elif skill in SKILL_MARKS and self._audit_at is not None:
            x, y = self._audit_at
            self.marks.append({"x": x, "y": y, "kind": skill})

    def _escalation(self, e: dict[str, Any]) -> None:
        note = {"escalation": f"{e['skill']} budget spent: {e['to']}"[:200]}
        self.verdicts = [*self.verdicts, note][-MAX_VERDICTS:]

    def _result(self, e: dict[str, Any]) -> None:
        self.result = {
            "stopped": bool(e.get("stopped")),
            "end": str(e.get("end")),
            "decisions": int(e["decisions"]),
        }
        if e.get("stopped"):
            self.active = len(self.plan)

    def _error(self, e: dict[str, Any]) -> None:
        self.errors.append(str(e.get("error") or "an internal error (traceback in the episode's log)"))

    def _retry(self, e: dict[str, Any]) -> None:
        attempt = e.get("attempt")
        fresh = EpisodeView(self.episode_id)  # a new attempt: what the last one showed no longer holds
        self.__dict__.update(fresh.__dict__)
        self.problems = [f"attempt {attempt}: the last one ended by a fault of the system"]

    def _move_to(self, pose: dict[str, Any]) -> None:
        self.pose = _pose(pose)
        point = [round(self.pose["x"], 3), round(self.pose["y"], 3), self.active]
        if not self.path or self.path[-1][:2] != point[:2]:
            self.path.append(point)

    # -- what a page draws
    def status(self) -> str:
        """running, success, failure, error, or ended (no evaluator has scored it)."""
        if self.outcome is not None:
            if self.outcome.get("status") != "ok":
                return "error"
            return "success" if (self.outcome.get("metrics") or {}).get("SR") else "failure"
        if self.errors and self.result is None:
            return "error"
        return "running" if self.running() else "ended"

    def running(self) -> bool:
        """Neither ended nor scored nor ended by a fault."""
        return self.result is None and self.outcome is None and not self.errors

    def snapshot(self) -> dict[str, Any]:
        """The view as JSON-safe data; the goal and reference path only once the episode has ended."""
        done = self.result is not None or self.outcome is not None
        return {
            "episode_id": self.episode_id,
            "status": self.status(),
            "scene": self.scene,
            "instruction": self.instruction,
            "worker": self.worker,
            "plan": [
                {**s, "state": "done" if i < self.active else "active" if i == self.active else "todo"}
                for i, s in enumerate(self.plan)
            ],
            "path": list(self.path),  # copies: a snapshot must not grow with the view
            "marks": list(self.marks),
            "pose": self.pose,
            "frame": self.frame,
            "candidates": self.candidates,
            "decision": self.decision,
            "decisions": self.decisions,
            "verdicts": self.verdicts,
            "result": self.result,
            "outcome": self.outcome if done else None,
            "notes": self.notes(),
            "updated": self.updated,
        }

    def notes(self) -> list[str]:
        """What the view could not show: unreadable or unknown events."""
        unknown = [f"{n} event(s) of unknown type {t!r}, not shown" for t, n in sorted(self.unknown.items())]
        return [*self.errors, *self.problems, *unknown]


def _number(value: Any) -> float:
    """A finite number (a bool is not one); ValueError otherwise."""
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise ValueError(f"{value!r} is not a finite number")
    return float(value)


def _finite_or_none(value: Any) -> float | None:
    """A finite number as it is, anything else (NaN, infinity, text) as None: what JSON can carry."""
    try:
        return _number(value)
    except ValueError:
        return None


def _text(value: Any) -> str | None:
    return None if value is None else str(value)[:200]


def _pose(pose: dict[str, Any]) -> dict[str, float]:
    return {k: _number(pose[k]) for k in ("x", "y", "heading")}


def _placed(cand: dict[str, Any]) -> dict[str, Any]:
    """A candidate with where it falls in the panorama strip (the slot of its nearest view, and across)."""
    heading = _number(cand["heading"])
    slot, across = strip_place(heading)
    words = {k: _text(cand.get(k)) for k in ("heading_word", "description", "room", "leads_to")}
    return {
        "index": int(cand["index"]),
        "distance": _finite_or_none(cand.get("distance")),
        **words,
        "heading": heading,
        "slot": slot,
        "across": round(across, 4),
    }


_HANDLERS = {
    "start": EpisodeView._start,
    "plan": EpisodeView._plan,
    "candidates": EpisodeView._candidates,
    "decision": EpisodeView._decision,
    "move": EpisodeView._move,
    "verdict": EpisodeView._verdict,
    "skill": EpisodeView._skill,
    "escalation": EpisodeView._escalation,
    "result": EpisodeView._result,
    "error": EpisodeView._error,
    "retry": EpisodeView._retry,
}


def steps(
    events: list[dict[str, Any]], episode_id: str, outcome: dict[str, Any] | None = None
) -> list[dict[str, Any]]:
    """The snapshots a viewer steps through: after the plan, after each decision, and at the end (with
    the evaluator's `outcome`, its goal and reference path, on that last one only)."""
    view, out = EpisodeView(episode_id), []
    for event in events:
        view.apply(event)
        if event.get("type") in ("plan", "decision"):
            out.append(view.snapshot())
    view.outcome = outcome
    out.append(view.snapshot())
    return out

"""The three-step loop (the paper's section 3, ARCHITECTURE.md "The navigator") over the services: one episode.

    obs <- sim.reset; plan <- planner.forward (or the whole instruction in `now` mode)
    for each sub-goal: look now until complete / closer than the threshold / its step budget,
                       then judge.backward -> continue | stay | backtrack | look_around

The navigator knows only what an agent may: the instruction, its observations, the candidates'
descriptions and its own moves. Every move is real low-level driving in the sim (15-degree turns and
0.25 m steps with collisions), so backtracking and looking around count in TL and nDTW, as for a robot.

Meta-skills, as the paper defines them, with the budgets of `NavConfig`:
- continue: the sub-goal is confirmed here; this pose becomes the last reliable waypoint x_r; the next
  sub-goal starts (after the last one: STOP).
- stay: remain at x_t and query look now again for the same sub-goal, trajectory unchanged. After
  `max_stays` stays on one sub-goal the next stay escalates to look-around (or continue when none left).
- backtrack: drive back through the visited waypoints to x_r (`way_back`: loops cut out), truncate
  the remembered trajectory to tau[0:r], and resume the sub-goal, telling look now which way from x_r
  led astray. Beyond `max_backtracks`, or with nothing to undo, it escalates to look-around (or
  continue).
- look_around: drive to each candidate around x_t (up to `look_around_candidates`, those nearest the
  agent's heading first), take its observation and description, drive back to x_t, and re-evaluate:
  the next look now sees each candidate with what lies beyond it. Beyond `max_look_arounds` it
  continues.
A continue with confidence below `look_around_confidence` becomes a look-around while any are left.
After `max_subgoal_decisions` decisions on one sub-goal any verdict but continue becomes continue.

Look now is told what the agent itself knows: the history (`tsnav.kernel.history`: where each sub-goal began,
how each step turned) and notes on the candidates — beyond it (look-around), tried and abandoned
(backtrack), blocked (a collision, remembered with where it happened), been here before (odometry), a
doorway into a room seen before (the doorways it has described, kept with their positions, and the
way there back through the places it stood at). Look now
may answer `protocol.HERE`: the sub-goal is done where the agent stands, and it does not move.
"""

from __future__ import annotations

import math
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np
from scipy.sparse import coo_array
from scipy.sparse.csgraph import dijkstra

from tsnav.kernel.descriptions import doorway
from tsnav.kernel.history import (
    LOOKED_AROUND,
    STAYED,
    WENT_BACK,
    began,
    passed_doorway,
    remembered_doorway,
    tried,
    turn_phrase,
    visited,
)
from tsnav.kernel.protocol import HERE, MAX_MOVE_M, wrap
from tsnav.navigator.config import NavConfig

EventSink = Callable[[dict[str, Any]], None]
# (episode id, frame number, the observation's panorama map): each panorama the agent perceived, for
# run folders that keep the views (`tsnav eval --views`, `tsnav nav`); its `candidates` event names it
FrameSink = Callable[[str, int, dict[str, Any]], None]
PIXELS_ONLY = ("segmenter", "tagger", "none")  # describers that never read the simulator's segmentation
AROUND_M = 4.0  # objects this close to a viewpoint go into its replay step
AROUND_MAX = 8
REVISIT_M = 0.75  # a candidate waypoint this close to a viewpoint already stood at goes back there
# a doorway walked by: alongside the walk (to its end plus this), off to a side by more than the first
# (not the one walked through) and at most the second (across a hall, not across a room)
PASS_SLACK_M, PASS_MIN_OFFSET_M, PASS_MAX_OFFSET_M = 0.25, 0.5, 2.5
BLOCKED_FRACTION = 0.5  # a move that collided and covered less than this share of its distance was blocked
NUDGE_DEG = 20.0  # a blocked way is tried again this far either side of its end point (Navigator._nudge)
DEAD_END_TRIES = 3  # viewpoints walked back to, newest first, to get out of a spot with no open way
LOOKED_NEAR_M = 0.5  # a look-around from this close to an earlier one sees what that one saw
SAME_SPOT_M = 0.2  # a viewpoint this close to where the agent stands is that spot
# the last way out of a spot with no open way and no viewpoint to walk back to: a short step towards each
# side in turn (behind first), as a robot's recovery backs off; far enough that the ways found blocked
# here no longer apply (BLOCKED_NEAR_M)
ESCAPE_M = 0.75
ESCAPE_SIDES = tuple(math.radians(d) for d in (180, 135, -135, 90, -90, 45, -45, 0))
BLOCKED_NEAR_M = 0.5  # a way found blocked stays blocked whenever the agent stands this close to that spot
# a remembered doorway's way sets off towards the first spot on it this far away, through the candidate
# pointing within the cone of it
ROUTE_HOP_M, ROUTE_CONE = 1.0, math.radians(35)


class Services(Protocol):
    """What the loop needs of a system (navigator.client.SystemClient is the Zenoh one)."""

    def reset(self, worker: int, episode: dict[str, Any], panorama: bool = True) -> dict[str, Any]:
        """Puts sim worker `worker` at the episode's start; its first observation."""
        ...

    def move_to(self, worker: int, heading: float, distance: float, panorama: bool = True) -> dict:
        """Turns to `heading` (relative) and walks `distance` in collision-checked steps; what it sees then."""
        ...

    def action(self, worker: int, name: str, panorama: bool = False) -> dict[str, Any]:
        """One low-level action (TURN_LEFT, TURN_RIGHT, MOVE_FORWARD, STOP)."""
        ...

    def candidates(
        self,
        panorama: dict[str, Any],
        describer: str = "",
        calls: list[dict[str, Any]] | None = None,
        views: bool = True,
    ) -> list[dict[str, Any]]:
        """The candidate waypoints of a panorama, each with its description and, if `views`, its view
        (perception)."""
        ...

    def pixels(self, panorama: dict[str, Any]) -> dict[str, Any]:
        """The panorama with its pixels: an observation's own, or fetched from the sim when it carried
        only its frame number."""
        ...

    def forward(self, instruction: str, candidates: list[dict[str, Any]] | None = None) -> dict:
        """Look forward: the instruction split into sub-goals with their landmarks (planner)."""
        ...

    def now(self, **fields: Any) -> dict[str, Any]:
        """Look now: the candidate to take for the sub-goal, its distance and completion (planner)."""
        ...

    def backward(self, **fields: Any) -> dict[str, Any]:
        """Look backward: the audit's verdict on the trajectory (judge)."""
        ...


@dataclass(frozen=True)
class EpisodeSpec:
    """What the navigator is told: where it starts and what to do (never the goal)."""

    episode_id: str
    scene: int | str
    start_position: tuple[float, float] | None  # None: the house's default spot
    start_heading: float
    instruction: str
    house: dict[str, Any] | None = None  # a house file's contents, sent inline (the sim opens no paths)

    def reset_map(self) -> dict[str, Any]:
        """The `episode` map of a sim reset: scene, heading and id, plus the house and start when given."""
        out: dict[str, Any] = {
            "scene": self.scene,
            "start_heading": float(self.start_heading),
            "episode_id": self.episode_id,
        }
        if self.house is not None:
            out["house"] = self.house
        if self.start_position is not None:
            out["start_position"] = [float(v) for v in self.start_position]
        return out


@dataclass
class Visit:
    """One pose of the remembered trajectory tau and how the agent got there."""

    x: float
    y: float
    heading: float
    seen: str = ""  # the description of the candidate walked to
    room: str | None = None  # the room the agent is in here, as described
    objects: tuple[str, ...] = ()
    distance_m: float = 0.0
    turn_deg: float = 0.0
    sub_goal: int = 0  # the sub-instruction being followed when the agent came here

    def replay(self) -> dict[str, Any]:
        """This visit as one step of the replay the judge reads."""
        return {
            "sub_goal": self.sub_goal,
            "seen": self.seen,
            "room": self.room,
            "distance_m": round(self.distance_m, 2),
            "turn_deg": round(self.turn_deg, 1),
            "objects": list(self.objects),
        }


@dataclass
class NavResult:
    episode_id: str
    stopped: bool
    end: str  # why the episode ended: stopped, step budget, no way
    decisions: int = 0
    sub_goals: int = 0
    sub_goals_done: int = 0
    stays: int = 0
    backtracks: int = 0
    look_arounds: int = 0
    calls: list[dict[str, Any]] = field(default_factory=list)
    plan: list[dict[str, Any]] = field(default_factory=list)

    def usage(self) -> dict[str, Any]:
        """What the episode's reasoner calls cost (usage_of)."""
        return usage_of(self.calls)


def usage_of(calls: list[dict[str, Any]]) -> dict[str, Any]:
    """What reasoner calls cost: stage answers, model requests answered and replayed, tokens, dollars
    (None when a model had no price), latency, fallbacks and timeouts."""
    costs = [c.get("cost_usd", 0.0) for c in calls]
    return {
        "calls": len(calls),
        "model_calls": sum(c.get("model_calls", 0) for c in calls),
        "cache_hits": sum(c.get("cache_hits", 0) for c in calls),
        "input_tokens": sum(c.get("input_tokens", 0) for c in calls),
        "output_tokens": sum(c.get("output_tokens", 0) for c in calls),
        "cost_usd": None if None in costs else round(sum(costs), 8),
        "latency_ms": round(sum(c.get("latency_ms", 0.0) for c in calls), 1),
        "fallbacks": sum(bool(c.get("fallback")) for c in calls),
        "timeouts": sum(bool(c.get("timed_out")) for c in calls),
    }


def _shown(cand: dict[str, Any]) -> dict[str, Any]:
    """A candidate as its `candidates` event tells it: where it is and what it shows, not its pixels."""
    keep = ("index", "heading", "heading_word", "distance", "description", "room", "leads_to")
    return {k: cand[k] for k in keep if k in cand}


def way_back(visits: list[Visit]) -> list[Visit]:
    """The visits to drive through, in order, from the last of `visits` back to the first, by the
    shortest way.

    The way is the one walked, but a spot stood at twice (closer than REVISIT_M: odometry says it is the
    same place) joins the two passes, so a loop walked on the way out is not walked again on the way back.
    """
    _, before = walked_routes(np.array([(v.x, v.y) for v in visits]))
    return [visits[i] for i in route_to(before, 0)[1:]]


def walked_routes(places: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(metres, predecessors) of the shortest ways from the last of `places` to each, along the straight
    lines walked between consecutive ones, with spots closer than REVISIT_M joined (odometry says they
    are one place). Unreachable places get infinite metres."""
    n = len(places)
    gap = np.linalg.norm(places[:, None] - places[None], axis=-1)
    order = np.arange(n)
    walked = np.abs(order[:, None] - order[None]) == 1
    i, j = np.nonzero((walked | (gap < REVISIT_M)) & (order[:, None] != order[None]))
    graph = coo_array((np.maximum(gap[i, j], 1e-6), (i, j)), shape=(n, n)).tocsr()
    metres, before = dijkstra(graph, indices=n - 1, return_predecessors=True)
    return metres, before


def route_to(before: np.ndarray, target: int) -> list[int]:
    """The place indices from the route's source (the last place) to `target`, in walking order."""
    out = [target]
    while before[out[-1]] >= 0:
        out.append(int(before[out[-1]]))
    return out[::-1]


def room_path(links: dict[str, set[str]], start: str | None, goal: str) -> list[str]:
    """The fewest rooms from `start` to `goal` (both included) through the doorways seen between
    them, [] when none is known. Rooms are known by kind, so two bedrooms are one node: a coarse map,
    but the one a person keeps from glimpses ("the kitchen was off the dining room")."""
    came: dict[str, str | None] = {start: None} if start else {}
    frontier = deque([start] if start else [])
    while frontier:
        room = frontier.popleft()
        if room == goal:
            out = [room]
            while (prev := came[out[-1]]) is not None:
                out.append(prev)
            return out[::-1]
        for nxt in sorted(links.get(room, ())):
            if nxt not in came:
                came[nxt] = room
                frontier.append(nxt)
    return []


def clockwise_to(pose: dict[str, float], x: float, y: float) -> tuple[float, float]:
    """(relative heading clockwise-positive, distance) from a pose to a point."""
    dx, dy = x - pose["x"], y - pose["y"]
    return wrap(pose["heading"] - math.atan2(dy, dx)), math.hypot(dx, dy)


@dataclass
class _SubGoal:
    """What the loop counts while it pursues one sub-goal."""

    began_at: int  # result.decisions when the sub-goal began
    steps: int = 0  # look-now decisions since it began, a backtrack or a stay
    stays: int = 0
    looked: bool = False  # a look-around on this sub-goal: a doubtful continue then goes on


class Navigator:
    """Runs episodes on one sim worker through `services`; each event also goes to `sink`, each
    panorama perceived to `frames`."""

    def __init__(
        self,
        services: Services,
        cfg: NavConfig,
        worker: int = 0,
        sink: EventSink | None = None,
        frames: FrameSink | None = None,
    ):
        self.s = services
        self.cfg = cfg
        self.stages = cfg.stage_set()
        self.worker = worker
        self.sink = sink
        self.frames = frames
        self.calls: list[dict[str, Any]] = []  # the running episode's reasoner calls so far

    # ------------------------------------------------------------------ plumbing
    def _emit(self, kind: str, **fields: Any) -> None:
        if self.sink is not None:
            self.sink({"type": kind, "episode_id": self._ep, "t": round(time.time(), 3), **fields})

    def _say_what_to_see(self) -> None:
        """Observations without the segmentation when the describer reads pixels only: a third of a
        panorama's render (docs/BENCHMARKS.md, one decision step) that nothing would read. Unknown
        describer (the service's default, not asked): the sim's default."""
        describer = self.cfg.describer or getattr(self.s, "perception_describer", None)
        if hasattr(self.s, "segmentation"):  # said at every start: a client may serve runs of both kinds
            self.s.segmentation = False if describer in PIXELS_ONLY else None
        if hasattr(self.s, "perception_fetches"):
            self.s.perception_fetches = self.cfg.perception_fetches

    def _start_map(self) -> None:
        """Forgets the last episode's map: what the agent knows of a house it learns by walking it."""
        self._frame = 0  # the panoramas perceived so far (each `candidates` event's frame)
        self._doors: list[tuple[str, float, float]] = []  # (room, x, y) of every doorway described
        self._places: list[tuple[float, float]] = []  # every spot stood at, in the order walked
        self._sightings: list[tuple[int, int]] = []  # (doorway, place it was described from)
        self._links: dict[str, set[str]] = {}  # room: the rooms a doorway seen from it leads into
        self._looked_from: list[tuple[float, float]] = []  # every spot a look-around started from

    def _perceive(self, obs: dict[str, Any]) -> list[dict[str, Any]]:
        """The candidates in view, announced with where the agent stands (for watchers and run logs)."""
        # the views go to the planner only when it is sent them (they are the bulk of the reply)
        cands = self.s.candidates(obs["panorama"], self.cfg.describer, self.calls, self.cfg.send_views)
        self._remember_doors(cands)
        frame, self._frame = self._frame, self._frame + 1
        if self.frames is not None:
            self.frames(self._ep, frame, self.s.pixels(obs["panorama"]))
        self._emit("candidates", frame=frame, pose=self._pose, candidates=[_shown(c) for c in cands])
        return cands

    def _remember_doors(self, cands: list[dict[str, Any]]) -> None:
        """Keeps where each doorway described from here is (pose + its bearing and distance): the agent's
        own map of the rooms it has glimpsed, for when the route asks for one no longer in view."""
        here = cands[0].get("room") if cands else None
        for c in cands:
            if here and c.get("leads_to") and c["leads_to"] != here:
                self._links.setdefault(here, set()).add(c["leads_to"])
                self._links.setdefault(c["leads_to"], set()).add(here)
            found = doorway(c.get("description", ""))
            if found is None or not c.get("leads_to"):
                continue
            yaw = self._pose["heading"] - c["heading"]
            d = found[1]
            x, y = self._pose["x"] + d * math.cos(yaw), self._pose["y"] + d * math.sin(yaw)
            door = next(
                (
                    i
                    for i, (r, a, b) in enumerate(self._doors)
                    if r == c["leads_to"] and math.hypot(x - a, y - b) < 1.0
                ),
                None,
            )
            if door is None:
                door = len(self._doors)
                self._doors.append((c["leads_to"], x, y))
            if (door, len(self._places) - 1) not in self._sightings:
                self._sightings.append((door, len(self._places) - 1))

    def _moved(self, obs: dict[str, Any]) -> dict[str, Any]:
        """Takes the pose of an observation and keeps the spot in the places walked through (an edge of
        the agent's own map from the previous one: it walked that straight line)."""
        self._pose = obs["pose"]
        here = (self._pose["x"], self._pose["y"])
        if not self._places or math.dist(here, self._places[-1]) > SAME_SPOT_M:
            self._places.append(here)
        return obs

    def _doors_passed(self, before: dict[str, float]) -> list[tuple[str, str]]:
        """(side, room) of the remembered doorways the walk from `before` to here went by, nearest first:
        alongside the walk (not ahead, not behind) and off to a side (not the one walked through)."""
        dx, dy = self._pose["x"] - before["x"], self._pose["y"] - before["y"]
        walked = math.hypot(dx, dy)
        if walked < 0.5:
            return []
        ux, uy = dx / walked, dy / walked
        out = []
        for room, x, y in self._doors:
            rx, ry = x - before["x"], y - before["y"]
            along, across = rx * ux + ry * uy, ux * ry - uy * rx  # across > 0: on the left
            if 0.0 <= along <= walked + PASS_SLACK_M and PASS_MIN_OFFSET_M < abs(across) <= PASS_MAX_OFFSET_M:
                out.append((along, "left" if across > 0 else "right", room))
        return [(side, room) for _, side, room in sorted(out)]

    def _door_notes(self, cands: list[dict[str, Any]]) -> dict[int, str]:
        """{index: note} for the candidates that set off towards a remembered doorway into a room none of
        the candidates here leads into. By the agent's map of rooms (which doorways it saw from which
        room) when the way there goes through a room a candidate here leads into: "the kitchen, by way
        of the dining room". Else by the way it walked: back through the places it stood at to the one
        it described the doorway from, then straight to it (a straight line to a doorway behind walls
        points at the wall). Several rooms reached the same way share a candidate's note, nearest first."""
        if not cands or not self._sightings:
            return {}
        here = cands[0].get("room")
        shown = {c.get("leads_to") for c in cands}
        pts = np.array(self._places)
        metres, before = walked_routes(pts)
        best: dict[str, tuple[float, int, int]] = {}  # room: (metres, doorway, place described from)
        for door, place in self._sightings:
            room, x, y = self._doors[door]
            total = metres[place] + math.dist((x, y), self._places[place])
            far = total > ROUTE_HOP_M  # a doorway within a step needs no note: it is in view, or just passed
            if room not in shown and room != here and far and total < best.get(room, (math.inf,))[0]:
                best[room] = (total, door, place)
        out: dict[int, str] = {}

        def add(j: int, note: str) -> None:
            out[j] = f"{out[j]}; {note}" if j in out else note

        for room, (total, door, place) in sorted(best.items(), key=lambda kv: kv[1][0]):
            rooms = room_path(self._links, here, room)
            if len(rooms) > 2 and rooms[1] in shown:
                for j, c in enumerate(cands):
                    if c.get("leads_to") == rooms[1]:
                        add(j, remembered_doorway(room, via=rooms[1]))
                continue
            way = [self._places[i] for i in route_to(before, place)] + [self._doors[door][1:]]
            hop = next((p for p in way if math.dist(p, way[0]) >= ROUTE_HOP_M), way[-1])
            rel, _ = clockwise_to(self._pose, *hop)
            off = [abs(wrap(c["heading"] - rel)) for c in cands]
            j = min(range(len(cands)), key=off.__getitem__)
            if off[j] < ROUTE_CONE:
                add(j, remembered_doorway(room, total))
        return out

    def _for_planner(self, cands: list[dict[str, Any]]) -> list[dict[str, Any]]:
        """The candidates as the planner gets them: views only when configured (they are the bulk)."""
        if self.cfg.send_views:
            return cands
        return [{k: v for k, v in c.items() if k not in ("view", "view_jpeg")} for c in cands]

    def _drive_to(self, x: float, y: float, panorama: bool) -> dict[str, Any]:
        """Drives straight to (x, y), in pieces of at most the sim's longest move (a backtrack may join
        viewpoints farther apart than that when the way between them was not recorded in tau)."""
        heading, distance = clockwise_to(self._pose, x, y)
        while distance > MAX_MOVE_M:
            self._moved(self.s.move_to(self.worker, heading, MAX_MOVE_M, panorama=False))
            left = distance
            heading, distance = clockwise_to(self._pose, x, y)
            if distance > left - SAME_SPOT_M:  # blocked on the way: the last piece goes as far as it can
                distance = min(distance, MAX_MOVE_M)
        obs = self.s.move_to(self.worker, heading, distance, panorama=panorama)
        self._moved(obs)
        self._emit("move", to=[round(x, 3), round(y, 3)], pose=self._pose, collided=obs.get("collided"))
        return obs

    def _face(self, world_heading: float) -> dict[str, Any]:
        """Turns in place to a world heading (no distance, so nothing added to TL) and looks."""
        obs = self._moved(
            self.s.move_to(self.worker, wrap(self._pose["heading"] - world_heading), 0.0, panorama=True)
        )
        return obs

    def _retrace(self, visits: list[Visit]) -> dict[str, Any]:
        """Drives back through `visits` (newest first given), observing only at the last one."""
        obs: dict[str, Any] = {}
        for k, v in enumerate(visits):
            obs = self._drive_to(v.x, v.y, panorama=k == len(visits) - 1)
        return obs

    # ------------------------------------------------------------------ the loop
    def run(self, spec: EpisodeSpec) -> NavResult:
        """Navigates one episode by the three-step loop of the module docstring; its NavResult.

        The episode's state lives on the navigator while it runs (the plan, the trajectory tau and its
        reliable index, the history, the candidates in view); each sub-goal is pursued by look-now
        decisions until it seems reached, and then audited, which applies one meta-skill.
        """
        self._look_forward(spec)
        while self._k < len(self._plan) and self._result.decisions < self._budget:
            self._pursue(self._plan[self._k])
            if self._result.end == "no way":
                break
        result = self._result
        result.sub_goals_done = self._k
        if self._k >= len(self._plan):
            self.s.action(self.worker, "STOP")
            result.stopped, result.end = True, "stopped"
        self._emit("result", stopped=result.stopped, end=result.end, decisions=result.decisions)
        return result

    def _look_forward(self, spec: EpisodeSpec) -> None:
        """Resets the sim, perceives, plans the sub-goals (look forward, or the whole instruction as one)
        and sets up the episode's state."""
        self._ep = spec.episode_id
        self._start_map()
        self._say_what_to_see()
        cfg = self.cfg
        result = self._result = NavResult(spec.episode_id, stopped=False, end="step budget")
        self.calls = result.calls  # the describer's calls go in with the stages'; read on a fault
        obs = self._moved(self.s.reset(self.worker, spec.reset_map()))
        self._emit(
            "start", scene=spec.scene, instruction=spec.instruction, pose=self._pose, worker=self.worker
        )
        self._cands = self._perceive(obs)
        planned = None
        if "forward" in self.stages:
            fw = self.s.forward(spec.instruction, self._for_planner(self._cands) if cfg.send_views else None)
            planned = fw["call"]
            result.calls.append(planned)
            plan = [{"text": s["text"], "landmarks": list(s["landmarks"])} for s in fw["sub_instructions"]]
        else:
            plan = [{"text": spec.instruction, "landmarks": []}]
        self._plan = plan
        result.plan, result.sub_goals = plan, len(plan)
        self._budget = max(cfg.max_steps, cfg.steps_per_sub_goal * len(plan))
        self._emit("plan", sub_instructions=plan, call=planned)
        self._tau: list[Visit] = [Visit(self._pose["x"], self._pose["y"], self._pose["heading"])]
        self._reliable = 0  # index r of x_r in tau
        self._history: list[str] = []
        self._k = 0  # the sub-goal pursued
        # (x, y, world yaw) of every way found blocked, kept all episode: walls do not move, and an
        # agent that forgets them walks back to the same spot and bumps into the same wall
        self._blocked: list[tuple[float, float, float]] = []
        # (x, y, world yaw) of the first step of every way a backtrack abandoned, kept all episode: a
        # deterministic reasoner back at x_r would otherwise take the same way again
        self._tried: list[tuple[float, float, float]] = []
        # what the agent learnt about the candidates of this pose (look-around, backtrack)
        self._notes: dict[int, str] = {}
        self._been: list[tuple[float, float]] = []  # every viewpoint stood at, kept through backtracks

    def _pursue(self, goal: dict[str, Any]) -> None:
        """Pursues sub-goal k until the audit lets the agent go on (k advances), the decision budget is
        spent, or no way is left (result.end "no way")."""
        cfg, result = self.cfg, self._result
        sub = _SubGoal(began_at=result.decisions)
        self._history.append(began(self._k + 1, goal["text"]))
        while result.decisions < self._budget:
            self._cands = self._open(self._cands)
            if not self._cands:
                self._cands = self._dead_end(self._k, self._tau, self._history, result)
                if not self._cands:
                    result.end = "no way"
                    return
                continue
            sub.steps += 1
            reached = self._look_now(goal)
            if not reached and sub.steps < cfg.max_subgoal_steps:
                continue
            if "backward" not in self.stages:
                self._k += 1
                return
            verdict = self._audit(
                self._plan, self._k, self._tau, self._reliable, result, may_look=not sub.looked
            )
            if verdict != "continue" and result.decisions - sub.began_at >= cfg.max_subgoal_decisions:
                # searched long enough: the later sub-goals' landmarks get their chance
                self._emit("escalation", skill=verdict, to="continue")
                verdict = "continue"
            if verdict == "stay" and sub.stays >= cfg.max_stays:
                verdict = self._escalate("stay", result)
            if verdict == "backtrack" and (verdict := self._backtrack(goal, sub)) is None:
                continue
            if verdict == "look_around" and (verdict := self._look_around_skill(sub)) is None:
                continue
            if verdict == "stay":
                self._stay(sub)
                continue
            self._emit("skill", skill="continue", sub_goal=self._k)
            self._reliable = len(self._tau) - 1
            self._k += 1
            return

    def _look_now(self, goal: dict[str, Any]) -> bool:
        """One look-now decision on the candidates in view, with what the agent learnt about them, and
        its move; whether the sub-goal now seems reached (it stayed, or the model judged it complete or
        its landmark near, and the way was not blocked)."""
        cfg, result, plan, k = self.cfg, self._result, self._plan, self._k
        cands = self._cands
        learnt = {
            **self._revisits(cands, self._tau, self._been),
            **self._notes,
            **self._tried_notes(cands),
            **self._blocked_notes(cands),
        }
        for j, way in self._door_notes(cands).items():  # the way to a room goes with any other note
            learnt[j] = f"{way}; {learnt[j]}" if j in learnt else way
        shown = self._annotated(cands, learnt)
        d = self.s.now(
            sub_instruction=goal["text"],
            landmarks=goal["landmarks"],
            next_sub_instruction=plan[k + 1]["text"] if k + 1 < len(plan) else None,
            history=self._history[-12:],
            candidates=self._for_planner(shown),
        )
        result.calls.append(d["call"])
        result.decisions += 1
        stays_here = d["choice"] == HERE  # done where it stands: no move (protocol.HERE)
        self._emit(
            "decision",
            sub_goal=k,
            choice=d["choice"],
            thought=d["thought"],
            distance_m=d["distance_m"],
            complete=d["complete"],
            heading=None if stays_here else cands[d["choice"]]["heading"],
            call=d["call"],
        )
        if stays_here:
            self._history.append(f"{STAYED} {result.decisions}: {d['thought']}")
            return True
        ways_blocked = len(self._blocked)
        self._cands = self._walk(cands[d["choice"]], k, self._tau, self._been, self._history, result)
        self._notes = {}
        # `now` mode stops when the model says complete; with a plan, a sub-goal is also ready when its
        # landmark is estimated closer than the threshold (paper section 3.4). Neither holds for a way
        # found blocked: the agent never got to the waypoint judged
        near = "forward" in self.stages and d["distance_m"] < cfg.distance_threshold_m
        return (d["complete"] or near) and len(self._blocked) == ways_blocked

    def _backtrack(self, goal: dict[str, Any], sub: _SubGoal) -> str | None:
        """The backtrack meta-skill: drive back through tau to the last reliable viewpoint x_r, face as
        it stood there, forget the way taken from it and begin the sub-goal again. None once done; the
        verdict it escalates to when no backtrack is left or there is nowhere to go back to."""
        result, tau, reliable = self._result, self._tau, self._reliable
        if result.backtracks >= self.cfg.max_backtracks or len(tau) - 1 <= reliable:
            return self._escalate("backtrack", result)
        result.backtracks += 1
        sub.steps = 0
        origin, first = tau[reliable], tau[reliable + 1]
        wrong_yaw = math.atan2(first.y - origin.y, first.x - origin.x)
        obs = self._retrace(way_back(tau[reliable:]))
        obs = self._face(origin.heading)  # as it stood there: the sub-goal's turns hold again
        del tau[reliable + 1 :]
        self._cands = self._perceive(obs)
        self._tried.append((origin.x, origin.y, wrong_yaw))
        self._notes = {}
        self._history.append(f"{WENT_BACK} {reliable} ended: the way taken from there was wrong")
        self._history.append(began(self._k + 1, goal["text"], again=True))
        self._emit("skill", skill="backtrack", to=reliable, pose=self._pose)
        return None

    def _look_around_skill(self, sub: _SubGoal) -> str | None:
        """The look-around meta-skill: visit the best ways for a view beyond each and note what was seen
        on their candidates. None once done; "continue" when none is left or this spot was looked from."""
        cfg, result = self.cfg, self._result
        if result.look_arounds >= cfg.max_look_arounds:
            return "continue"
        if self._looked_here():
            # the views beyond every way from this spot are in the history already: a second look shows
            # the same, and each round trip only adds path
            self._emit("escalation", skill="look_around", to="continue", why="looked from here")
            return "continue"
        result.look_arounds += 1
        self._looked_from.append((self._pose["x"], self._pose["y"]))
        sightings, self._cands = self._look_around(self._cands)
        self._history.append(
            f"{LOOKED_AROUND} {result.decisions}: "
            + ("; ".join(f"beyond {w}: {t}" for w, t in sightings.values()) or "nothing")
        )
        self._notes = {i: f"beyond it: {t}" for i, (_, t) in sightings.items()}
        self._emit("skill", skill="look_around", seen={str(i): t for i, t in self._notes.items()})
        sub.looked = True
        sub.steps = max(0, cfg.max_subgoal_steps - cfg.look_around_steps)
        return None

    def _stay(self, sub: _SubGoal) -> None:
        """The stay meta-skill: keep pursuing this sub-goal from here, with a fresh step allowance."""
        sub.stays += 1
        self._result.stays += 1
        sub.steps = 0
        self._emit("skill", skill="stay")

    def _walk(
        self,
        chosen: dict[str, Any],
        k: int,
        tau: list[Visit],
        been: list[tuple[float, float]],
        history: list[str],
        result: NavResult,
    ) -> list[dict[str, Any]]:
        """Drives to the chosen candidate and records the step (tau, history, blocked ways, the move
        event); returns the candidates seen from where the agent ends."""
        before = dict(self._pose)
        obs = self._moved(self.s.move_to(self.worker, chosen["heading"], chosen["distance"]))
        moved = math.hypot(self._pose["x"] - before["x"], self._pose["y"] - before["y"])
        blocked = bool(obs.get("collided")) and moved < BLOCKED_FRACTION * chosen["distance"]
        if blocked:
            obs = self._nudge(before, chosen, obs)
            moved = math.hypot(self._pose["x"] - before["x"], self._pose["y"] - before["y"])
            blocked = bool(obs.get("collided")) and moved < BLOCKED_FRACTION * chosen["distance"]
        cands = self._perceive(obs)
        if blocked:
            # hardly moved: this way is blocked (the sim's collision feedback)
            self._blocked.append((before["x"], before["y"], before["heading"] - chosen["heading"]))
        been.append((before["x"], before["y"]))
        here = cands[0].get("room") if cands else None
        tau.append(
            Visit(
                self._pose["x"],
                self._pose["y"],
                self._pose["heading"],
                seen=chosen.get("description", ""),
                room=here,
                objects=self._around(cands),
                distance_m=moved,
                turn_deg=math.degrees(chosen["heading"]),
                sub_goal=k,
            )
        )
        history.append(
            f"step {result.decisions}: {turn_phrase(chosen['heading'])} {moved:.1f} m"
            f" towards {chosen.get('description') or 'the open way'}"
            + (" (blocked on the way)" if obs.get("collided") else "")
        )
        for side, room in self._doors_passed(before):
            history.append(passed_doorway(result.decisions, side, room))
        self._emit("move", pose=self._pose, collided=obs.get("collided"), steps=obs.get("steps"))
        return cands

    def _nudge(self, before: dict[str, float], chosen: dict[str, Any], obs: dict[str, Any]) -> dict[str, Any]:
        """A way blocked in its first stretch (a door frame, a table's corner the straight line grazes)
        tried again from where the agent stopped, NUDGE_DEG either side of its end point, until a try
        gets it at least half way there. Returns the last observation (`obs` when none was made)."""
        yaw = before["heading"] - chosen["heading"]
        end = (
            before["x"] + chosen["distance"] * math.cos(yaw),
            before["y"] + chosen["distance"] * math.sin(yaw),
        )
        for offset in (NUDGE_DEG, -NUDGE_DEG):
            rel, left = clockwise_to(self._pose, *end)
            obs = self._moved(self.s.move_to(self.worker, rel + math.radians(offset), left))
            if math.dist((self._pose["x"], self._pose["y"]), end) <= BLOCKED_FRACTION * chosen["distance"]:
                break
        return obs

    # ------------------------------------------------------------------ meta-skills
    def _audit(
        self, plan: list[dict], k: int, tau: list[Visit], reliable: int, result: NavResult, may_look: bool
    ) -> str:
        """The judge's verdict on sub-goal k, as applied: a continue it doubts becomes a look-around
        when `may_look` (not yet on this sub-goal) and the episode has look-arounds left."""
        v = self.s.backward(
            finished=[p["text"] for p in plan[:k]],
            current=plan[k]["text"],
            current_landmarks=plan[k]["landmarks"],
            replay=[t.replay() for t in tau[1:]],
        )
        result.calls.append(v["call"])
        decision = v["decision"]
        if (
            decision == "continue"
            and may_look
            and v["confidence"] < self.cfg.look_around_confidence
            and result.look_arounds < self.cfg.max_look_arounds
        ):
            decision = "look_around"
        self._emit(
            "verdict",
            sub_goal=k,
            decision=v["decision"],
            applied=decision,
            confidence=v["confidence"],
            followed_in_order=v["followed_in_order"],
            missed=v["missed"],
            reasoning=v["reasoning"],
            call=v["call"],
        )
        return decision

    def _looked_here(self) -> bool:
        """Whether a look-around already started from where the agent stands."""
        x, y = self._pose["x"], self._pose["y"]
        return any(math.hypot(x - a, y - b) <= LOOKED_NEAR_M for a, b in self._looked_from)

    def _escalate(self, skill: str, result: NavResult) -> str:
        """A stay or backtrack beyond its budget: look around while any are left, else continue."""
        out = "look_around" if result.look_arounds < self.cfg.max_look_arounds else "continue"
        self._emit("escalation", skill=skill, to=out)
        return out

    def _look_around(self, cands: list[dict[str, Any]]) -> tuple[dict[int, tuple[str, str]], list[dict]]:
        """Visits each candidate, describes what lies beyond it, drives back to x_t and looks again.

        Returns the sightings keyed by the index of the matching candidate of the new look at x_t (the
        agent's heading differs after the round trips, so candidates are matched by world direction).
        """
        home = dict(self._pose)
        seen: list[tuple[float, str, str]] = []  # (world yaw, heading word, what lies beyond)
        obs: dict[str, Any] = {}
        visit = sorted(cands, key=lambda c: abs(c["heading"]))[: self.cfg.look_around_candidates]
        for i, c in enumerate(visit):
            yaw = home["heading"] - c["heading"]
            obs = self._moved(self.s.move_to(self.worker, wrap(self._pose["heading"] - yaw), c["distance"]))
            self._emit("move", pose=self._pose, collided=obs.get("collided"), look_around=i)
            ahead = sorted(self._perceive(obs), key=lambda t: abs(t["heading"]))[:2]
            text = "; ".join(t["description"] for t in ahead if t.get("description")) or "nothing new"
            seen.append((yaw, c.get("heading_word", ""), text))
            obs = self._drive_to(home["x"], home["y"], panorama=False)
        if obs:
            obs = self._face(home["heading"])  # facing as before, so the history's turns still add up
        again = self._perceive(obs) if obs else cands
        out: dict[int, tuple[str, str]] = {}
        for yaw, word, text in seen:
            if not again:
                break
            rel = [abs(wrap(self._pose["heading"] - yaw - a["heading"])) for a in again]
            j = min(range(len(again)), key=rel.__getitem__)
            if rel[j] < math.radians(30) and j not in out:
                out[j] = (again[j].get("heading_word") or word, text)
        return out, again

    @staticmethod
    def _around(cands: list[dict[str, Any]]) -> tuple[str, ...]:
        """What the agent sees close around it at a viewpoint, nearest first ("a white sofa 1.2 m"):
        the replay's record of the whole view, not only of the way it then took."""
        near: dict[str, float] = {}
        for c in cands:
            for o in c.get("objects", []):
                if o["distance"] <= AROUND_M:
                    near[o["name"]] = min(near.get(o["name"], math.inf), o["distance"])
        return tuple(f"{n} {d:.1f} m" for n, d in sorted(near.items(), key=lambda kv: kv[1])[:AROUND_MAX])

    def _open(self, cands: list[dict[str, Any]]) -> list[dict[str, Any]]:
        """The candidates, or none when every one points along a way found blocked from here: an agent
        wedged against furniture would otherwise pick its one blocked way again and again."""
        return [] if cands and len(self._blocked_notes(cands)) == len(cands) else cands

    def _dead_end(
        self, k: int, tau: list[Visit], history: list[str], result: NavResult
    ) -> list[dict[str, Any]]:
        """No open way: turn around and look; with none there either, walk back to the newest viewpoint
        stood at away from here (the last one may be this very spot when the agent never got off it),
        and on to older ones while the straight way to one is blocked too (wedged between furniture, the
        way the agent came may be the only way out). Returns the open candidates found, none when every
        try fails."""
        result.decisions += 1
        obs = self._moved(self.s.move_to(self.worker, math.pi, 0.0))
        cands = self._open(self._perceive(obs))
        what = "turned 180° around"
        tried: list[tuple[float, float]] = []
        here = (self._pose["x"], self._pose["y"])
        for v in reversed(tau):
            if cands or len(tried) == DEAD_END_TRIES:
                break
            if any(math.hypot(v.x - p[0], v.y - p[1]) < SAME_SPOT_M for p in [*tried, here]):
                continue  # this very spot, or one tried already
            tried.append((v.x, v.y))
            obs = self._drive_to(v.x, v.y, panorama=True)
            cands = self._open(self._perceive(obs))
            what = "turned around and walked back to the previous viewpoint" + (
                f" ({len(tried)} tried)" if len(tried) > 1 else ""
            )
        if not cands:
            cands = self._escape()
            if cands:
                what += "; then stepped off that spot"
        history.append(f"step {result.decisions}: no way on; {what}")
        self._emit("decision", sub_goal=k, choice=None, thought=f"no candidates: {what}")
        return cands

    def _escape(self) -> list[dict[str, Any]]:
        """Short steps towards each side in turn (ESCAPE_SIDES, from the heading the agent has now); the
        first that gets it off this spot, sliding along furniture if need be, looks around there. The
        waypoint predictor may propose no way out of a corner or a gap between furniture that the agent's
        body still fits out of. Returns the open candidates found, none when no side lets it move."""
        facing = self._pose["heading"]
        for side in ESCAPE_SIDES:
            start = (self._pose["x"], self._pose["y"])
            turn = wrap(self._pose["heading"] - facing + side)
            obs = self._moved(self.s.move_to(self.worker, turn, ESCAPE_M, panorama=False))
            self._emit("move", pose=self._pose, collided=obs.get("collided"), steps=obs.get("steps"))
            if math.dist(start, (self._pose["x"], self._pose["y"])) < SAME_SPOT_M:
                continue
            cands = self._open(self._perceive(self._face(self._pose["heading"])))
            if cands:
                return cands
        return []

    def _blocked_notes(self, cands: list[dict[str, Any]]) -> dict[int, str]:
        """{index: note} for candidates along a way found blocked from about where the agent stands."""
        out: dict[int, str] = {}
        for x, y, yaw in self._blocked:
            if math.hypot(self._pose["x"] - x, self._pose["y"] - y) < BLOCKED_NEAR_M:
                out.update(self._near_yaw(cands, yaw, "blocked: not this way"))
        return out

    def _tried_notes(self, cands: list[dict[str, Any]]) -> dict[int, str]:
        """{index: note} for candidates along a way a backtrack abandoned from about where the agent
        stands, with how often it was (`tsnav.kernel.history.tried`)."""
        times: dict[int, int] = {}
        for x, y, yaw in self._tried:
            if math.hypot(self._pose["x"] - x, self._pose["y"] - y) < BLOCKED_NEAR_M:
                for j in self._near_yaw(cands, yaw, ""):
                    times[j] = times.get(j, 0) + 1
        return {j: tried(n) for j, n in times.items()}

    def _near_yaw(self, cands: list[dict[str, Any]], yaw: float, note: str) -> dict[int, str]:
        """{index: note} for every candidate pointing within 30 degrees of world yaw `yaw`."""
        off = [abs(wrap(self._pose["heading"] - yaw - c["heading"])) for c in cands]
        return {j: note for j, o in enumerate(off) if o < math.radians(30)}

    def _revisits(
        self, cands: list[dict[str, Any]], tau: list[Visit], been: list[tuple[float, float]]
    ) -> dict:
        """{index: note} for candidates whose waypoint is a viewpoint the agent has stood at (odometry, as
        any robot keeps): a loop costs path length, so look now should know it is one."""
        out: dict[int, str] = {}
        for i, c in enumerate(cands):
            yaw = self._pose["heading"] - c["heading"]
            x = self._pose["x"] + c["distance"] * math.cos(yaw)
            y = self._pose["y"] + c["distance"] * math.sin(yaw)
            times = sum(1 for a, b in been if math.hypot(x - a, y - b) < REVISIT_M)
            if times == 0 and any(math.hypot(x - v.x, y - v.y) < REVISIT_M for v in tau):
                times = 1
            if times:
                out[i] = visited(times)
        return out

    @staticmethod
    def _annotated(cands: list[dict[str, Any]], notes: dict[int, str]) -> list[dict[str, Any]]:
        """Candidates with what the agent learnt about them appended to their descriptions."""
        if not notes:
            return cands
        return [
            {**c, "description": "; ".join(p for p in (c.get("description", ""), notes[i]) if p)}
            if i in notes
            else c
            for i, c in enumerate(cands)
        ]

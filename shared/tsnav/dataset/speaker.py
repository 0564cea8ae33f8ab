"""The speaker: turns a reference path through a house into an instruction a person might write.

Two steps. :func:`analyse_route` reads the house and the path only (never the simulator) and finds what a
person walking it would notice: the initial turn, the turns along the way, the rooms entered and left,
the distinctive objects passed and on which side, and where the walk ends. :func:`describe` then plans a
handful of clauses from those events and realises them in one *phrasing family* — a set of templates per
event type with its own verbs, connectives and sentence structure — in an R2R-like (short) or RxR-like
(long, detailed) style.

Families come in two disjoint groups. :data:`SEEN_FAMILIES` are for the train and val splits;
:data:`UNSEEN_FAMILIES` only for the test split and use verbs, connective phrasing and sentence shapes
(landmark-first clauses, "hang a left", "keep going till", "come to a halt beside") that never occur in
the seen ones. :data:`FAMILY_MARKERS` lists each family's distinctive phrases so that this can be checked.

The speaker only describes what the path passes: an object it mentions lies within ``PASS_RADIUS`` of a
path point (its centre within 2 m), in a room that point is in; a room it mentions contains a path point.

House frame: metres, x east, y north; headings are radians counter-clockwise from +x, so a positive
change of walking direction is a left turn and an object on the positive side of the cross product
(direction x offset) is on the walker's left.
"""

from __future__ import annotations

import itertools
import math
import re
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Literal

import numpy as np

from tsnav.world.catalogue import CATALOGUE
from tsnav.world.house import Door, House, PlacedObject, Room

# --------------------------------------------------------------------------------------------
# Tunables of the route analysis
# --------------------------------------------------------------------------------------------

STEP = 0.25  # the path is resampled at this spacing (metres) before it is read
TURN_WINDOW = 1.0  # walking direction is measured over this far before and after a point
TURN_MIN_DEG = 40.0  # a change of direction larger than this is a turn
TURN_MERGE = 1.5  # turns closer than this (along the path) are one turn
ROOM_FLICKER = 0.6  # a visit to a room shorter than this along the path is noise (doorways, corners)
PASS_RADIUS = 1.6  # objects whose footprint is this close to a path point are "passed"
WALL_MOUNT_RADIUS = 1.2  # wall-mounted things (paintings, TV, mirror) only count when this close
MAX_CENTRE = 1.95  # and whatever it mentions has its centre this close to some path point
GOAL_RADIUS = 1.5  # the stop may name an object whose footprint is this close to the goal
DOORWAY_RADIUS = 0.6  # a goal this close to a door's centre is "in the doorway"
MAX_Z = 1.8  # objects higher than this are out of sight unless wall-mounted

WORD_RANGE: dict[str, tuple[int, int]] = {"r2r": (15, 60), "rxr": (60, 180)}

Style = Literal["r2r", "rxr"]


@dataclass(frozen=True)
class Instruction:
    text: str
    style: Literal["r2r", "rxr"]
    family: str  # the phrasing family used
    sub_goals: tuple[str, ...]  # the action clauses composed, in order (for analysis; never shown)
    landmarks: tuple[int, ...]  # ids of objects the text mentions
    rooms: tuple[int, ...]  # ids of rooms the text mentions

    @property
    def words(self) -> int:
        """The instruction's length in words."""
        return len(self.text.split())


# --------------------------------------------------------------------------------------------
# Names
# --------------------------------------------------------------------------------------------

# canonical category or room type -> phrasings; the first is the plain name
SYNONYMS: dict[str, tuple[str, ...]] = {
    # rooms
    "living_room": ("living room", "lounge", "sitting room"),
    "kitchen": ("kitchen",),
    "dining_room": ("dining room", "dining area"),
    "bedroom": ("bedroom",),
    "bathroom": ("bathroom", "restroom", "washroom"),
    "office": ("office", "study"),
    "hallway": ("hallway", "hall", "corridor"),
    "laundry": ("laundry", "laundry room", "utility room"),
    # objects
    "bed": ("bed",),
    "nightstand": ("nightstand", "bedside table"),
    "wardrobe": ("wardrobe", "closet"),
    "dresser": ("dresser", "chest of drawers"),
    "desk": ("desk", "work desk"),
    "office_chair": ("office chair", "desk chair", "swivel chair"),
    "bookshelf": ("bookshelf", "bookcase", "shelf of books"),
    "filing_cabinet": ("filing cabinet", "file cabinet"),
    "monitor": ("monitor", "computer screen"),
    "sofa": ("sofa", "couch"),
    "armchair": ("armchair", "easy chair"),
    "coffee_table": ("coffee table", "low table"),
    "side_table": ("side table", "end table"),
    "tv_stand": ("TV stand", "TV cabinet", "television stand"),
    "television": ("television", "TV"),
    "rug": ("rug", "carpet"),
    "floor_lamp": ("floor lamp", "standing lamp", "lamp"),
    "table_lamp": ("table lamp", "lamp"),
    "piano": ("piano",),
    "fireplace": ("fireplace",),
    "console_table": ("console table", "hall table"),
    "potted_plant": ("potted plant", "plant", "houseplant"),
    "painting": ("painting", "picture", "framed picture"),
    "mirror": ("mirror",),
    "wall_clock": ("wall clock", "clock"),
    "trash_can": ("trash can", "bin", "wastebasket"),
    "dining_table": ("dining table", "dinner table"),
    "chair": ("chair", "wooden chair"),
    "sideboard": ("sideboard", "buffet cabinet"),
    "refrigerator": ("refrigerator", "fridge"),
    "stove": ("stove", "cooker", "oven"),
    "kitchen_sink": ("kitchen sink", "sink"),
    "kitchen_counter": ("kitchen counter", "counter", "worktop"),
    "dishwasher": ("dishwasher",),
    "kitchen_island": ("kitchen island", "island"),
    "microwave": ("microwave",),
    "toaster": ("toaster",),
    "coffee_machine": ("coffee machine", "coffee maker"),
    "toilet": ("toilet",),
    "bathroom_sink": ("bathroom sink", "sink", "washbasin"),
    "bathtub": ("bathtub", "tub", "bath"),
    "shower": ("shower", "shower cubicle"),
    "towel_rack": ("towel rack", "towel rail"),
    "bath_mat": ("bath mat", "mat"),
    "washing_machine": ("washing machine", "washer"),
    "dryer": ("dryer", "tumble dryer"),
    "laundry_basket": ("laundry basket", "hamper"),
    "storage_shelf": ("storage shelf", "metal shelf", "shelving unit"),
    "shoe_rack": ("shoe rack", "shoe shelf"),
    "coat_rack": ("coat rack", "coat stand"),
    "bench": ("bench",),
}

# How much a person notices an object (size, rarity); rugs and mats only when nothing better is there.
_SALIENCE: dict[str, float] = {
    "bed": 1.0, "sofa": 1.0, "refrigerator": 1.0, "piano": 1.0, "fireplace": 1.0, "bathtub": 0.9,
    "dining_table": 0.9, "kitchen_island": 0.9, "wardrobe": 0.9, "bookshelf": 0.8, "tv_stand": 0.8,
    "television": 0.8, "desk": 0.8, "stove": 0.8, "toilet": 0.8, "shower": 0.8, "washing_machine": 0.8,
    "dryer": 0.7, "armchair": 0.7, "coffee_table": 0.7, "dresser": 0.7, "sideboard": 0.7,
    "kitchen_sink": 0.7, "bathroom_sink": 0.7, "console_table": 0.6, "bench": 0.6, "coat_rack": 0.6,
    "shoe_rack": 0.6, "floor_lamp": 0.6, "potted_plant": 0.6, "mirror": 0.6, "painting": 0.45,
    "filing_cabinet": 0.5, "office_chair": 0.5, "storage_shelf": 0.5, "dishwasher": 0.4,
    "side_table": 0.4, "nightstand": 0.4, "laundry_basket": 0.4, "kitchen_counter": 0.3, "chair": 0.3,
    "trash_can": 0.3, "towel_rack": 0.3, "wall_clock": 0.3, "rug": 0.2, "bath_mat": 0.1,
}  # fmt: skip
_FLAT = ("rug", "bath_mat")  # things you walk over


def _wall_mounted(obj: PlacedObject) -> bool:
    kind = CATALOGUE.get(obj.category)
    return kind is not None and kind.anchor == "wall_mount"


# --------------------------------------------------------------------------------------------
# Route analysis
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Turn:
    s: float  # arc length along the path where it happens
    index: int
    direction: Literal["left", "right", "slight_left", "slight_right", "around"]
    angle: float  # signed radians, positive = left (counter-clockwise)


@dataclass(frozen=True)
class Transition:
    s: float
    index: int
    src: int  # room id left
    dst: int  # room id entered
    door: Door | None


@dataclass(frozen=True)
class Passing:
    s: float
    index: int
    obj: PlacedObject
    side: Literal["left", "right"]
    distance: float  # footprint distance from the path
    over: bool  # the path crosses it (rugs)
    salience: float
    needs_colour: bool  # its category is not unique in its room, so the colour tells it apart


@dataclass(frozen=True)
class Sighting:
    obj: PlacedObject
    where: Literal["ahead", "left", "right", "behind"]
    needs_colour: bool


@dataclass(frozen=True)
class Goal:
    kind: Literal["object", "doorway", "doorway_out", "enter", "middle", "room"]
    room: int
    obj: PlacedObject | None = None
    relation: Literal["next_to", "in_front", "on"] = "next_to"
    door: Door | None = None
    needs_colour: bool = False


@dataclass(frozen=True)
class RouteAnalysis:
    path: np.ndarray  # the resampled path (M, 2)
    s: np.ndarray  # arc length of each point
    length: float
    initial_turn: Literal["straight", "left", "right", "around"]
    initial_angle: float
    segments: tuple[tuple[int, float, float], ...]  # (room id, s start, s end) in walking order
    transitions: tuple[Transition, ...]
    turns: tuple[Turn, ...]
    passes: tuple[Passing, ...]
    goal: Goal
    start_view: tuple[Sighting, ...]
    goal_view: tuple[Sighting, ...]
    path_rooms: frozenset[int]  # every room some path point lies in (closed rectangles)


def _angle(a: np.ndarray, b: np.ndarray) -> float:
    """Signed angle from vector a to vector b, radians, counter-clockwise positive."""
    return math.atan2(a[0] * b[1] - a[1] * b[0], a[0] * b[0] + a[1] * b[1])


def _resample(path: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    seg = np.linalg.norm(np.diff(path, axis=0), axis=1)
    cum = np.concatenate([[0.0], np.cumsum(seg)])
    length = float(cum[-1])
    n = max(math.ceil(length / STEP), 1)
    s = np.linspace(0.0, length, n + 1)
    keep = np.concatenate([[True], seg > 1e-9])  # np.interp needs increasing x
    x = np.interp(s, cum[keep], path[keep, 0])
    y = np.interp(s, cum[keep], path[keep, 1])
    return np.stack([x, y], axis=1), s


def _footprint_distance(obj: PlacedObject, pts: np.ndarray) -> np.ndarray:
    """Distance from each point to the object's rotated footprint rectangle (0 inside)."""
    d = pts - np.array([obj.x, obj.y])
    c, s = math.cos(obj.yaw), math.sin(obj.yaw)
    lx = d[:, 0] * c + d[:, 1] * s
    ly = -d[:, 0] * s + d[:, 1] * c
    ex = np.maximum(np.abs(lx) - obj.width / 2, 0.0)
    ey = np.maximum(np.abs(ly) - obj.depth / 2, 0.0)
    return np.hypot(ex, ey)


def _relative(direction: np.ndarray, offset: np.ndarray) -> Literal["ahead", "left", "right", "behind"]:
    a = math.degrees(_angle(direction, offset))
    if abs(a) <= 45:
        return "ahead"
    if abs(a) >= 135:
        return "behind"
    return "left" if a > 0 else "right"


def _distinctive(house: House) -> dict[int, bool]:
    """Object id -> needs_colour for every object a person could single out in its room."""
    out: dict[int, bool] = {}
    by_room: dict[int, list[PlacedObject]] = {}
    for o in house.objects:
        by_room.setdefault(o.room, []).append(o)
    for objs in by_room.values():
        cats: dict[str, int] = {}
        pairs: dict[tuple[str, str], int] = {}
        for o in objs:
            cats[o.category] = cats.get(o.category, 0) + 1
            pairs[(o.category, o.colour)] = pairs.get((o.category, o.colour), 0) + 1
        for o in objs:
            if cats[o.category] == 1:
                out[o.id] = False
            elif pairs[(o.category, o.colour)] == 1:
                out[o.id] = True
    return out


def _eligible(obj: PlacedObject) -> bool:
    """Objects that can be a landmark at all: standing on the floor (hosts, not what is on them)."""
    if obj.on is not None:
        return False  # name the host instead: it is a candidate of its own
    return obj.z < MAX_Z or _wall_mounted(obj)


def _rooms_containing(rooms: Sequence[Room], x: float, y: float) -> list[int]:
    return [r.id for r in rooms if r.rect.contains(x, y)]


def _smooth_rooms(labels: list[int], contain: list[list[int]], s: np.ndarray) -> list[list[int]]:
    """Runs [room, i0, i1] of the walked rooms with doorway and corner flicker removed."""
    runs = []
    for i, lab in enumerate(labels):
        if runs and runs[-1][0] == lab:
            runs[-1][2] = i
        else:
            runs.append([lab, i, i])

    def run_len(r):
        return float(s[r[2]] - s[r[1]]) + STEP

    def merge_adjacent():
        out = [runs[0]]
        for r in runs[1:]:
            if r[0] == out[-1][0]:
                out[-1][2] = r[2]
            else:
                out.append(r)
        return out

    changed = True
    while changed and len(runs) > 1:
        changed = False
        # points on a shared wall line (doorways) belong to a neighbouring run's room as well
        for k, r in enumerate(runs):
            for nb in (k - 1, k + 1):
                on_wall = 0 <= nb < len(runs) and all(
                    runs[nb][0] in contain[i] for i in range(r[1], r[2] + 1)
                )
                if on_wall and run_len(r) < ROOM_FLICKER:
                    r[0] = runs[nb][0]
                    changed = True
                    break
        runs = merge_adjacent()
        if changed:
            continue
        # short interior visits (cutting a corner of a room) go to the longer neighbour
        interior = [k for k in range(1, len(runs) - 1) if run_len(runs[k]) < ROOM_FLICKER]
        if interior:
            k = min(interior, key=lambda k: run_len(runs[k]))
            prev, nxt = runs[k - 1], runs[k + 1]
            runs[k][0] = prev[0] if run_len(prev) >= run_len(nxt) else nxt[0]
            runs = merge_adjacent()
            changed = True
    return runs


def _detect_turns(p: np.ndarray, s: np.ndarray) -> list[tuple[int, float]]:
    """Turns along the path as (point index, signed angle): peaks of the change of direction over
    TURN_WINDOW either side beyond TURN_MIN_DEG; turns within TURN_MERGE of each other become their net
    turn, or none if that is small."""
    n = len(p)
    length = float(s[-1])
    if length < 2 * STEP:
        return []
    back = np.searchsorted(s, s - TURN_WINDOW, side="left").clip(0, n - 1)
    ahead = np.searchsorted(s, s + TURN_WINDOW, side="right").clip(0, n - 1)
    theta = np.zeros(n)
    for i in range(1, n - 1):
        b = p[i] - p[back[i]]
        a = p[ahead[i]] - p[i]
        if np.linalg.norm(b) < 0.4 * TURN_WINDOW or np.linalg.norm(a) < 0.4 * TURN_WINDOW:
            continue
        theta[i] = _angle(b, a)
    thr = math.radians(TURN_MIN_DEG)
    raw: list[tuple[int, float]] = []
    i = 0
    while i < n:
        if abs(theta[i]) > thr:
            j = i
            while j + 1 < n and abs(theta[j + 1]) > thr and np.sign(theta[j + 1]) == np.sign(theta[i]):
                j += 1
            k = i + int(np.argmax(np.abs(theta[i : j + 1])))
            raw.append((k, float(theta[k])))
            i = j + 1
        else:
            i += 1

    def span_angle(i0: int, i1: int) -> float:
        b = p[i0] - p[back[i0]]
        a = p[ahead[i1]] - p[i1]
        if np.linalg.norm(a) < 1e-6 or np.linalg.norm(b) < 1e-6:
            return 0.0
        return _angle(b, a)

    merged = True
    while merged:
        merged = False
        for t in range(len(raw) - 1):
            (i0, _), (i1, _) = raw[t], raw[t + 1]
            if s[i1] - s[i0] <= TURN_MERGE:
                net = span_angle(i0, i1)
                repl = [] if abs(net) <= thr else [((i0 + i1) // 2, net)]
                raw = raw[:t] + repl + raw[t + 2 :]
                merged = True
                break
    return raw


def _classify_turn(angle: float) -> Literal["left", "right", "slight_left", "slight_right", "around"]:
    a = abs(math.degrees(angle))
    side = "left" if angle > 0 else "right"
    if a > 150:
        return "around"
    if a < 65:
        return "slight_left" if side == "left" else "slight_right"
    return side  # type: ignore[return-value]


def analyse_route(house: House, path: np.ndarray, start_heading: float) -> RouteAnalysis:
    """What a person walking `path` (N, 2) from `start_heading` notices, from the house and path only."""
    raw = np.asarray(path, dtype=np.float64)
    if raw.ndim != 2 or raw.shape[0] < 2 or raw.shape[1] < 2:
        raise ValueError(f"path must be an (N>=2, 2) array of points, got shape {raw.shape}")
    raw = raw[:, :2]
    if not np.all(np.isfinite(raw)) or not math.isfinite(float(start_heading)):
        raise ValueError("path and start heading must be finite")
    p, s = _resample(raw)
    length = float(s[-1])
    if length < 1e-6:
        raise ValueError("path has zero length")
    contain, runs = _room_runs(house, p, s)
    path_rooms = frozenset(r for c in contain for r in c)
    heading = np.array([math.cos(start_heading), math.sin(start_heading)])
    first_dir, init_angle, initial, turns = _initial_and_turns(p, s, heading)

    def tangent(i: int) -> np.ndarray:
        n = len(p)
        t = p[min(i + 2, n - 1)] - p[max(i - 2, 0)]
        return t if np.linalg.norm(t) > 1e-9 else first_dir

    distinct = _distinctive(house)
    passes = _passes(house, raw, p, s, contain, path_rooms, distinct, tangent)
    g = p[-1]
    goal_rooms = _rooms_containing(house.rooms, g[0], g[1]) or [runs[-1][0]]
    goal = _goal(house, p, s, runs, goal_rooms, path_rooms, distinct)
    skip = {goal.obj.id} if goal.obj is not None else set()
    passes = [ps for ps in passes if ps.obj.id not in skip and 0.5 <= ps.s <= length - 1.0]
    passes.sort(key=lambda ps: (ps.s, ps.obj.id))
    goal_dir = p[-1] - p[int(np.searchsorted(s, max(length - TURN_WINDOW, 0.0)).clip(0, len(p) - 1))]
    if np.linalg.norm(goal_dir) < 1e-9:
        goal_dir = tangent(len(p) - 1)
    start_rooms = [r for r in _rooms_containing(house.rooms, p[0][0], p[0][1]) if r == runs[0][0]] or [
        runs[0][0]
    ]
    start_view = _sightings(house, distinct, p[0], heading, start_rooms, set())
    goal_view = tuple(
        v for v in _sightings(house, distinct, g, goal_dir, goal_rooms, skip) if v.where != "behind"
    )
    return RouteAnalysis(
        path=p,
        s=s,
        length=length,
        initial_turn=initial,  # type: ignore[arg-type]
        initial_angle=init_angle,
        segments=tuple((r[0], float(s[r[1]]), float(s[r[2]])) for r in runs),
        transitions=_transitions(house, p, s, runs),
        turns=turns,
        passes=tuple(passes),
        goal=goal,
        start_view=start_view,
        goal_view=goal_view,
        path_rooms=path_rooms,
    )


def _room_runs(house: House, p: np.ndarray, s: np.ndarray) -> tuple[list[list[int]], list]:
    """The rooms each resampled point lies in, and the smoothed runs of one room along the path (a point
    outside every room, in a doorway, takes the room before it)."""
    n = len(p)
    contain = [_rooms_containing(house.rooms, x, y) for x, y in p]
    labels = [c[0] if c else -1 for c in contain]
    if all(lab < 0 for lab in labels):
        raise ValueError("path lies outside the house")
    for i in range(1, n):  # fill gaps outside every room from the previous point
        if labels[i] < 0:
            labels[i] = labels[i - 1]
    for i in range(n - 2, -1, -1):
        if labels[i] < 0:
            labels[i] = labels[i + 1]
    return contain, _smooth_rooms(labels, contain, s)


def _transitions(house: House, p: np.ndarray, s: np.ndarray, runs: list) -> tuple[Transition, ...]:
    """Each change of room along the path, with the door between the two rooms it went through (within
    1.5 m of the crossing), if any."""
    transitions = []
    for a, b in itertools.pairwise(runs):
        i = b[1]
        door = None
        best = 1.5
        for d in house.doors:
            if set(d.rooms) == {a[0], b[0]}:
                dist = float(
                    np.min(np.hypot(p[max(i - 2, 0) : i + 2, 0] - d.x, p[max(i - 2, 0) : i + 2, 1] - d.y))
                )
                if dist < best:
                    door, best = d, dist
        transitions.append(Transition(float(s[i]), i, a[0], b[0], door))
    return tuple(transitions)


def _initial_and_turns(
    p: np.ndarray, s: np.ndarray, heading: np.ndarray
) -> tuple[np.ndarray, float, str, tuple[Turn, ...]]:
    """The way first walked, the initial turn from the start heading (its angle and word: a turn right
    at the start is that turn), and the turns after it."""
    n, length = len(p), float(s[-1])
    turns_raw = _detect_turns(p, s)
    first_dir_idx = int(np.searchsorted(s, min(TURN_WINDOW, length)).clip(0, n - 1))
    first_dir = p[first_dir_idx] - p[0]
    if turns_raw and s[turns_raw[0][0]] < TURN_WINDOW:  # a turn right at the start is the initial turn
        k = turns_raw.pop(0)[0]
        j = int(np.searchsorted(s, s[k] + TURN_WINDOW).clip(0, n - 1))
        if np.linalg.norm(p[j] - p[k]) > 1e-6:
            first_dir = p[j] - p[k]
    init_angle = _angle(heading, first_dir) if np.linalg.norm(first_dir) > 1e-9 else 0.0
    a = abs(math.degrees(init_angle))
    initial = "straight" if a <= 35 else "around" if a > 140 else "left" if init_angle > 0 else "right"
    turns = tuple(
        Turn(float(s[k]), k, _classify_turn(ang), ang) for k, ang in turns_raw if s[k] < length - 0.3
    )
    return first_dir, init_angle, initial, turns


def _passes(
    house: House,
    raw: np.ndarray,
    p: np.ndarray,
    s: np.ndarray,
    contain: list[list[int]],
    path_rooms: frozenset[int],
    distinct: dict[int, bool],
    tangent: Callable[[int], np.ndarray],
) -> list[Passing]:
    """The distinctive objects the path walks by (within reach of their footprint, in a room it goes
    through), each at its nearest point, on its side, with its salience."""
    passes = []
    for obj in house.objects:
        if obj.id not in distinct or not _eligible(obj) or obj.room not in path_rooms:
            continue
        mask = np.array([obj.room in c for c in contain])
        if not mask.any():
            continue
        fd = np.where(mask, _footprint_distance(obj, p), np.inf)
        i = int(np.argmin(fd))
        radius = WALL_MOUNT_RADIUS if _wall_mounted(obj) else PASS_RADIUS
        centre = np.array([obj.x, obj.y])
        if fd[i] > radius or np.linalg.norm(p[i] - centre) > MAX_CENTRE:
            continue
        if np.min(np.linalg.norm(raw - centre, axis=1)) > MAX_CENTRE and fd[i] > 0:
            continue  # the caller's own points are the reference
        if obj.category in _FLAT and fd[i] > 0:
            continue  # a rug beside the path is not a landmark
        side = "left" if _angle(tangent(i), centre - p[i]) > 0 else "right"
        sal = _SALIENCE.get(obj.category, 0.3) * (0.75 if distinct[obj.id] else 1.0) - 0.1 * float(fd[i])
        passes.append(
            Passing(float(s[i]), i, obj, side, float(fd[i]), bool(fd[i] == 0), sal, distinct[obj.id])
        )
    return passes


def _goal(
    house: House,
    p: np.ndarray,
    s: np.ndarray,
    runs: list,
    goal_rooms: list[int],
    path_rooms: frozenset[int],
    distinct: dict[int, bool],
) -> Goal:
    """Where the path ends: by the most telling object within reach (next to it, in front of it, or on a
    flat one), else by the room (_goal_without_object)."""
    g = p[-1]
    near_goal = []
    for obj in house.objects:
        if obj.id not in distinct or not _eligible(obj) or obj.room not in goal_rooms:
            continue
        fd = float(_footprint_distance(obj, g[None])[0])
        centre = np.array([obj.x, obj.y])
        limit = 1.0 if _wall_mounted(obj) else GOAL_RADIUS
        if fd <= limit and np.linalg.norm(centre - g) <= MAX_CENTRE:
            near_goal.append((fd - 0.5 * _SALIENCE.get(obj.category, 0.3), fd, obj))
    near_goal.sort(key=lambda t: (t[0], t[2].id))
    if not near_goal:
        rooms_by_id = {r.id: r for r in house.rooms}
        return _goal_without_object(house, p, s, g, runs, goal_rooms, path_rooms, rooms_by_id, runs[-1][0])
    _, fd, obj = near_goal[0]
    rel: Literal["next_to", "in_front", "on"] = "next_to"
    if obj.category in _FLAT and fd == 0:
        rel = "on"
    else:
        d = g - np.array([obj.x, obj.y])
        c, sn = math.cos(obj.yaw), math.sin(obj.yaw)
        lx, ly = d[0] * c + d[1] * sn, -d[0] * sn + d[1] * c
        if _wall_mounted(obj) or (ly > obj.depth / 2 and abs(lx) <= obj.width / 2 + 0.25):
            rel = "in_front"
    return Goal("object", obj.room, obj, rel, needs_colour=distinct[obj.id])


def _sightings(
    house: House, distinct: dict[int, bool], point: np.ndarray, direction: np.ndarray, rooms, exclude
) -> tuple[Sighting, ...]:
    """The distinctive objects within reach of `point` in `rooms` (none in `exclude`, no flat ones), most
    salient first, each where it lies seen facing `direction`."""
    out = []
    for obj in house.objects:
        if obj.id in exclude or obj.id not in distinct or not _eligible(obj) or obj.room not in rooms:
            continue
        fd = float(_footprint_distance(obj, point[None])[0])
        centre = np.array([obj.x, obj.y])
        limit = 1.0 if _wall_mounted(obj) else GOAL_RADIUS
        if fd <= limit and np.linalg.norm(centre - point) <= MAX_CENTRE and obj.category not in _FLAT:
            out.append((-_SALIENCE.get(obj.category, 0.3), obj.id, obj))
    out.sort(key=lambda t: (t[0], t[1]))
    return tuple(
        Sighting(o, _relative(direction, np.array([o.x, o.y]) - point), distinct[o.id]) for *_, o in out
    )


def _goal_without_object(house, p, s, g, runs, goal_rooms, path_rooms, rooms_by_id, last_room) -> Goal:
    """The goal when no object is near it: a doorway (into a room, or out of the one just walked), just
    inside the last room entered, its middle, or anywhere in it."""
    length = float(s[-1])
    back = int(np.searchsorted(s, max(length - 0.75, 0.0)).clip(0, len(p) - 1))
    came_from_c = _rooms_containing(house.rooms, p[back][0], p[back][1])
    came_from = last_room if last_room in came_from_c else (came_from_c[0] if came_from_c else last_room)
    for door in house.doors:
        if min(door.rooms) < 0:
            continue
        if math.hypot(g[0] - door.x, g[1] - door.y) > max(DOORWAY_RADIUS, door.width / 2):
            continue
        here = [r for r in door.rooms if r in goal_rooms and r in path_rooms]
        if not here:
            continue
        if len(here) == 2:
            into = here[0] if here[1] == came_from else here[1]
            return Goal("doorway", into, door=door)
        r = here[0]
        if r == came_from:
            return Goal("doorway_out", r, door=door)
        return Goal("doorway", r, door=door)
    room = rooms_by_id[last_room]
    if len(runs) > 1 and length - float(s[runs[-1][1]]) <= 1.5:
        return Goal("enter", last_room)
    cx, cy = room.rect.centre
    if abs(g[0] - cx) <= 0.2 * room.rect.width and abs(g[1] - cy) <= 0.2 * room.rect.depth:
        return Goal("middle", last_room)
    return Goal("room", last_room)


# --------------------------------------------------------------------------------------------
# Phrasing families
# --------------------------------------------------------------------------------------------
# Placeholders: {room} a room noun phrase, {obj}/{anchor}/{obj1}/{obj2} object noun phrases,
# {dir} left/right, {side} left/right, {dist} a rough distance, {rel} a stop relation, {where} a place
# relative to the walker, {portal} doorway/entrance. "until" templates attach to the previous clause.

_F = dict[str, tuple[str, ...]]

_PLAIN: _F = {
    "exit_into": ("walk out of {via} into {room}", "go out of {via} into {room}"),
    "end": ("You are now in {room}.", "You should now be in {room}."),
    "via": ("walk through {via} into {room}", "go through {via} and into {room}"),
    "init.left": ("turn left", "turn to your left"),
    "init.right": ("turn right", "turn to your right"),
    "init.around": ("turn around", "turn all the way around"),
    "init.straight": ("go straight", "walk straight ahead"),
    "exit": ("walk out of {room}", "exit {room}", "go out of {room}"),
    "hall.long": ("walk down {room}", "go down {room}", "walk along {room}"),
    "hall.short": ("go into {room}", "walk into {room}"),
    "enter.door": (
        "go through the doorway into {room}",
        "walk through the door into {room}",
        "walk into {room}",
    ),
    "enter.opening": ("walk into {room}", "go into {room}"),
    "enter.until": ("until you reach {room}", "until you get to {room}"),
    "turn": ("turn {dir}",),
    "turn.anchor": ("turn {dir} at {anchor}",),
    "turn.slight": ("turn slightly {dir}", "veer {dir}"),
    "turn.around": ("turn around",),
    "pass": ("walk past {obj}", "go past {obj}"),
    "pass.side": ("walk past {obj} on your {side}", "go past {obj}, keeping it on your {side}",
                  "walk forward with {obj} on your {side}"),
    "pass.over": ("walk across {obj}",),
    "between": ("walk between {obj1} and {obj2}", "go between {obj1} and {obj2}"),
    "walk": ("walk forward {dist}", "go straight for {dist}"),
    "approach": ("walk towards {obj}",),
    "stop.object": ("stop {rel} {obj}",),
    "stop.on": ("stop on {obj}",),
    "stop.after": ("stop {rel} it",),
    "stop.doorway": ("wait in the {portal} of {room}", "stop in the {portal} of {room}"),
    "stop.doorway_out": ("stop in the {portal} leading out of {room}",),
    "stop.enter": ("stop once you enter {room}", "stop just inside {room}"),
    "stop.middle": ("stop in the middle of {room}",),
    "stop.room": ("stop inside {room}", "wait in {room}"),
    "rel.next_to": ("next to", "beside", "by"),
    "rel.in_front": ("in front of",),
    "view": ("You will see {obj} {where}.",),
    "where.left": ("on your left",),
    "where.right": ("on your right",),
    "where.ahead": ("in front of you",),
    "start": ("You are standing in {room}.", "You start in {room}."),
    "start.obj": ("You are standing in {room} next to {obj}.", "You start in {room}, near {obj}."),
    "join": (" and ", ", and then ", " and then "),
}  # fmt: skip

_SEQUENTIAL: _F = {
    "exit_into": ("head out of {via} into {room}",),
    "end": ("You will then be in {room}.",),
    "via": ("head through {via} into {room}", "move through {via} into {room}"),
    "init.left": ("turn left", "take a left"),
    "init.right": ("turn right", "take a right"),
    "init.around": ("turn around",),
    "init.straight": ("head straight ahead",),
    "exit": ("head out of {room}", "move out of {room}"),
    "hall.long": ("head down {room}", "move along {room}"),
    "hall.short": ("head into {room}",),
    "enter.door": ("head through the doorway into {room}", "move through the door into {room}"),
    "enter.opening": ("head into {room}", "move into {room}"),
    "enter.until": ("until you are in {room}",),
    "turn": ("take a {dir}", "turn {dir}"),
    "turn.anchor": ("take a {dir} at {anchor}", "turn {dir} when you reach {anchor}"),
    "turn.slight": ("take a slight {dir}", "turn slightly {dir}"),
    "turn.around": ("turn around",),
    "pass": ("head past {obj}", "move past {obj}"),
    "pass.side": (
        "head past {obj} so that it is on your {side}",
        "move past {obj}, which will be on your {side}",
    ),
    "pass.over": ("move across {obj}",),
    "between": ("head between {obj1} and {obj2}",),
    "walk": ("head forward {dist}", "move ahead {dist}"),
    "approach": ("head towards {obj}",),
    "stop.object": ("stop {rel} {obj}", "wait {rel} {obj}"),
    "stop.on": ("stop on {obj}",),
    "stop.after": ("stop {rel} it",),
    "stop.doorway": ("wait in the {portal} of {room}",),
    "stop.doorway_out": ("wait in the {portal} leading out of {room}",),
    "stop.enter": ("stop as you enter {room}",),
    "stop.middle": ("wait in the middle of {room}",),
    "stop.room": ("stop inside {room}",),
    "rel.next_to": ("beside", "next to"),
    "rel.in_front": ("in front of",),
    "view": ("{obj} will be {where}.",),
    "where.left": ("on your left",),
    "where.right": ("on your right",),
    "where.ahead": ("in front of you",),
    "start": ("You are in {room}.",),
    "start.obj": ("You are in {room}, next to {obj}.",),
    "join": (" and ",),
    "open.first": ("First, ",),
    "open.middle": ("Then ", "Next, ", "After that, "),
    "open.last": ("Finally, ",),
}  # fmt: skip

_FORMAL: _F = {
    "exit_into": ("proceed out of {via} into {room}", "exit {via} into {room}"),
    "end": ("You should now be inside {room}.",),
    "via": ("proceed through {via} into {room}", "continue through {via} into {room}"),
    "init.left": ("make a left turn", "turn to the left"),
    "init.right": ("make a right turn", "turn to the right"),
    "init.around": ("turn to face the opposite direction", "turn around"),
    "init.straight": ("proceed straight ahead",),
    "exit": ("proceed out of {room}", "exit {room}"),
    "hall.long": ("proceed down {room}", "continue along {room}"),
    "hall.short": ("proceed into {room}",),
    "enter.door": ("proceed through the doorway into {room}", "enter {room} through the doorway"),
    "enter.opening": ("enter {room}", "continue into {room}"),
    "enter.until": ("until you arrive in {room}",),
    "turn": ("make a {dir} turn", "turn to the {dir}"),
    "turn.anchor": ("make a {dir} turn at {anchor}",),
    "turn.slight": ("turn slightly to the {dir}",),
    "turn.around": ("turn around",),
    "pass": ("continue past {obj}", "proceed past {obj}"),
    "pass.side": ("continue past {obj}, keeping it on your {side}", "proceed with {obj} on your {side}"),
    "pass.over": ("continue across {obj}",),
    "between": ("proceed between {obj1} and {obj2}",),
    "walk": ("continue forward for {dist}", "proceed ahead for {dist}"),
    "approach": ("continue towards {obj}",),
    "stop.object": ("stop when you are {rel} {obj}", "come to a stop {rel} {obj}"),
    "stop.on": ("come to a stop on {obj}",),
    "stop.after": ("come to a stop {rel} it",),
    "stop.doorway": ("come to a stop in the {portal} of {room}",),
    "stop.doorway_out": ("come to a stop in the {portal} leading out of {room}",),
    "stop.enter": ("stop as soon as you enter {room}",),
    "stop.middle": ("come to a stop in the middle of {room}",),
    "stop.room": ("come to a stop inside {room}",),
    "rel.next_to": ("directly beside", "next to"),
    "rel.in_front": ("directly in front of",),
    "view": ("{obj} should be {where}.",),
    "where.left": ("on your left",),
    "where.right": ("on your right",),
    "where.ahead": ("in front of you",),
    "start": ("You are positioned in {room}.",),
    "start.obj": ("You are positioned in {room}, close to {obj}.",),
    "join": (", then ", " and "),
}  # fmt: skip

_COMPACT: _F = {
    "exit_into": ("exit {via} into {room}", "leave {via} for {room}"),
    "end": ("You are now in {room}.",),
    "via": ("go through {via} into {room}",),
    "init.left": ("turn left",),
    "init.right": ("turn right",),
    "init.around": ("turn around",),
    "init.straight": ("go straight",),
    "exit": ("exit {room}", "leave {room}"),
    "hall.long": ("go down {room}",),
    "hall.short": ("go into {room}",),
    "enter.door": ("go through the door into {room}", "enter {room}"),
    "enter.opening": ("enter {room}", "go into {room}"),
    "turn": ("turn {dir}",),
    "turn.anchor": ("turn {dir} at {anchor}",),
    "turn.slight": ("veer {dir}",),
    "turn.around": ("turn around",),
    "pass": ("pass {obj}",),
    "pass.side": ("pass {obj} on your {side}",),
    "pass.over": ("cross {obj}",),
    "between": ("go between {obj1} and {obj2}",),
    "walk": ("go forward {dist}",),
    "approach": ("go towards {obj}",),
    "stop.object": ("stop at {obj}", "stop {rel} {obj}"),
    "stop.on": ("stop on {obj}",),
    "stop.after": ("stop {rel} it",),
    "stop.doorway": ("stop in the {portal} of {room}",),
    "stop.doorway_out": ("stop in the {portal} leading out of {room}",),
    "stop.enter": ("stop just inside {room}",),
    "stop.middle": ("stop in the middle of {room}",),
    "stop.room": ("stop in {room}",),
    "rel.next_to": ("next to", "by"),
    "rel.in_front": ("in front of",),
    "view": ("{obj} is {where}.",),
    "where.left": ("on your left",),
    "where.right": ("on your right",),
    "where.ahead": ("ahead of you",),
    "start": ("You start in {room}.",),
    "start.obj": ("You start in {room} by {obj}.",),
    "join": (", ",),
}  # fmt: skip

_CASUAL: _F = {
    "exit_into": ("make your way out of {via} into {room}", "duck out of {via} into {room}"),
    "end": ("You'll find yourself in {room}.",),
    "via": ("cut through {via} into {room}", "make your way through {via} into {room}"),
    "init.left": ("hang a left",),
    "init.right": ("hang a right",),
    "init.around": ("spin around", "spin all the way round"),
    "init.straight": ("keep going straight",),
    "exit": ("make your way out of {room}", "get out of {room}", "duck out of {room}"),
    "hall.long": ("make your way along {room}", "cruise down {room}"),
    "hall.short": ("pop into {room}",),
    "enter.door": ("duck through the doorway into {room}", "make your way through the door into {room}"),
    "enter.opening": ("pop into {room}", "make your way into {room}"),
    "enter.until": ("till you hit {room}", "till you're in {room}"),
    "turn": ("hang a {dir}",),
    "turn.anchor": ("hang a {dir} by {anchor}",),
    "turn.slight": ("bear {dir}",),
    "turn.around": ("spin around",),
    "pass": ("keep going by {obj}", "stroll by {obj}"),
    "pass.side": (
        "stroll by {obj}, leaving it off to your {side}",
        "keep going with {obj} off to your {side}",
    ),
    "pass.over": ("stroll across {obj}",),
    "between": ("squeeze through with {obj1} on one side and {obj2} on the other",),
    "walk": ("keep going for {dist}",),
    "approach": ("aim for {obj}",),
    "stop.object": ("come to a halt {rel} {obj}", "pull up {rel} {obj}"),
    "stop.on": ("come to a halt on {obj}",),
    "stop.after": ("come to a halt {rel} it",),
    "stop.doorway": ("come to a halt in the {portal} of {room}",),
    "stop.doorway_out": ("pull up in the {portal} out of {room}",),
    "stop.enter": ("come to a halt as soon as you're inside {room}",),
    "stop.middle": ("come to a halt in the centre of {room}",),
    "stop.room": ("pull up inside {room}",),
    "rel.next_to": ("beside", "alongside"),
    "rel.in_front": ("facing",),
    "view": ("Off to your {side} there'll be {obj}.",),
    "view.ahead": ("Right in front of you there'll be {obj}.",),
    "start": ("You're in {room}.",),
    "start.obj": ("You're in {room}, by {obj}.",),
    "join": (" and ", ", and "),
}  # fmt: skip

_LANDMARK_FIRST: _F = {
    "exit_into": ("get yourself out of {via} and into {room}",),
    "end": ("By now you'll be in {room}.",),
    "via": ("carry on through {via} and into {room}",),
    "init.left": ("to begin, swing left",),
    "init.right": ("to begin, swing right",),
    "init.around": ("to begin, swing all the way round",),
    "init.straight": ("to begin, face straight ahead",),
    "exit": ("get yourself out of {room}", "with the door in sight, get out of {room}"),
    "hall.long": ("once you're in {room}, carry on along it",),
    "hall.short": ("carry on into {room}",),
    "enter.door": (
        "once you're through the doorway, you'll be in {room}",
        "carry on through the doorway into {room}",
    ),
    "enter.opening": ("carry on into {room}", "once you spot {room} ahead, carry on into it"),
    "turn": ("at the corner, swing {dir}", "where the route bends, swing {dir}"),
    "turn.anchor": ("once you see {anchor}, swing {dir}", "as soon as you reach {anchor}, swing {dir}"),
    "turn.slight": ("where the route bends, drift {dir}",),
    "turn.around": ("at this point, swing all the way round",),
    "pass": ("once you spot {obj}, carry on beyond it", "carry on beyond {obj}"),
    "pass.side": ("once you spot {obj} off to your {side}, carry on beyond it",
                  "with {obj} off to your {side}, carry on"),
    "pass.over": ("once you spot {obj} on the floor, carry on across it",),
    "between": ("with {obj1} on one side and {obj2} on the other, carry on",),
    "walk": ("carry straight on for {dist}",),
    "approach": ("once you spot {obj}, aim for it",),
    "stop.object": ("your destination is {rel} {obj}", "the spot you want is {rel} {obj}"),
    "stop.on": ("your destination is on {obj}",),
    "stop.after": ("your destination is {rel} it",),
    "stop.doorway": ("your destination is the {portal} of {room}",),
    "stop.doorway_out": ("your destination is the {portal} out of {room}",),
    "stop.enter": ("as soon as you're inside {room}, you've arrived",),
    "stop.middle": ("your destination is the centre of {room}",),
    "stop.room": ("once you're inside {room}, you've arrived",),
    "rel.next_to": ("right beside", "alongside"),
    "rel.in_front": ("facing",),
    "view": ("{obj} will sit just off to your {side}.",),
    "view.ahead": ("{obj} will be right in front of you.",),
    "start": ("You begin in {room}.",),
    "start.obj": ("You begin in {room}, beside {obj}.",),
    "join": (", and ",),
}  # fmt: skip

_FAMILIES: dict[str, _F] = {
    "plain": _PLAIN,
    "sequential": _SEQUENTIAL,
    "formal": _FORMAL,
    "compact": _COMPACT,
    "casual": _CASUAL,
    "landmark_first": _LANDMARK_FIRST,
}
SEEN_FAMILIES: tuple[str, ...] = ("plain", "sequential", "formal", "compact")
UNSEEN_FAMILIES: tuple[str, ...] = ("casual", "landmark_first")

# Words and phrases only the seen or only the unseen families use (matched on word boundaries, any case).
_SEEN_WORDS = ("walk", "go", "head", "move", "proceed", "continue", "turn", "exit", "leave", "enter", "stop",
               "wait", "pass", "past", "until", "then", "next", "first", "finally", "after that", "towards",
               "keeping", "between", "take a", "make a", "veer")  # fmt: skip
_UNSEEN_WORDS = ("make your way", "hang a", "keep going", "till", "come to a halt", "pull up", "bear",
                 "swing", "once you see", "once you spot", "as soon as you reach", "carry on", "destination",
                 "off to your", "duck", "pop into", "stroll", "aim for", "spot you want")  # fmt: skip
FAMILY_MARKERS: dict[str, tuple[str, ...]] = {
    "plain": ("walk", "go", "turn", "stop", "exit", "until", "past"),
    "sequential": ("first", "then", "next", "after that", "finally", "head", "move", "take a"),
    "formal": ("proceed", "continue", "make a", "come to a stop", "directly", "stop when you are", "enter",
               "turn to the", "positioned"),
    "compact": ("exit", "leave", "pass", "stop at", "enter", "go", "turn", "stop"),
    "casual": ("make your way", "hang a", "keep going", "till", "come to a halt", "pull up", "duck",
               "pop into", "stroll", "aim for", "spin"),
    "landmark_first": ("once you see", "once you spot", "as soon as you", "carry on", "swing", "destination",
                       "spot you want", "to begin", "you've arrived"),
}  # fmt: skip
SEEN_MARKERS: tuple[str, ...] = _SEEN_WORDS
UNSEEN_MARKERS: tuple[str, ...] = _UNSEEN_WORDS


def contains_marker(text: str, markers: Sequence[str]) -> list[str]:
    """The markers that occur in `text` as whole words (case-insensitive)."""
    low = text.lower()
    return [m for m in markers if re.search(r"(?<![a-z'])" + re.escape(m) + r"(?![a-z'])", low)]


# Rough distances: seen families count steps and metres, unseen ones paces and stretches.
_NUMBERS = ("zero", "one", "two", "three", "four", "five", "six", "seven", "eight", "nine", "ten", "eleven",
            "twelve")  # fmt: skip


def _distance_phrase(d: float, unseen: bool, rng: np.random.Generator) -> str:
    """A rough distance in words: steps or metres for the seen families, paces, stretches or metres for the
    unseen ones."""
    steps = max(round(d / 0.7), 1)
    metres = max(round(d), 1)
    if unseen:
        if d < 1.2:
            return "a pace or two"
        if steps <= 5:
            return f"roughly {_NUMBERS[steps]} paces"
        if d <= 4.5:
            return str(rng.choice(["a short stretch", f"roughly {_NUMBERS[metres]} metres"]))
        return f"a good {_NUMBERS[min(metres, 12)]} metres"
    if d < 1.2:
        return "a couple of steps"
    if steps <= 5:
        return f"about {_NUMBERS[steps]} steps"
    if d <= 4.5:
        return str(rng.choice(["a few metres", f"about {_NUMBERS[metres]} metres"]))
    return f"about {_NUMBERS[min(metres, 12)]} metres"


# --------------------------------------------------------------------------------------------
# Planning: which events become clauses
# --------------------------------------------------------------------------------------------


@dataclass
class _Step:
    kind: str  # init, exit, hall, enter, turn, pass, between, walk, approach, stop
    s: float
    priority: float
    params: dict = field(default_factory=dict)


def _plan(a: RouteAnalysis, house: House, style: Style, rng: np.random.Generator, detail: int) -> list[_Step]:
    """The steps an instruction for route `a` says, in walking order: rooms, turns, landmarks, the stop;
    rough distances for RxR, and as many as the style's length allows. `rng` draws in a fixed order, so
    the same seed writes the same instruction."""
    steps = _room_steps(a, {r.id: r for r in house.rooms}, style, rng)
    steps += _landmark_steps(a, style, rng, detail)
    steps = _end_steps(a, steps, style, rng)
    if style == "rxr" and detail >= 0:
        steps = _with_distances(steps, detail)
    return _fit_length(steps, style, rng, detail)


def _room_steps(a: RouteAnalysis, rooms: dict, style: Style, rng: np.random.Generator) -> list[_Step]:
    """The initial turn, then each room left, entered or walked along (a hallway)."""
    steps: list[_Step] = []
    if a.initial_turn != "straight":
        steps.append(_Step("init", 0.0, 9.0, {"dir": a.initial_turn}))
    elif style == "rxr" or rng.random() < 0.25:
        steps.append(_Step("init", 0.0, 1.0, {"dir": "straight"}))
    first_room = a.segments[0][0]
    first_len = a.segments[0][2] - a.segments[0][1]
    if a.transitions:
        if rooms[first_room].type == "hallway":
            if first_len >= 2.5:
                steps.append(_Step("hall", 0.01, 6.5, {"room": first_room, "long": True}))
        else:
            # said where the path leaves the room: what it passes in there comes first
            steps.append(_Step("exit", max(a.transitions[0].s - 0.01, 0.01), 8.5, {"room": first_room}))
    goal_room = a.segments[-1][0]
    for k, t in enumerate(a.transitions):
        seg = a.segments[k + 1]
        if rooms[t.dst].type == "hallway":
            long = seg[2] - seg[1] >= 2.5
            steps.append(_Step("hall", t.s, 6.0 if long else 4.0, {"room": t.dst, "long": long}))
        else:
            kind = t.door.kind if t.door is not None else "opening"
            pr = 8.0 if t.dst == goal_room and k == len(a.transitions) - 1 else 7.0
            steps.append(_Step("enter", t.s, pr, {"room": t.dst, "door": kind}))
    return steps


def _landmark_steps(a: RouteAnalysis, style: Style, rng: np.random.Generator, detail: int) -> list[_Step]:
    """Turns (with the landmark they are made at), the best landmarks per room visit, and once a pair on
    both sides ("between the X and the Y")."""
    steps: list[_Step] = []
    passes = list(a.passes)
    anchors: dict[int, Passing] = {}
    for ti, t in enumerate(a.turns):
        near = [p for p in passes if -1.2 <= t.s - p.s <= 0.6 and p.distance <= 1.3 and not p.over]
        if near and rng.random() < 0.7:
            best = max(near, key=lambda p: (p.salience, -p.obj.id))
            anchors[ti] = best
            passes.remove(best)
    for ti, t in enumerate(a.turns):
        slight = t.direction.startswith("slight")
        if slight and style == "r2r":
            continue
        pr = 1.5 if slight else 7.5 if t.direction == "around" else 5.0  # a U-turn mid-way is never left out
        params = {"dir": t.direction, "anchor": anchors.get(ti)}
        steps.append(_Step("turn", t.s, pr, params))
    per_room = 1 if style == "r2r" else (2 if detail <= 0 else 2 + detail)
    if style == "r2r" and detail < 0:
        per_room = 0
    chosen: list[Passing] = []
    for room_id, s0, s1 in a.segments:
        inside = [p for p in passes if p.obj.room == room_id and s0 - 0.3 <= p.s <= s1 + 0.3]
        inside.sort(key=lambda p: (-p.salience, p.obj.id))
        picked: list[Passing] = []
        for p in inside:
            if len(picked) >= per_room:
                break
            if p.obj in [c.obj for c in chosen] or any(
                abs(p.s - q.s) < (1.0 if detail <= 0 else 0.5) for q in picked
            ):
                continue
            picked.append(p)
        chosen.extend(picked)
    used_between: set[int] = set()
    if rng.random() < (0.5 if style == "r2r" else 0.7):
        for p in chosen:
            others = [
                q
                for q in a.passes
                if q.obj.id != p.obj.id
                and q.side != p.side
                and abs(q.s - p.s) <= 1.0
                and q.distance <= 1.2
                and p.distance <= 1.2
                and not q.over
                and not p.over
                and q.obj.id not in {x.obj.id for x in chosen if x is not p}
                and q.obj.id not in {x.obj.id for x in anchors.values()}
            ]
            if others:
                q = max(others, key=lambda q: (q.salience, -q.obj.id))
                steps.append(_Step("between", min(p.s, q.s), 3.5 + p.salience, {"a": p, "b": q}))
                used_between.add(p.obj.id)
                break
    for p in chosen:
        if p.obj.id not in used_between:
            steps.append(_Step("pass", p.s, 2.5 + p.salience, {"p": p}))
    return steps


def _end_steps(a: RouteAnalysis, steps: list[_Step], style: Style, rng: np.random.Generator) -> list[_Step]:
    """An approach to an object goal, the stop, all in walking order; a U-turn keeps the walk before it."""
    goal = a.goal
    last_event = max([st.s for st in steps], default=0.0)
    if goal.kind == "object" and a.length - last_event >= 2.0 and (style == "rxr" or rng.random() < 0.5):
        steps.append(_Step("approach", max(a.length - 1.5, last_event + 0.01), 2.0, {}))
    enters = [st for st in steps if st.kind == "enter"]
    if goal.kind == "doorway" and enters:
        last = max(enters, key=lambda st: st.s)
        if last.params["room"] == goal.room and a.length - last.s <= 1.0:
            steps.remove(last)  # "wait in the doorway of the X" says it already
    if not steps:  # a short walk with nothing on the way still says "walk", then where to stop
        steps.append(_Step("walk", 0.0, 9.0, {"dist": a.length}))
    steps.append(_Step("stop", a.length, 10.0, {"goal": goal}))
    steps.sort(key=lambda st: (st.kind == "stop", st.s, -st.priority))
    for k, st in enumerate(steps):  # a U-turn on the way only makes sense after the walk before it
        if st.kind == "turn" and st.params["dir"] == "around":
            before = [b for b in steps[:k] if b.kind in ("hall", "enter", "exit")]
            before = before or [b for b in steps[:k] if b.kind in ("pass", "between")]
            if before:
                before[-1].priority = max(before[-1].priority, 7.6)
    return steps


def _with_distances(steps: list[_Step], detail: int) -> list[_Step]:
    """RxR's rough distances: a walk of the gap before a turn, the stop or an approach."""
    out: list[_Step] = []
    prev_s = 0.0
    prev_kind = ""
    for st in steps:
        gap = st.s - prev_s
        min_gap = 1.5 if detail <= 0 else 1.0
        if (
            st.kind in ("turn", "stop", "approach")
            and gap >= min_gap
            and prev_kind not in ("pass", "between", "approach")
        ):
            out.append(_Step("walk", st.s - 0.001, 1.0, {"dist": gap}))
        out.append(st)
        prev_s, prev_kind = st.s, st.kind
    return out


def _fit_length(steps: list[_Step], style: Style, rng: np.random.Generator, detail: int) -> list[_Step]:
    """As many steps as the style says: R2R's 2-6 (minor things dropped first, then rooms folded into
    "through the X into the Y"), RxR's all but at the shorter detail levels."""
    if style == "r2r":
        structural = sum(st.priority >= 6.0 for st in steps)  # rooms, the initial turn, U-turns, the stop
        cap = int(np.clip(max(int(rng.integers(4, 7)), min(structural, 6)) + detail, 2, 6))
        while len(steps) > cap:
            # drop minor things first (landmarks passed, slight turns), then fold room after room into
            # "through the X into the Y", and only then drop turns and rooms
            jitter = rng.random(len(steps)) * 0.2
            low = min(range(len(steps)), key=lambda i: (steps[i].priority + jitter[i], i))
            if steps[low].priority < 4.5:
                del steps[low]
                continue
            pairs = [
                i
                for i in range(len(steps) - 1)
                if (steps[i].kind in ("enter", "hall") and steps[i + 1].kind == "enter")
                or (steps[i].kind == "exit" and steps[i + 1].kind in ("enter", "hall"))
            ]
            if not pairs:
                del steps[low]
                continue
            i = min(pairs, key=lambda i: (steps[i].priority + steps[i + 1].priority, i))
            first, second = steps[i], steps[i + 1]
            via = _Step(
                "exit_into" if first.kind == "exit" else "via",
                first.s,
                max(first.priority, second.priority),
                {"via": first.params["room"], "room": second.params["room"]},
            )
            steps[i : i + 2] = [via]
    elif detail <= -1:
        limit = 14 if detail == -1 else 9
        if len(steps) > limit:
            order = sorted(range(len(steps)), key=lambda i: (-steps[i].priority, i))
            steps = [steps[i] for i in sorted(order[:limit])]
    return steps


# --------------------------------------------------------------------------------------------
# Realisation
# --------------------------------------------------------------------------------------------


@dataclass
class _Clause:
    text: str
    kind: str
    glue: str | None = None  # forced join to the previous clause with this glue


class _Realiser:
    def __init__(self, house: House, family: str, style: Style, rng: np.random.Generator, detail: int):
        """Holds one instruction's state: the family's templates, the names already given, the rooms and
        landmarks mentioned and the wordings used."""
        self.house = house
        self.family = family
        self.t = _FAMILIES[family]
        self.style = style
        self.rng = rng
        self.detail = detail
        self.unseen = family in UNSEEN_FAMILIES
        self.rooms = {r.id: r for r in house.rooms}
        self.room_types_named: dict[str, set[int]] = {}
        self.landmarks: list[int] = []
        self.mentioned_rooms: list[int] = []
        self.room_objects: dict[int, list[PlacedObject]] = {}
        self.used: dict[str, list[int]] = {}
        self.last: dict[str, int] = {}
        self.names: dict[int, str] = {}  # an object keeps the name it was first given
        for o in house.objects:
            self.room_objects.setdefault(o.room, []).append(o)

    # -- choices --
    def pick(self, key: str) -> str:
        """A template for `key`, preferring ones this instruction has used least (people vary wording)."""
        options = self.t[key]
        used = self.used.setdefault(key, [0] * len(options))
        least = min(used)
        fresh = [i for i, u in enumerate(used) if u == least]
        last = self.last.get(key)
        if len(fresh) > 1 and last in fresh:  # and never the same wording twice in a row
            fresh.remove(last)
        i = fresh[int(self.rng.integers(len(fresh)))]
        used[i] += 1
        self.last[key] = i
        return str(options[i])

    def has(self, key: str) -> bool:
        """Whether this family has templates for `key`."""
        return key in self.t

    def synonym(self, key: str, plain_weight: float = 0.5) -> str:
        """A name for a category or room type: the plain one with chance `plain_weight`, else a synonym."""
        opts = SYNONYMS.get(key, (key.replace("_", " "),))
        if len(opts) == 1 or self.rng.random() < plain_weight:
            return opts[0]
        return opts[1 + int(self.rng.integers(len(opts) - 1))]

    def room_np(self, room_id: int) -> str:
        """A room's noun phrase ("the other bedroom" once one of its type is named), noting the mention."""
        room = self.rooms[room_id]
        named = self.room_types_named.setdefault(room.type, set())
        other = bool(named - {room_id})
        named.add(room_id)
        if room_id not in self.mentioned_rooms:
            self.mentioned_rooms.append(room_id)
        name = self.synonym(room.type, 0.55)
        return f"the other {name}" if other else f"the {name}"

    def obj_np(self, obj: PlacedObject, needs_colour: bool, allow_a: bool = False) -> str:
        """An object's noun phrase ("the white sofa"), named apart from its room's other objects and kept
        once given; the object becomes a landmark."""
        if obj.id in self.names:
            return "the " + self.names[obj.id]
        others = {o.category for o in self.room_objects.get(obj.room, []) if o.category != obj.category}
        taken = {syn for c in others for syn in SYNONYMS.get(c, ())}
        opts = [x for x in SYNONYMS.get(obj.category, (obj.category.replace("_", " "),)) if x not in taken]
        if not opts:
            opts = [SYNONYMS.get(obj.category, (obj.category.replace("_", " "),))[0]]
        name = (
            opts[0]
            if len(opts) == 1 or self.rng.random() < 0.5
            else opts[1 + int(self.rng.integers(len(opts) - 1))]
        )
        p_colour = {"r2r": 0.4, "rxr": 0.75}[self.style] + 0.2 * max(self.detail, 0)
        colour = needs_colour or self.rng.random() < p_colour
        if colour and obj.category == "potted_plant":
            phrase = f"{name} in the {obj.colour} pot"
        elif colour:
            phrase = f"{obj.colour} {name}"
        else:
            phrase = name
        self.names[obj.id] = phrase
        self.landmarks.append(obj.id)
        if allow_a and self.rng.random() < 0.2:
            return ("an " if phrase[0].lower() in "aeiou" else "a ") + phrase
        return "the " + phrase

    def fill(self, key: str, **kw) -> str:
        """A template for `key` (see pick) with `kw` filled in."""
        return self.pick(key).format(**kw)

    # -- steps --
    def clause(self, st: _Step, prev: _Clause | None, a: RouteAnalysis) -> _Clause | None:
        """The clause for one route step; the clause before it decides whether it may join on."""
        k = st.kind
        p = st.params
        if k == "init":
            return _Clause(self.pick(f"init.{p['dir']}"), k)
        if k == "exit":
            return _Clause(self.fill("exit", room=self.room_np(p["room"])), k)
        if k == "hall":
            key = "hall.long" if p["long"] else "hall.short"
            return _Clause(self.fill(key, room=self.room_np(p["room"])), k)
        if k == "enter":
            if (
                prev is not None
                and prev.kind in ("pass", "walk", "hall", "between")
                and prev.glue is None
                and "," not in prev.text
                and self.has("enter.until")
                and self.rng.random() < 0.45
            ):
                return _Clause(self.fill("enter.until", room=self.room_np(p["room"])), k, glue=" ")
            key = "enter.door" if p["door"] == "door" else "enter.opening"
            return _Clause(self.fill(key, room=self.room_np(p["room"])), k)
        if k in ("via", "exit_into"):
            return _Clause(self.fill(k, via=self.room_np(p["via"]), room=self.room_np(p["room"])), k)
        if k == "turn":
            d = p["dir"]
            anchor: Passing | None = p["anchor"]
            if d == "around":
                return _Clause(self.pick("turn.around"), k)
            if d.startswith("slight"):
                return _Clause(self.fill("turn.slight", dir=d.split("_")[1]), k)
            if anchor is not None:
                return _Clause(
                    self.fill("turn.anchor", dir=d, anchor=self.obj_np(anchor.obj, anchor.needs_colour)), k
                )
            return _Clause(self.fill("turn", dir=d), k)
        if k == "pass":
            ps: Passing = p["p"]
            obj = self.obj_np(ps.obj, ps.needs_colour, allow_a=self.style == "r2r")
            if ps.over:
                return _Clause(self.fill("pass.over", obj=obj), k)
            side_p = 0.85 if self.style == "rxr" else 0.25
            if self.rng.random() < side_p:
                return _Clause(self.fill("pass.side", obj=obj, side=ps.side), k)
            return _Clause(self.fill("pass", obj=obj), k)
        if k == "between":
            pa, pb = p["a"], p["b"]
            return _Clause(
                self.fill(
                    "between",
                    obj1=self.obj_np(pa.obj, pa.needs_colour),
                    obj2=self.obj_np(pb.obj, pb.needs_colour),
                ),
                k,
            )
        if k == "walk":
            return _Clause(self.fill("walk", dist=_distance_phrase(p["dist"], self.unseen, self.rng)), k)
        if k == "approach":
            g = a.goal
            assert g.obj is not None
            return _Clause(self.fill("approach", obj=self.obj_np(g.obj, g.needs_colour)), k)
        if k == "stop":
            return self.stop(p["goal"], prev)
        raise AssertionError(k)

    def stop(self, g: Goal, prev: _Clause | None) -> _Clause:
        """The closing clause at the goal (an object, or a room's doorway); after an approach it joins on."""
        if g.kind == "object":
            assert g.obj is not None
            rel = self.pick(f"rel.{g.relation}") if g.relation != "on" else ""
            if prev is not None and prev.kind == "approach" and g.relation != "on":
                return _Clause(self.fill("stop.after", rel=rel), "stop", glue=" and ")
            obj = self.obj_np(g.obj, g.needs_colour)
            if g.relation == "on":
                return _Clause(self.fill("stop.on", obj=obj), "stop")
            return _Clause(self.fill("stop.object", rel=rel, obj=obj), "stop")
        portal = "doorway" if g.door is not None and g.door.kind == "door" else "entrance"
        return _Clause(self.fill(f"stop.{g.kind}", room=self.room_np(g.room), portal=portal), "stop")

    def where(self, w: str, obj: str) -> str:
        """A sentence saying where `obj` is in view (`w`: ahead, left or right), in the family's words."""
        if self.has("view.ahead"):  # the unseen families put the place first or use their own words
            if w == "ahead":
                return self.fill("view.ahead", obj=obj)
            return self.fill("view", side=w, obj=obj)
        return self.fill("view", obj=obj, where=self.pick(f"where.{w}"))

    # -- sentences --
    def join(self, clauses: list[_Clause]) -> list[str]:
        """The clauses grouped into sentences with the family's joining words and openers."""
        groups: list[list[tuple[str, str]]] = []  # per sentence: (glue, text)
        max_per = {"compact": 4}.get(self.family, 2 if self.style == "r2r" or self.unseen else 3)
        for c in clauses:
            if c.glue is not None and groups:
                groups[-1].append((c.glue, c.text))
                continue
            cur = groups[-1] if groups else None
            free = sum(1 for g, _ in cur if g != " ") if cur else 0
            p_join = 0.85 if self.family == "compact" else 0.5
            if (
                cur is not None
                and free < max_per
                and self.rng.random() < (0.3 if c.kind == "stop" else p_join)
            ):
                cur.append((self.pick("join"), c.text))
            else:
                groups.append([("", c.text)])
        sentences = []
        for gi, grp in enumerate(groups):
            parts = []
            for j, (glue, text) in enumerate(grp):
                if self.family == "compact" and glue == ", ":
                    is_last_free = all(g2 == " " for g2, _ in grp[j + 1 :])
                    glue = " and " if is_last_free else ", "
                parts.append(glue + text)
            body = "".join(parts)
            if self.has("open.first") and len(groups) > 1:
                if gi == 0:
                    body = self.pick("open.first") + body
                elif gi == len(groups) - 1:
                    body = self.pick("open.last") + body
                elif self.rng.random() < 0.8:
                    body = self.pick("open.middle") + body
            sentences.append(_sentence(body))
        return sentences


def _sentence(body: str) -> str:
    body = re.sub(r"\s+", " ", body).strip().rstrip(".")
    return body[:1].upper() + body[1:] + "."


def _realise(
    steps: list[_Step],
    a: RouteAnalysis,
    house: House,
    family: str,
    style: Style,
    rng: np.random.Generator,
    detail: int,
) -> Instruction:
    """The instruction for the planned steps in one family: clauses joined into sentences and, for rxr,
    often a sentence on where the walk starts and the view at the goal."""
    r = _Realiser(house, family, style, rng, detail)
    pre: list[str] = []
    if style == "rxr" and (detail >= 1 or rng.random() < 0.6):
        sv = [v for v in a.start_view if v.obj.category not in _FLAT]
        room = r.room_np(a.segments[0][0])
        if sv and rng.random() < 0.8:
            pre.append(_sentence(r.fill("start.obj", room=room, obj=r.obj_np(sv[0].obj, sv[0].needs_colour))))
        else:
            pre.append(_sentence(r.fill("start", room=room)))
    clauses: list[_Clause] = []
    for st in steps:
        c = r.clause(st, clauses[-1] if clauses else None, a)
        if c is not None:
            clauses.append(c)
    sentences = pre + r.join(clauses)
    if style == "rxr":  # what you see when you stop
        if a.goal_view:
            count = 1 + int(rng.random() < 0.4) if detail <= 0 else 3
            for v in a.goal_view[:count]:
                sentences.append(_sentence(r.where(v.where, r.obj_np(v.obj, v.needs_colour))))
        elif a.goal.kind == "object":
            sentences.append(_sentence(r.fill("end", room=r.room_np(a.segments[-1][0]))))
    text = " ".join(sentences)
    return Instruction(
        text=text,
        style=style,
        family=family,
        sub_goals=tuple(c.text for c in clauses),
        landmarks=tuple(r.landmarks),
        rooms=tuple(r.mentioned_rooms),
    )


def describe(
    house: House,
    path: np.ndarray,
    start_heading: float,
    rng: np.random.Generator,
    style: Style = "r2r",
    families: Sequence[str] = SEEN_FAMILIES,
) -> Instruction:
    """An instruction for walking `path` through `house`, starting facing `start_heading`.

    Deterministic given the state of `rng`. `style` is "r2r" (2–6 sub-goals, about 15–60 words) or "rxr"
    (longer: every turn, more landmarks with colours and sides, rough distances, the view at the goal).
    The phrasing family is drawn from `families`.
    """
    if style not in WORD_RANGE:
        raise ValueError(f"style must be 'r2r' or 'rxr', got {style!r}")
    families = tuple(families)
    unknown = [f for f in families if f not in _FAMILIES]
    if not families or unknown:
        raise ValueError(f"families must be a non-empty subset of {tuple(_FAMILIES)}, got {families!r}")
    analysis = analyse_route(house, path, start_heading)
    family = families[int(rng.integers(len(families)))]
    lo, hi = WORD_RANGE[style]
    detail = 0
    best: tuple[int, Instruction] | None = None
    for _ in range(8):
        steps = _plan(analysis, house, style, rng, detail)
        instr = _realise(steps, analysis, house, family, style, rng, detail)
        n = instr.words
        miss = max(lo - n, n - hi, 0)
        if best is None or miss < best[0]:
            best = (miss, instr)
        if miss == 0:
            break
        detail = min(detail + 1, 3) if n < lo else max(detail - 1, -2 if style == "rxr" else -3)
    assert best is not None
    return best[1]

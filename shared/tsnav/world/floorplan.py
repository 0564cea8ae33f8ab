"""Floor plans: which rooms a house has, where they lie, their walls and their doorways.

The layout follows how real small houses (and ProcTHOR's zoning) are organised: a public zone (living
room, kitchen, dining room, laundry) and a private zone (bedrooms, bathrooms, office), joined by a
hallway in larger houses. Each zone is a band of "columns": a main room touching the band's inner side,
optionally with a secondary room stacked behind it (an en-suite bathroom, a laundry behind the kitchen).
Many candidate layouts are drawn from the seed and the best-proportioned one is kept.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from tsnav.world.house import EXTERIOR, Door, Rect, Room, Wall

GRID = 0.05  # every coordinate is a multiple of this, so walls can be found on a label raster
INTERIOR_WALL = 0.10
EXTERIOR_WALL = 0.20
DOOR_HEIGHT = 2.1
MIN_SHARED_WALL = 1.3  # a doorway (0.9–1.0 m) plus clearance from the corners

PUBLIC = ("living_room", "kitchen", "dining_room", "laundry")
AREA_RANGES: dict[str, tuple[float, float]] = {
    "living_room": (17.0, 28.0),
    "kitchen": (9.0, 15.0),
    "dining_room": (9.0, 14.0),
    "bedroom": (9.5, 15.0),
    "bathroom": (4.0, 7.0),
    "office": (7.5, 11.0),
    "laundry": (4.0, 6.0),
}
MIN_SIDE: dict[str, float] = {
    "living_room": 3.2,
    "kitchen": 2.6,
    "dining_room": 2.8,
    "bedroom": 2.8,
    "bathroom": 1.6,
    "office": 2.4,
    "laundry": 1.6,
    "hallway": 1.1,
}
MAX_ASPECT = 2.6

# For each room type, the types it prefers to be entered from, best first.
ENTERED_FROM: dict[str, tuple[str, ...]] = {
    "living_room": ("hallway", "dining_room", "kitchen"),
    "hallway": ("living_room", "dining_room", "kitchen"),
    "kitchen": ("living_room", "dining_room", "hallway"),
    "dining_room": ("kitchen", "living_room", "hallway"),
    "laundry": ("kitchen", "hallway", "bathroom", "dining_room", "living_room"),
    "bedroom": ("hallway", "living_room", "dining_room", "office", "bedroom", "kitchen"),
    "bathroom": ("hallway", "bedroom", "living_room", "office", "kitchen", "dining_room"),
    "office": ("hallway", "living_room", "dining_room", "bedroom", "kitchen"),
}
OPEN_PLAN = {"living_room", "kitchen", "dining_room"}

FLOORS: dict[str, tuple[str, ...]] = {
    "living_room": ("oak", "walnut", "parquet"),
    "kitchen": ("tile_grey", "tile_beige", "oak"),
    "dining_room": ("oak", "walnut", "parquet"),
    "bedroom": ("carpet_beige", "carpet_blue", "oak"),
    "bathroom": ("tile_white", "tile_blue"),
    "office": ("carpet_grey", "oak", "walnut"),
    "hallway": ("oak", "tile_grey", "parquet"),
    "laundry": ("tile_grey", "tile_white"),
}
WALL_PAINTS: tuple[tuple[float, float, float], ...] = (
    (0.93, 0.91, 0.86),  # warm white
    (0.86, 0.88, 0.90),  # cool grey
    (0.90, 0.84, 0.72),  # sand
    (0.78, 0.85, 0.78),  # sage
    (0.76, 0.82, 0.90),  # pale blue
    (0.93, 0.82, 0.78),  # blush
    (0.95, 0.90, 0.70),  # butter
    (0.82, 0.78, 0.88),  # lavender
)


class LayoutError(RuntimeError):
    """No acceptable layout could be drawn for this programme."""


@dataclass
class Plan:
    outline: Rect
    rooms: list[Room]
    walls: list[Wall]
    doors: list[Door]
    wall_height: float


def _snap(v: float) -> float:
    return round(round(v / GRID) * GRID, 4)


def sample_programme(rng: np.random.Generator) -> list[str]:
    """The room types of one house: 4–10 rooms, always a living room, kitchen, bedroom and bathroom."""
    n = int(rng.choice([4, 5, 6, 7, 8, 9, 10], p=[0.12, 0.18, 0.2, 0.18, 0.14, 0.1, 0.08]))
    types = ["living_room", "kitchen", "bedroom", "bathroom"]
    if n >= 6 or (n == 5 and rng.random() < 0.4):
        types.append("hallway")
    caps = {"bedroom": 4, "bathroom": 2 if n < 9 else 3, "dining_room": 1, "office": 1, "laundry": 1}
    weights = {"bedroom": 3.0, "dining_room": 2.0, "bathroom": 1.5, "office": 1.5, "laundry": 1.0}
    while len(types) < n:
        pool = [t for t in weights if types.count(t) < caps[t]]
        p = np.array([weights[t] for t in pool])
        types.append(str(rng.choice(pool, p=p / p.sum())))
    return types


def _columns(
    rng: np.random.Generator, rooms: list[tuple[int, str, float]], host: str, guest: str
) -> list[list[tuple[int, str, float]]]:
    """Groups a zone's rooms into columns: a main room, maybe with a guest stacked behind a host."""
    mains = [r for r in rooms if r[1] != guest or not any(m[1] == host for m in rooms)]
    guests = [r for r in rooms if r not in mains]
    columns = [[m] for m in mains]
    for g in guests:
        hosts = [c for c in columns if c[0][1] == host and len(c) == 1]
        if hosts and rng.random() < 0.6:
            hosts[int(rng.integers(len(hosts)))].append(g)
        else:
            columns.append([g])
    order = rng.permutation(len(columns))
    return [columns[i] for i in order]


def _band(
    columns: list[list[tuple[int, str, float]]], depth: float
) -> tuple[list[float], list[list[tuple[int, str, float, float]]]] | None:
    """Column widths and, per column, (id, type, area, depth) rows; None if a room cannot fit."""
    widths, rows = [], []
    for col in columns:
        area = sum(r[2] for r in col)
        need = max(MIN_SIDE[r[1]] for r in col)
        width = max(area / depth, need)
        col_rows = []
        for r in col:
            d = depth if len(col) == 1 else max(r[2] / width, MIN_SIDE[r[1]])
            col_rows.append((r[0], r[1], r[2], d))
        if len(col) > 1:
            total = sum(row[3] for row in col_rows)
            col_rows = [(a, b, c, d * depth / total) for a, b, c, d in col_rows]
            if any(d < MIN_SIDE[t] for _, t, _, d in col_rows):
                return None
        widths.append(width)
        rows.append(col_rows)
    return widths, rows


def _place_band(
    widths: list[float],
    rows: list[list[tuple[int, str, float, float]]],
    length: float,
    y_inner: float,
    direction: int,
) -> dict[int, Rect]:
    """Lays a band's columns along x from 0 to `length`, stretching them to fill it exactly."""
    scale = length / sum(widths)
    rects: dict[int, Rect] = {}
    x = 0.0
    for i, (w, col) in enumerate(zip(widths, rows, strict=True)):
        x_next = length if i == len(widths) - 1 else _snap(x + w * scale)
        y = y_inner
        for j, (rid, _t, _a, d) in enumerate(col):
            y_next = y + direction * d
            if j == len(col) - 1:
                y_next = y_inner + direction * sum(r[3] for r in col)
            y_next = _snap(y_next)
            lo, hi = sorted((y, y_next))
            rects[rid] = Rect(x, lo, x_next, hi)
            y = y_next
        x = x_next
    return rects


def _draw_layout(rng: np.random.Generator, types: list[str]) -> tuple[dict[int, Rect], float] | None:
    """One candidate layout: room rectangles by index and the house's length along x, or None if a band
    cannot fit. The public band lies on the low-y side of the hallway (if any), the private band beyond it;
    the main bedroom gets 25% more area."""
    areas = [float(rng.uniform(*AREA_RANGES[t])) if t != "hallway" else 0.0 for t in types]
    first_bed = types.index("bedroom")
    areas[first_bed] *= 1.25  # the main bedroom
    public = [(i, t, areas[i]) for i, t in enumerate(types) if t in PUBLIC]
    private = [(i, t, areas[i]) for i, t in enumerate(types) if t not in PUBLIC and t != "hallway"]
    has_hall = "hallway" in types
    d_pub = float(rng.uniform(3.6, 6.0))
    d_priv = float(rng.uniform(3.2, 4.6))
    pub = _band(_columns(rng, public, "kitchen", "laundry"), d_pub)
    priv = _band(_columns(rng, private, "bedroom", "bathroom"), d_priv)
    if pub is None or priv is None:
        return None
    length = _snap(max(sum(pub[0]), sum(priv[0])))
    hall_w = _snap(float(rng.uniform(1.15, 1.5))) if has_hall else 0.0
    d_pub, d_priv = _snap(d_pub), _snap(d_priv)
    rects = _place_band(pub[0], pub[1], length, d_pub, -1)
    rects.update(_place_band(priv[0], priv[1], length, d_pub + hall_w, +1))
    # bands were built downward from their inner side: shift so the house starts at y = 0
    if has_hall:
        rects[types.index("hallway")] = Rect(0.0, d_pub, length, d_pub + hall_w)
    return rects, length


def _score(rects: dict[int, Rect], types: list[str]) -> float | None:
    """Lower is better; None rejects the layout (a room too thin or too elongated)."""
    penalty = 0.0
    for rid, r in rects.items():
        short, long_ = sorted((r.width, r.depth))
        if types[rid] == "hallway":
            continue
        if short < MIN_SIDE[types[rid]] - 1e-6 or long_ / short > MAX_ASPECT:
            return None
        if (
            r.area > 1.8 * AREA_RANGES[types[rid]][1]
        ):  # stretched far past its kind (ProcTHOR's 95th percentile)
            return None
        penalty += (long_ / short - 1.0) ** 2
        target = np.mean(AREA_RANGES[types[rid]])
        penalty += 0.5 * abs(np.log(r.area / target))
    return penalty


def _label_raster(rects: dict[int, Rect], outline: Rect) -> np.ndarray:
    """Room id per GRID cell (EXTERIOR outside), padded with one exterior cell all round."""
    nx, ny = round(outline.width / GRID), round(outline.depth / GRID)
    labels = np.full((ny + 2, nx + 2), EXTERIOR, dtype=np.int32)
    for rid, r in rects.items():
        i0, i1 = round(r.y0 / GRID) + 1, round(r.y1 / GRID) + 1
        j0, j1 = round(r.x0 / GRID) + 1, round(r.x1 / GRID) + 1
        labels[i0:i1, j0:j1] = rid
    return labels


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """Start and end (exclusive) of each run of True in a 1-D mask."""
    padded = np.concatenate([[False], mask, [False]])
    edges = np.flatnonzero(padded[1:] != padded[:-1])
    return list(zip(edges[::2].tolist(), edges[1::2].tolist(), strict=True))


def extract_walls(rects: dict[int, Rect], outline: Rect) -> list[Wall]:
    """Every maximal straight boundary between two different labels becomes one wall."""
    labels = _label_raster(rects, outline)
    walls: list[Wall] = []
    # horizontal boundaries: between rows i-1 and i, at y = (i - 1) * GRID
    for i in range(1, labels.shape[0]):
        lo, hi = labels[i - 1], labels[i]
        differ = lo != hi
        for pair in {(int(a), int(b)) for a, b in zip(lo[differ], hi[differ], strict=True)}:
            m = differ & (lo == pair[0]) & (hi == pair[1])
            for s, e in _runs(m):
                y = _snap((i - 1) * GRID)
                t = EXTERIOR_WALL if EXTERIOR in pair else INTERIOR_WALL
                walls.append(Wall(_snap((s - 1) * GRID), y, _snap((e - 1) * GRID), y, pair, t))
    for j in range(1, labels.shape[1]):
        lo, hi = labels[:, j - 1], labels[:, j]
        differ = lo != hi
        for pair in {(int(a), int(b)) for a, b in zip(lo[differ], hi[differ], strict=True)}:
            m = differ & (lo == pair[0]) & (hi == pair[1])
            for s, e in _runs(m):
                x = _snap((j - 1) * GRID)
                t = EXTERIOR_WALL if EXTERIOR in pair else INTERIOR_WALL
                walls.append(Wall(x, _snap((s - 1) * GRID), x, _snap((e - 1) * GRID), pair, t))
    return sorted(walls, key=lambda w: (w.axis, w.x0, w.y0, w.x1, w.y1))


def _connect(
    rng: np.random.Generator, types: list[str], walls: list[Wall]
) -> list[tuple[int, int, Wall]] | None:
    """Chooses which room pairs get a doorway, and on which wall: a tree grown from the living room."""
    shared: dict[tuple[int, int], Wall] = {}
    for w in walls:
        if EXTERIOR in w.rooms or w.length < MIN_SHARED_WALL:
            continue
        key = tuple(sorted(w.rooms))
        if key not in shared or w.length > shared[key].length:
            shared[key] = w
    neighbours = {i: set() for i in range(len(types))}
    for a, b in shared:
        neighbours[a].add(b)
        neighbours[b].add(a)
    connected = {types.index("living_room")}
    links: list[tuple[int, int, Wall]] = []
    while len(connected) < len(types):
        best: tuple[int, float, int, int] | None = None
        for room in sorted(set(range(len(types))) - connected):
            for other in neighbours[room] & connected:
                prefs = ENTERED_FROM[types[room]]
                rank = prefs.index(types[other]) if types[other] in prefs else len(prefs)
                if types[room] == "bathroom" and types[other] not in ("hallway", "bedroom"):
                    rank += 2
                key = (rank, float(rng.random()), room, other)
                if best is None or key < best:
                    best = key
        if best is None:
            return None
        _, _, room, other = best
        connected.add(room)
        links.append((room, other, shared[tuple(sorted((room, other)))]))
    # open-plan loops: a second way between public rooms that touch
    linked = {tuple(sorted(link[:2])) for link in links}
    for (a, b), wall in sorted(shared.items()):
        if (a, b) not in linked and {types[a], types[b]} <= OPEN_PLAN and rng.random() < 0.5:
            links.append((a, b, wall))
    return links


def _make_door(rng: np.random.Generator, did: int, types: list[str], a: int, b: int, wall: Wall) -> Door:
    """A 0.9–1.0 m door or, often between open-plan rooms and sometimes between hallway and living room, a
    wider and taller opening, at a random point of the wall at least 0.15 m from its ends."""
    public_pair = {types[a], types[b]} <= OPEN_PLAN
    hall_living = {types[a], types[b]} == {"hallway", "living_room"}
    end_gap = 0.15  # solid wall kept at each end of the doorway
    room_space = math.floor((wall.length - 2 * end_gap) / GRID) * GRID
    if (public_pair and rng.random() < 0.6) or (hall_living and rng.random() < 0.35):
        width = min(_snap(float(rng.uniform(1.4, 2.4))), room_space)
        kind = "opening"
    else:
        width = min(_snap(float(rng.uniform(0.9, 1.0))), room_space)
        kind = "door"
    margin = end_gap + width / 2
    along = float(rng.uniform(margin, max(margin, wall.length - margin)))
    if wall.axis == "x":
        x, y = _snap(min(wall.x0, wall.x1) + along), wall.y0
    else:
        x, y = wall.x0, _snap(min(wall.y0, wall.y1) + along)
    height = DOOR_HEIGHT if kind == "door" else round(DOOR_HEIGHT + 0.1, 2)
    return Door(did, (a, b), x, y, wall.axis, width, height, kind)


def _transform(rects: dict[int, Rect], length: float, depth: float, rng: np.random.Generator):
    """A random mirror / quarter-turn of the layout, so zones are not always in the same place."""
    flip_x, flip_y, swap = rng.random() < 0.5, rng.random() < 0.5, rng.random() < 0.5
    out = {}
    for rid, r in rects.items():
        x0, x1 = (length - r.x1, length - r.x0) if flip_x else (r.x0, r.x1)
        y0, y1 = (depth - r.y1, depth - r.y0) if flip_y else (r.y0, r.y1)
        if swap:
            x0, y0, x1, y1 = y0, x0, y1, x1
        out[rid] = Rect(_snap(x0), _snap(y0), _snap(x1), _snap(y1))
    outline = Rect(0.0, 0.0, depth, length) if swap else Rect(0.0, 0.0, length, depth)
    return out, outline


def generate_plan(rng: np.random.Generator, candidates: int = 60) -> tuple[list[str], Plan]:
    """Draws a programme and the best of `candidates` layouts for it, with walls and doorways."""
    for _attempt in range(20):
        types = sample_programme(rng)
        best: tuple[float, dict[int, Rect], float] | None = None
        for _ in range(candidates):
            drawn = _draw_layout(rng, types)
            if drawn is None:
                continue
            score = _score(drawn[0], types)
            if score is not None and (best is None or score < best[0]):
                best = (score, drawn[0], drawn[1])
        if best is None:
            continue
        _, rects, length = best
        depth = max(r.y1 for r in rects.values())
        rects, outline = _transform(rects, length, depth, rng)
        walls = extract_walls(rects, outline)
        links = _connect(rng, types, walls)
        if links is None:
            continue
        doors = [_make_door(rng, i, types, a, b, w) for i, (a, b, w) in enumerate(links)]
        rooms = [
            Room(
                id=i,
                type=t,
                rect=rects[i],
                floor=str(rng.choice(FLOORS[t])),
                wall_rgb=WALL_PAINTS[int(rng.integers(len(WALL_PAINTS)))],
            )
            for i, t in enumerate(types)
        ]
        wall_height = round(float(rng.uniform(2.6, 3.0)), 2)
        return types, Plan(outline, rooms, walls, doors, wall_height)
    raise LayoutError("no acceptable floor plan after 20 programmes")

"""Furnishing: which objects each room gets and where they stand, with ProcTHOR-style margins.

Rooms are rectangles, so placement works on a 5 cm occupancy raster of the room's free floor. Door
clearance zones are reserved first; priority objects (a bedroom's bed, a kitchen's fridge) go first;
wall objects stand with their back to a wall and keep 0.5 m free in front, middle objects keep 0.35 m
all round; after every placement the room must still connect all its doorways through a corridor
at least 0.7 m wide, so the agent (radius 0.1 m) can always get through.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy import ndimage

from tsnav.world.catalogue import CATALOGUE, ObjectKind, kinds_for_room
from tsnav.world.floorplan import EXTERIOR_WALL, INTERIOR_WALL
from tsnav.world.house import Door, PlacedObject, Rect, Room

CELL = 0.05
WALL_PAD = 0.05
FRONT_MARGIN = 0.5
MIDDLE_MARGIN = 0.35
PATH_HALF_WIDTH = 0.35
DOOR_CLEARANCE = 0.9
MAX_WALL_MOUNTED = 4  # paintings, mirrors, clocks, wall TVs per room (ProcTHOR: 0-4 paintings)
MIN_OPEN_AREA = 1.0  # m² of floor the agent's corridor must reach in every room
# What each room type gets first, in this order; a tuple means one of its members.
PRIORITY: dict[str, list[str | tuple[str, ...]]] = {
    "bedroom": ["bed", "wardrobe"],
    "kitchen": ["refrigerator", "stove", "kitchen_sink", "kitchen_counter"],
    "bathroom": ["toilet", "bathroom_sink", ("shower", "bathtub")],
    "living_room": ["sofa", "tv_stand", "armchair"],
    "dining_room": ["dining_table"],
    "office": ["desk", "bookshelf"],
    "laundry": ["washing_machine", "dryer"],
    "hallway": [("shoe_rack", "coat_rack", "bench")],
}
TOP_HOSTS = ("nightstand", "desk", "dresser", "side_table", "kitchen_counter", "tv_stand", "coffee_table")

# side name -> yaw that turns the object's front (+y) to face into the room from that wall
SIDE_YAW = {"south": 0.0, "north": math.pi, "west": -math.pi / 2, "east": math.pi / 2}


@dataclass
class _RoomCanvas:
    room: Room
    inner: Rect  # the free floor: the room rectangle less its walls
    occupied: np.ndarray  # objects' footprints (for the corridor check)
    reserved: np.ndarray  # footprints plus their margins
    door_zone: np.ndarray  # kept clear in front of each doorway
    door_cells: list[tuple[int, int]]
    tall_on_side: dict[str, list[tuple[float, float]]]  # intervals along each wall with tall furniture

    def cells(self, r: Rect) -> tuple[slice, slice]:
        """The canvas rows and columns a house-frame rectangle covers, clipped to the room."""
        i0 = max(math.floor((r.y0 - self.inner.y0) / CELL + 1e-6), 0)
        i1 = min(math.ceil((r.y1 - self.inner.y0) / CELL - 1e-6), self.occupied.shape[0])
        j0 = max(math.floor((r.x0 - self.inner.x0) / CELL + 1e-6), 0)
        j1 = min(math.ceil((r.x1 - self.inner.x0) / CELL - 1e-6), self.occupied.shape[1])
        return slice(i0, max(i0, i1)), slice(j0, max(j0, j1))


def _inner_rect(room: Room, outline: Rect) -> Rect:
    """The room's free floor: its rectangle less half an exterior wall on sides along the house outline and
    half an interior wall on the others."""
    r = room.rect

    def half(on_outline: bool) -> float:
        return (EXTERIOR_WALL if on_outline else INTERIOR_WALL) / 2

    return Rect(
        r.x0 + half(abs(r.x0 - outline.x0) < 1e-6),
        r.y0 + half(abs(r.y0 - outline.y0) < 1e-6),
        r.x1 - half(abs(r.x1 - outline.x1) < 1e-6),
        r.y1 - half(abs(r.y1 - outline.y1) < 1e-6),
    )


def _door_side(door: Door, inner: Rect) -> str:
    if door.axis == "x":
        return "south" if abs(door.y - inner.y0) < abs(door.y - inner.y1) else "north"
    return "west" if abs(door.x - inner.x0) < abs(door.x - inner.x1) else "east"


def _new_canvas(room: Room, outline: Rect, doors: list[Door]) -> _RoomCanvas:
    """An empty canvas of the room with each of its doorways' clearance zone marked, and a cell just inside
    each doorway for the corridor check."""
    inner = _inner_rect(room, outline)
    shape = (max(round(inner.depth / CELL), 1), max(round(inner.width / CELL), 1))
    canvas = _RoomCanvas(
        room,
        inner,
        np.zeros(shape, bool),
        np.zeros(shape, bool),
        np.zeros(shape, bool),
        [],
        {s: [] for s in SIDE_YAW},
    )
    for door in doors:
        if room.id not in door.rooms:
            continue
        side = _door_side(door, inner)
        hw = door.width / 2 + 0.1
        zone = {
            "south": Rect(door.x - hw, inner.y0, door.x + hw, inner.y0 + DOOR_CLEARANCE),
            "north": Rect(door.x - hw, inner.y1 - DOOR_CLEARANCE, door.x + hw, inner.y1),
            "west": Rect(inner.x0, door.y - hw, inner.x0 + DOOR_CLEARANCE, door.y + hw),
            "east": Rect(inner.x1 - DOOR_CLEARANCE, door.y - hw, inner.x1, door.y + hw),
        }[side]
        canvas.door_zone[canvas.cells(zone)] = True
        # a cell just inside the doorway, which the corridor check must keep connected
        px = min(max(door.x, inner.x0 + 0.2), inner.x1 - 0.2)
        py = min(max(door.y, inner.y0 + 0.2), inner.y1 - 0.2)
        cell = (int((py - inner.y0) / CELL), int((px - inner.x0) / CELL))
        canvas.door_cells.append((min(cell[0], shape[0] - 1), min(cell[1], shape[1] - 1)))
    return canvas


def _corridors_ok(canvas: _RoomCanvas) -> bool:
    """All doorways of the room connect through free floor at least 2 * PATH_HALF_WIDTH wide."""
    free = ~canvas.occupied
    walls = np.pad(free, 1, constant_values=False)
    clearance = ndimage.distance_transform_edt(walls)[1:-1, 1:-1] * CELL
    passable = clearance >= PATH_HALF_WIDTH
    labels, n = ndimage.label(passable)
    if n == 0:
        return False
    door_labels = set()
    for i, j in canvas.door_cells:
        # the doorway itself is narrow at the wall: look for passable floor near it
        win = labels[max(i - 8, 0) : i + 9, max(j - 8, 0) : j + 9]
        found = set(win[win > 0].tolist())
        if not found:
            return False
        door_labels.add(min(found))
    if len(door_labels) > 1:
        return False
    main = door_labels.pop() if door_labels else int(np.argmax(np.bincount(labels.ravel())[1:]) + 1)
    return (labels == main).sum() * CELL * CELL >= MIN_OPEN_AREA


def _footprint(x: float, y: float, yaw: float, w: float, d: float) -> Rect:
    quarter = round(yaw / (math.pi / 2)) % 2
    ex, ey = (d / 2, w / 2) if quarter else (w / 2, d / 2)
    return Rect(x - ex, y - ey, x + ex, y + ey)


def _expand(r: Rect, yaw: float, front: float, sides: float, back: float) -> Rect:
    """The footprint grown by a margin in front (the +y of the object's frame), behind and at its sides."""
    fx, fy = round(-math.sin(yaw)), round(math.cos(yaw))
    grow = {
        "x0": sides if fx == 0 else (front if fx < 0 else back),
        "x1": sides if fx == 0 else (front if fx > 0 else back),
        "y0": sides if fy == 0 else (front if fy < 0 else back),
        "y1": sides if fy == 0 else (front if fy > 0 else back),
    }
    return Rect(r.x0 - grow["x0"], r.y0 - grow["y0"], r.x1 + grow["x1"], r.y1 + grow["y1"])


class Furnisher:
    """Places objects in one house's rooms from a seeded generator."""

    def __init__(self, rng: np.random.Generator, outline: Rect, doors: list[Door]):
        self.rng = rng
        self.outline = outline
        self.doors = doors
        self.objects: list[PlacedObject] = []

    def _size(self, kind: ObjectKind, max_width: float | None = None) -> tuple[float, float, float]:
        w = float(self.rng.uniform(*kind.width))
        if max_width is not None:
            w = min(w, max_width)
        return w, float(self.rng.uniform(*kind.depth)), float(self.rng.uniform(*kind.height))

    def _colour(self, kind: ObjectKind) -> str:
        return str(self.rng.choice(kind.colours))

    def _add(
        self, canvas: _RoomCanvas, kind: ObjectKind, x, y, z, yaw, w, d, h, colour, on=None
    ) -> PlacedObject:
        """Records a placed object, with the next id and its position and size rounded to 0.1 mm."""
        obj = PlacedObject(
            id=len(self.objects),
            category=kind.category,
            colour=colour,
            room=canvas.room.id,
            x=round(x, 4),
            y=round(y, 4),
            z=round(z, 4),
            yaw=yaw,
            width=round(w, 4),
            depth=round(d, 4),
            height=round(h, 4),
            blocks=kind.blocks,
            on=on,
        )
        self.objects.append(obj)
        return obj

    def _fits(self, canvas: _RoomCanvas, footprint: Rect, margin_rect: Rect | None) -> bool:
        """Inside the room; a new object's footprint keeps off the door zones and earlier margins, and its
        own margin keeps off earlier footprints. Companions (margin None: chairs at a table) only avoid
        footprints; the corridor check still keeps every doorway passable."""
        inner = canvas.inner
        if (
            footprint.x0 < inner.x0 + WALL_PAD - 1e-6
            or footprint.y0 < inner.y0 + WALL_PAD - 1e-6
            or footprint.x1 > inner.x1 - WALL_PAD + 1e-6
            or footprint.y1 > inner.y1 - WALL_PAD + 1e-6
        ):
            return False
        cells = canvas.cells(footprint)
        if margin_rect is None:
            return not canvas.occupied[cells].any()
        if canvas.door_zone[cells].any():
            return False
        return not canvas.reserved[cells].any() and not canvas.occupied[canvas.cells(margin_rect)].any()

    def _commit(self, canvas: _RoomCanvas, footprint: Rect, margin_rect: Rect | None, blocks: bool) -> bool:
        """Marks a footprint as taken, unless it would cut the room's corridors."""
        sl = canvas.cells(footprint)
        if blocks:
            before = canvas.occupied[sl].copy()
            canvas.occupied[sl] = True
            if not _corridors_ok(canvas):
                canvas.occupied[sl] = before
                return False
        canvas.reserved[canvas.cells(margin_rect or footprint)] = True
        return True

    def _try_wall(self, canvas: _RoomCanvas, kind: ObjectKind, corner: bool, tries: int = 25):
        """Stands the kind with its back to a random wall (at one end of it for corner kinds); the object
        and the wall's side, or None. Tall pieces (over 1.15 m) are noted so that wall-mounted things above
        them hang at 1.6 m or higher."""
        inner = canvas.inner
        for _ in range(tries):
            side = str(self.rng.choice(list(SIDE_YAW)))
            yaw = SIDE_YAW[side]
            span = inner.width if side in ("south", "north") else inner.depth
            w, d, h = self._size(kind, max_width=span - 2 * WALL_PAD)
            if w < kind.width[0] - 1e-9:
                continue
            lo, hi = WALL_PAD + w / 2, span - WALL_PAD - w / 2
            if hi < lo:
                continue
            along = (lo if self.rng.random() < 0.5 else hi) if corner else float(self.rng.uniform(lo, hi))
            back = WALL_PAD + d / 2
            x, y = {
                "south": (inner.x0 + along, inner.y0 + back),
                "north": (inner.x0 + along, inner.y1 - back),
                "west": (inner.x0 + back, inner.y0 + along),
                "east": (inner.x1 - back, inner.y0 + along),
            }[side]
            fp = _footprint(x, y, yaw, w, d)
            margin = _expand(fp, yaw, FRONT_MARGIN, 0.0, WALL_PAD)
            if self._fits(canvas, fp, margin) and self._commit(canvas, fp, margin, kind.blocks):
                if h > 1.15:
                    canvas.tall_on_side[side].append((along - w / 2, along + w / 2))
                return self._add(canvas, kind, x, y, 0.0, yaw, w, d, h, self._colour(kind)), side
        return None

    def _try_middle(
        self, canvas: _RoomCanvas, kind: ObjectKind, tries: int = 25, margin: float = MIDDLE_MARGIN
    ):
        """Stands the kind free with a margin all round, first near the room centre and then anywhere; None
        if it does not fit. A dining table first asks for a wider margin, for its chairs."""
        inner = canvas.inner
        seats = kind.category == "dining_table"  # leave room for the chairs that come with it
        for attempt in range(tries):
            if seats:
                margin = 0.65 if attempt < tries // 2 else MIDDLE_MARGIN
            yaw = float(self.rng.choice([0.0, math.pi / 2, math.pi, -math.pi / 2]))
            w, d, h = self._size(kind)
            ext = (d / 2, w / 2) if round(yaw / (math.pi / 2)) % 2 else (w / 2, d / 2)
            pad = WALL_PAD + margin
            if inner.width - 2 * (ext[0] + pad) < 0 or inner.depth - 2 * (ext[1] + pad) < 0:
                continue
            # middle objects gather towards the room centre, as real furniture does, then anywhere
            cx, cy = inner.centre
            spread = 0.2 if attempt < tries // 2 else 10.0
            fx = float(np.clip(self.rng.normal(0, spread), -1, 1))
            fy = float(np.clip(self.rng.normal(0, spread), -1, 1))
            x = cx + fx * (inner.width / 2 - ext[0] - pad)
            y = cy + fy * (inner.depth / 2 - ext[1] - pad)
            fp = _footprint(x, y, yaw, w, d)
            m = _expand(fp, yaw, margin, margin, margin)
            if self._fits(canvas, fp, m) and self._commit(canvas, fp, m, kind.blocks):
                return self._add(canvas, kind, x, y, 0.0, yaw, w, d, h, self._colour(kind))
        return None

    def _try_rug(self, canvas: _RoomCanvas, kind: ObjectKind):
        """Rugs lie under furniture: only door zones matter, and the agent walks over them."""
        inner = canvas.inner
        w, d, h = self._size(kind)
        w, d = min(w, inner.width * 0.6), min(d, inner.depth * 0.6)
        cx, cy = inner.centre
        yaw = 0.0 if inner.width >= inner.depth else math.pi / 2
        if yaw:
            w, d = min(w, inner.depth * 0.6), min(d, inner.width * 0.6)
        return self._add(canvas, kind, cx, cy, 0.0, yaw, w, d, h, self._colour(kind))

    def _try_wall_mount(self, canvas: _RoomCanvas, kind: ObjectKind, tries: int = 20):
        """Hangs the kind on a wall clear of doorways and other wall-mounted things, and above 1.6 m over
        tall furniture; None if no spot is found."""
        inner = canvas.inner
        door_sides = {
            (_door_side(dr, inner), dr.x if dr.axis == "x" else dr.y, dr.width)
            for dr in self.doors
            if canvas.room.id in dr.rooms
        }
        for _ in range(tries):
            side = str(self.rng.choice(list(SIDE_YAW)))
            span = inner.width if side in ("south", "north") else inner.depth
            w, d, h = self._size(kind, max_width=span - 0.6)
            if w < kind.width[0] - 1e-9:
                continue
            lo, hi = 0.3 + w / 2, span - 0.3 - w / 2
            along = float(self.rng.uniform(lo, max(lo, hi)))
            origin = inner.x0 if side in ("south", "north") else inner.y0
            if any(s == side and abs(c - (origin + along)) < (wd + w) / 2 + 0.2 for s, c, wd in door_sides):
                continue
            z = float(self.rng.uniform(*kind.mount_height))
            if (
                any(lo < along + w / 2 and along - w / 2 < hi for lo, hi in canvas.tall_on_side[side])
                and z < 1.6
            ):
                continue
            if any(  # no two wall-mounted things overlap on one wall
                o.room == canvas.room.id
                and CATALOGUE[o.category].anchor == "wall_mount"
                and _side_of(o) == side
                and abs((o.x if side in ("south", "north") else o.y) - (origin + along))
                < (o.width + w) / 2 + 0.1
                for o in self.objects
            ):
                continue
            back = d / 2 + 0.001
            x, y = {
                "south": (origin + along, inner.y0 + back),
                "north": (origin + along, inner.y1 - back),
                "west": (inner.x0 + back, origin + along),
                "east": (inner.x1 - back, origin + along),
            }[side]
            return self._add(canvas, kind, x, y, z, SIDE_YAW[side], w, d, h, self._colour(kind))
        return None

    def _try_on_top(self, canvas: _RoomCanvas, kind: ObjectKind):
        """Stands the kind on a random host in the room (one of TOP_HOSTS with nothing on it yet); None if
        there is none or the kind is too big for it."""
        hosts = [
            o
            for o in self.objects
            if o.room == canvas.room.id
            and o.category in TOP_HOSTS
            and not any(c.on == o.id for c in self.objects)
        ]
        if not hosts:
            return None
        host = hosts[int(self.rng.integers(len(hosts)))]
        w, d, h = self._size(kind)
        if w > host.width - 0.05 or d > host.depth - 0.05:
            return None
        slack = (host.width - w) / 2 - 0.02
        off = float(self.rng.uniform(-slack, slack))
        x = host.x + off * math.cos(host.yaw)
        y = host.y + off * math.sin(host.yaw)
        return self._add(canvas, kind, x, y, host.height, host.yaw, w, d, h, self._colour(kind), on=host.id)

    def _place(self, canvas: _RoomCanvas, kind: ObjectKind, tries: int = 25):
        if kind.category == "rug":
            return self._try_rug(canvas, kind)
        if kind.anchor == "wall_mount":
            return self._try_wall_mount(canvas, kind)
        if kind.anchor == "on_counter":
            return self._try_on_top(canvas, kind)
        if kind.anchor in ("wall", "corner"):
            placed = self._try_wall(canvas, kind, corner=kind.anchor == "corner", tries=tries)
            return placed[0] if placed else None
        return self._try_middle(canvas, kind, tries=tries)

    def _place_group(self, canvas: _RoomCanvas, kind: ObjectKind, tries: int = 25) -> PlacedObject | None:
        """Places an object with its companions; a dining table no chair fits at is taken back."""
        snapshot = (canvas.occupied.copy(), canvas.reserved.copy(), len(self.objects))
        obj = self._place(canvas, kind, tries)
        if obj is None:
            return None
        self._companions(canvas, obj)
        if obj.category == "dining_table" and len(self.objects) == snapshot[2] + 1:
            canvas.occupied, canvas.reserved = snapshot[0], snapshot[1]
            del self.objects[snapshot[2] :]
            return None
        return obj

    def _companions(self, canvas: _RoomCanvas, obj: PlacedObject) -> None:
        """Objects that come in groups: chairs round a dining table, a chair at a desk, nightstands by a bed."""
        if obj.category == "dining_table" and "chair" in CATALOGUE:
            self._chairs_around(canvas, obj)
        elif obj.category == "desk" and "office_chair" in CATALOGUE:
            self._beside(canvas, obj, CATALOGUE["office_chair"], [(0.0, 1)])
        elif obj.category == "bed" and "nightstand" in CATALOGUE:
            self._beside(canvas, obj, CATALOGUE["nightstand"], [(-1, 0), (1, 0)])

    def _local_to_world(self, host: PlacedObject, lx: float, ly: float) -> tuple[float, float]:
        c, s = math.cos(host.yaw), math.sin(host.yaw)
        return host.x + c * lx - s * ly, host.y + s * lx + c * ly

    def _beside(self, canvas: _RoomCanvas, host: PlacedObject, kind: ObjectKind, slots) -> None:
        """Adds a ``kind`` at each slot that fits: (0, 1) in front of the host facing it, (±1, 0) at its
        side with its back in line with the host's. Nothing where the room type never has the kind."""
        if canvas.room.type not in kind.rooms:
            return
        for sx, sy in slots:
            w, d, h = self._size(kind)
            if sy:  # in front, facing the host
                lx, ly, yaw = 0.0, host.depth / 2 + d / 2 + 0.05, host.yaw + math.pi
            else:  # at the host's side, back to the same wall
                lx, ly, yaw = sx * (host.width / 2 + w / 2 + 0.05), -host.depth / 2 + d / 2, host.yaw
            x, y = self._local_to_world(host, lx, ly)
            fp = _footprint(x, y, yaw, w, d)
            if self._fits(canvas, fp, None) and self._commit(canvas, fp, None, kind.blocks):
                self._add(
                    canvas,
                    kind,
                    x,
                    y,
                    0.0,
                    (yaw + math.pi) % (2 * math.pi) - math.pi,
                    w,
                    d,
                    h,
                    self._colour(kind),
                )

    def _chairs_around(self, canvas: _RoomCanvas, table: PlacedObject) -> None:
        """Sets chairs of one colour and size round a dining table: one to three along each long side, and
        one at each end of a table over 1.3 m wide; chairs that do not fit are left out."""
        kind = CATALOGUE["chair"]
        if canvas.room.type not in kind.rooms:
            return
        colour = self._colour(kind)
        w, d, h = self._size(kind)
        per_side = max(1, min(3, int(table.width / 0.6)))
        slots = []
        for k in range(per_side):
            lx = (k - (per_side - 1) / 2) * table.width / per_side
            slots += [
                (lx, table.depth / 2 + d / 2 + 0.03, math.pi),
                (lx, -table.depth / 2 - d / 2 - 0.03, 0.0),
            ]
        if table.width > 1.3:
            slots += [
                (table.width / 2 + d / 2 + 0.03, 0.0, math.pi / 2),
                (-table.width / 2 - d / 2 - 0.03, 0.0, -math.pi / 2),
            ]
        for lx, ly, rel in slots:
            x, y = self._local_to_world(table, lx, ly)
            yaw = (table.yaw + rel + math.pi) % (2 * math.pi) - math.pi
            fp = _footprint(x, y, yaw, w, d)
            if self._fits(canvas, fp, None) and self._commit(canvas, fp, None, kind.blocks):
                self._add(canvas, kind, x, y, 0.0, yaw, w, d, h, colour)

    def furnish(self, room: Room) -> None:
        """Furnishes one room: its priority pieces first, then weighted picks until the room is full."""
        canvas = _new_canvas(room, self.outline, self.doors)
        kinds = kinds_for_room(room.type)
        limit = int(np.clip(room.rect.area / 2.6, 3, 9))
        floor_count = 0
        firsts: set[str] = set()
        for entry in PRIORITY.get(room.type, []):
            options = [c for c in ((entry,) if isinstance(entry, str) else entry) if c in CATALOGUE]
            firsts.update(options)
            for category in self.rng.permutation(options):
                kind = CATALOGUE[str(category)]
                obj = self._place_group(canvas, kind, tries=60)
                if obj is not None:
                    floor_count += kind.anchor not in ("wall_mount", "on_counter")
                    break
        ordinary = [
            k
            for k in kinds
            if k.category not in firsts and k.category not in ("chair", "office_chair", "nightstand")
        ]
        placed = {o.category for o in self.objects if o.room == room.id}
        wall_mounted = 0
        for _ in range(40):
            if floor_count >= limit:
                break
            pool = [k for k in ordinary if k.multiple or k.category not in placed]
            if not pool:
                break
            weights = np.array([float(k.rooms.get(room.type, 0)) for k in pool])
            weights = np.where(weights >= 2, weights, weights * (self.rng.random() < 0.4))
            if weights.sum() <= 0:
                break
            kind = pool[int(self.rng.choice(len(pool), p=weights / weights.sum()))]
            if kind.anchor == "wall_mount" and wall_mounted >= MAX_WALL_MOUNTED:
                ordinary = [k for k in ordinary if k.anchor != "wall_mount"]
                continue
            obj = self._place_group(canvas, kind)
            if obj is None:
                ordinary = [k for k in ordinary if k is not kind]
                continue
            placed.add(kind.category)
            if kind.anchor == "wall_mount":
                wall_mounted += 1
            elif kind.anchor != "on_counter":
                floor_count += 1


def _side_of(obj: PlacedObject) -> str:
    for side, yaw in SIDE_YAW.items():
        if abs((obj.yaw - yaw + math.pi) % (2 * math.pi) - math.pi) < 1e-6:
            return side
    return "?"

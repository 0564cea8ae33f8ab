"""The house as data: rooms, walls, doorways and objects, independent of MuJoCo.

Coordinates are metres in the house frame: x to the east, y to the north, z up, the origin at the
south-west corner of the outer boundary. Everything here is plain data so it can be saved, drawn,
described by the speaker and compiled into MJCF without the generator.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from typing import Literal

ROOM_TYPES: tuple[str, ...] = (
    "living_room",
    "kitchen",
    "dining_room",
    "bedroom",
    "bathroom",
    "office",
    "hallway",
    "laundry",
)

EXTERIOR = -1  # the "room" on the outer side of an exterior wall


@dataclass(frozen=True)
class Rect:
    x0: float
    y0: float
    x1: float
    y1: float

    @property
    def width(self) -> float:
        """Extent along x in metres."""
        return self.x1 - self.x0

    @property
    def depth(self) -> float:
        """Extent along y in metres."""
        return self.y1 - self.y0

    @property
    def area(self) -> float:
        """Area in square metres."""
        return self.width * self.depth

    @property
    def centre(self) -> tuple[float, float]:
        """The (x, y) centre point."""
        return ((self.x0 + self.x1) / 2, (self.y0 + self.y1) / 2)

    def contains(self, x: float, y: float) -> bool:
        """Whether the point lies inside the rectangle or on its edge."""
        return self.x0 <= x <= self.x1 and self.y0 <= y <= self.y1


@dataclass(frozen=True)
class Room:
    id: int
    type: str
    rect: Rect  # wall centre lines; the free floor is inset by half a wall on each side
    floor: str  # floor material name (see mjcf.FLOOR_MATERIALS)
    wall_rgb: tuple[float, float, float]

    @property
    def name(self) -> str:
        """The room type in words, e.g. 'living room'."""
        return self.type.replace("_", " ")


@dataclass(frozen=True)
class Wall:
    """A straight wall between two rooms (or a room and the outside), along x or y."""

    x0: float
    y0: float
    x1: float
    y1: float
    rooms: tuple[int, int]  # (room on the low side, room on the high side); EXTERIOR for outside
    thickness: float

    @property
    def axis(self) -> Literal["x", "y"]:
        """The axis the wall runs along ('x' when y0 == y1)."""
        return "x" if self.y0 == self.y1 else "y"

    @property
    def length(self) -> float:
        """Length in metres along its axis."""
        return abs(self.x1 - self.x0) + abs(self.y1 - self.y0)


@dataclass(frozen=True)
class Door:
    """An opening in a wall: a doorway with a frame, or a wide opening between open-plan rooms."""

    id: int
    rooms: tuple[int, int]
    x: float  # centre of the opening on the wall's centre line
    y: float
    axis: Literal["x", "y"]  # the axis of the wall it is cut into
    width: float
    height: float
    kind: Literal["door", "opening"]


@dataclass(frozen=True)
class PlacedObject:
    id: int
    category: str
    colour: str
    room: int
    x: float  # footprint centre
    y: float
    z: float  # height of the object's base above the floor (wall-mounted and on-counter objects)
    yaw: float  # radians, counter-clockwise; 0 means the object's front faces +y
    width: float
    depth: float
    height: float
    blocks: bool
    on: int | None = None  # the object it stands on, if any

    @property
    def name(self) -> str:
        """Colour and category in words, e.g. 'white office chair'."""
        return f"{self.colour} {self.category.replace('_', ' ')}"


@dataclass
class House:
    seed: int
    generator_version: str
    outline: Rect
    wall_height: float
    rooms: list[Room]
    walls: list[Wall]
    doors: list[Door]
    objects: list[PlacedObject] = field(default_factory=list)

    def room_at(self, x: float, y: float) -> Room | None:
        """The room whose centre-line rectangle contains the point (the first, on a shared wall)."""
        for room in self.rooms:
            if room.rect.contains(x, y):
                return room
        return None

    def to_dict(self) -> dict:
        """The house as plain nested dicts and lists, in the form from_dict reads."""
        return asdict(self)

    @classmethod
    def from_dict(cls, data: dict) -> House:
        """Rebuilds a house saved with to_dict; raises KeyError/TypeError/ValueError on malformed data."""
        return cls(
            seed=int(data["seed"]),
            generator_version=str(data["generator_version"]),
            outline=Rect(**data["outline"]),
            wall_height=float(data["wall_height"]),
            rooms=[
                Room(r["id"], r["type"], Rect(**r["rect"]), r["floor"], tuple(r["wall_rgb"]))
                for r in data["rooms"]
            ],
            walls=[
                Wall(w["x0"], w["y0"], w["x1"], w["y1"], tuple(w["rooms"]), w["thickness"])
                for w in data["walls"]
            ],
            doors=[Door(**{**d, "rooms": tuple(d["rooms"])}) for d in data["doors"]],
            objects=[PlacedObject(**o) for o in data["objects"]],
        )

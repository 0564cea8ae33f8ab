"""Turning what a user names (a seed or a saved house file) into a House, with errors that say why.

Two entry points, because they trust different people: `load_scene` serves the operator's own
commands and may open the file they name; `scene_for_reset` serves a request off the network and
never opens a path it was given (only a bare name inside the sim's configured scenes folder).
"""

from __future__ import annotations

import hashlib
import json
import math
import re
from pathlib import Path
from typing import Any

import numpy as np

from tsnav.kernel.errors import UserError
from tsnav.services.sim.mjcf import FLOOR_MATERIALS
from tsnav.services.sim.world import World
from tsnav.world.catalogue import CATALOGUE
from tsnav.world.floorplan import extract_walls
from tsnav.world.generator import MAX_SEED, generate_house
from tsnav.world.house import ROOM_TYPES, Door, House, Rect, Room

SCENE_NAME = re.compile(r"[A-Za-z0-9][A-Za-z0-9_-]{0,63}")  # no dots or slashes: never a path
MAX_HOUSE_SIDE_M = 100.0  # generated houses are under 20 m a side; the grid grows with the square
MAX_HOUSE_FILE_BYTES = 4 << 20
LIMITS = {"rooms": 64, "walls": 1024, "doors": 256, "objects": 2048}


def is_seed(scene: str | int) -> bool:
    """An integer, or up to 19 digits (longer strings are no seed, and Python refuses to read 4,300)."""
    if isinstance(scene, int):
        return not isinstance(scene, bool)
    text = scene.strip().lstrip("-")
    return text.isascii() and text.isdigit() and len(text) <= 19


def house_from_seed(scene: str | int) -> House:
    """The generated house of a seed; UserError when it is outside 0..MAX_SEED."""
    seed = int(str(scene).strip())
    if not 0 <= seed <= MAX_SEED:
        raise UserError(f"unknown scene seed {seed}: seeds run from 0 to {MAX_SEED}")
    return generate_house(seed)


def load_scene(scene: str | int) -> House:
    """A house from a seed ("17") or from a JSON file written by `tsnav scene show` (the operator's own)."""
    if is_seed(scene):
        return house_from_seed(scene)
    return house_from_map(read_house_file(Path(str(scene).strip())), f"scene file {scene}")


def read_house_file(path: Path) -> dict[str, Any]:
    """The JSON map of a house file, with one line saying what is wrong with a bad one."""
    if not path.is_file():
        raise UserError(f"scene {str(path)!r} is neither a seed (an integer) nor an existing house file")
    try:
        if path.stat().st_size > MAX_HOUSE_FILE_BYTES:
            raise UserError(f"scene file {path} is over {MAX_HOUSE_FILE_BYTES >> 20} MiB: not a tsnav house")
        data = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError) as exc:
        raise UserError(f"cannot read scene file {path}: {exc}") from exc
    except json.JSONDecodeError as exc:
        raise UserError(f"scene file {path} is not valid JSON: {exc}") from exc
    if not isinstance(data, dict):
        raise UserError(f"scene file {path} is not a tsnav house (a JSON map)")
    return data


def reset_key(scene: str | int, house: dict[str, Any] | None) -> str:
    """What a reset's world is built from, as a cache key (the worker rebuilds only when it changes):
    the inline house's digest, a seed, or a bare scene name. A path is refused here, before the file
    system is touched, so a client can neither make the sim read a device or pipe nor learn which
    files exist on its host."""
    if house is not None:
        return (
            "house:"
            + hashlib.sha256(json.dumps(house, sort_keys=True, default=str).encode()).hexdigest()[:16]
        )
    if is_seed(scene):
        return f"seed:{int(str(scene).strip())}"
    name = str(scene)
    if not SCENE_NAME.fullmatch(name):
        raise UserError(
            f"scene {name[:80]!r} is not a seed or a scene name (letters, digits, _ and -): "
            "send a house file's contents as the episode's `house`, not its path"
        )
    return f"name:{name}"


def scene_for_reset(scene: str | int, house: dict[str, Any] | None, scenes_dir: str) -> House:
    """The house a sim reset asks for: the inline `house` map when given, else a seed, else a bare
    name looked up in `scenes_dir` (the only files a request can reach)."""
    key = reset_key(scene, house)
    if house is not None:
        return house_from_map(house, "the request's house")
    if key.startswith("seed:"):
        return house_from_seed(scene)
    name = str(scene)
    if not scenes_dir:
        raise UserError(f"scene {name!r} is not a seed, and this sim has no scenes folder (sim.scenes_dir)")
    path = Path(scenes_dir) / f"{name}.json"
    if not path.is_file():
        raise UserError(f"no scene named {name!r} in this sim's scenes folder")
    return house_from_map(read_house_file(path), f"scene {name!r}")


def house_from_map(data: Any, where: str) -> House:
    """A House from a map as `tsnav scene show` writes it, checked before anything is built from it:
    finite numbers, a bounded outline and bounded counts, known room types, floors and categories."""
    if not isinstance(data, dict):
        raise UserError(f"{where} is not a tsnav house (a map)")
    for key, limit in LIMITS.items():
        items = data.get(key)
        if not isinstance(items, list) or len(items) > limit:
            raise UserError(f"{where} is not a tsnav house: {key!r} must be a list of at most {limit}")
    bad = _first_bad_number(data)
    if bad is not None:
        raise UserError(f"{where} is not a tsnav house: {bad}")
    try:
        built = House.from_dict(data)
        o = built.outline
        if not (0 < o.width <= MAX_HOUSE_SIDE_M and 0 < o.depth <= MAX_HOUSE_SIDE_M):
            raise UserError(f"{where}: the outline must be 0-{MAX_HOUSE_SIDE_M:.0f} m a side")
        if not 0 < built.wall_height <= 10:
            raise UserError(f"{where}: wall_height must be 0-10 m")
        for room in built.rooms:
            if room.type not in ROOM_TYPES or room.floor not in FLOOR_MATERIALS:
                raise UserError(
                    f"{where}: room {room.id} has an unknown type {room.type!r} or floor {room.floor!r}"
                )
        for obj in built.objects:
            if obj.category not in CATALOGUE:
                raise UserError(f"{where}: object {obj.id} has an unknown category {obj.category!r}")
    except (KeyError, TypeError, ValueError, AttributeError) as exc:
        raise UserError(f"{where} is not a tsnav house (bad or missing field: {exc})") from exc
    return built


def _first_bad_number(node: Any, path: str = "", depth: int = 0) -> str | None:
    """Where a house map holds a non-finite or out-of-range number, or nests too deep; None if nowhere."""
    if depth > 6:
        return f"{path or 'the map'} nests deeper than a house does"
    if isinstance(node, dict):
        items = node.items()
    elif isinstance(node, list):
        items = enumerate(node)
    else:
        number = isinstance(node, float | int) and not isinstance(node, bool)
        if number and (not math.isfinite(node) or abs(node) > 1e6):
            return f"{path} is {node!r}, not a finite number within ±1e6"
        return None
    for key, value in items:
        bad = _first_bad_number(value, f"{path}.{key}" if path else str(key), depth + 1)
        if bad is not None:
            return bad
    return None


def parse_pose(text: str) -> tuple[float, float, float]:
    """ "X,Y,HEADING" in metres and degrees (counter-clockwise from +x) -> (x, y, radians)."""
    try:
        x, y, heading = (float(v) for v in text.split(","))
    except ValueError as exc:
        raise UserError(
            f"pose {text!r} must be X,Y,HEADING: metres, metres, degrees (e.g. 3.2,4.5,90)"
        ) from exc
    return x, y, float(np.radians(heading))


def default_pose(world: World) -> tuple[float, float, float]:
    """The navigable spot nearest the living room's centre (or the largest room's), facing +x."""
    house = world.house
    rooms = [r for r in house.rooms if r.type == "living_room"] or sorted(
        house.rooms, key=lambda r: -r.rect.area
    )
    grid = world.grid
    free = grid.spec.centre_of(np.argwhere(grid.largest_component() & (grid.clearance >= 0.3)))
    centre = np.array(rooms[0].rect.centre)
    x, y = free[np.argmin(np.linalg.norm(free - centre, axis=1))]
    return float(x), float(y), 0.0


def hand_built_house(
    rooms: list[tuple[str, Rect]], doors: list[tuple[int, int, float, float, str, float]], seed: int = 0
) -> House:
    """An unfurnished house from room rectangles and doors (rooms a, b, x, y, wall axis, width):
    for tests and experiments that need a known layout."""
    outline = Rect(
        min(r.x0 for _, r in rooms),
        min(r.y0 for _, r in rooms),
        max(r.x1 for _, r in rooms),
        max(r.y1 for _, r in rooms),
    )
    walls = extract_walls({i: r for i, (_, r) in enumerate(rooms)}, outline)
    return House(
        seed=seed,
        generator_version="hand-built",
        outline=outline,
        wall_height=2.7,
        rooms=[Room(i, t, r, "oak", (0.9, 0.9, 0.9)) for i, (t, r) in enumerate(rooms)],
        walls=walls,
        doors=[Door(i, (a, b), x, y, axis, w, 2.1, "door") for i, (a, b, x, y, axis, w) in enumerate(doors)],
        objects=[],
    )

"""Turning what a user names (a seed or a saved house file) into a House, with errors that say why."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from tsnav.errors import UserError
from tsnav.services.sim.floorplan import extract_walls
from tsnav.services.sim.generator import MAX_SEED, generate_house
from tsnav.services.sim.house import Door, House, Rect, Room
from tsnav.services.sim.world import World


def load_scene(scene: str | int) -> House:
    """A house from a seed ("17") or from a JSON file written by `tsnav scene show`."""
    text = str(scene).strip()
    if text.lstrip("-").isdigit():
        seed = int(text)
        if not 0 <= seed <= MAX_SEED:
            raise UserError(f"unknown scene seed {seed}: seeds run from 0 to {MAX_SEED}")
        return generate_house(seed)
    path = Path(text)
    if not path.exists():
        raise UserError(f"scene {text!r} is neither a seed (an integer) nor an existing house file")
    try:
        return House.from_dict(json.loads(path.read_text()))
    except (OSError, UnicodeDecodeError) as exc:
        raise UserError(f"cannot read scene file {path}: {exc}") from exc
    except json.JSONDecodeError as exc:
        raise UserError(f"scene file {path} is not valid JSON: {exc}") from exc
    except (KeyError, TypeError, ValueError) as exc:
        raise UserError(f"scene file {path} is not a tsnav house (bad or missing field: {exc})") from exc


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

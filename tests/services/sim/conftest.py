"""Shared fixtures: one generated house compiled once per session, and small hand-made houses."""

from __future__ import annotations

import pytest

from tsnav.services.sim.floorplan import extract_walls
from tsnav.services.sim.generator import generate_house
from tsnav.services.sim.house import Door, House, Rect, Room
from tsnav.services.sim.world import World


def hand_house(
    rects: list[tuple[str, Rect]], doors: list[tuple[int, int, float, float, str, float]]
) -> House:
    """A house from room rectangles and doors (rooms a, b, x, y, wall axis, width), no furniture."""
    outline = Rect(
        min(r.x0 for _, r in rects),
        min(r.y0 for _, r in rects),
        max(r.x1 for _, r in rects),
        max(r.y1 for _, r in rects),
    )
    rooms = [Room(i, t, r, "oak", (0.9, 0.9, 0.9)) for i, (t, r) in enumerate(rects)]
    walls = extract_walls({i: r for i, (_, r) in enumerate(rects)}, outline)
    door_objs = [Door(i, (a, b), x, y, axis, w, 2.1, "door") for i, (a, b, x, y, axis, w) in enumerate(doors)]
    return House(
        seed=0,
        generator_version="test",
        outline=outline,
        wall_height=2.7,
        rooms=rooms,
        walls=walls,
        doors=door_objs,
        objects=[],
    )


@pytest.fixture(scope="session")
def two_rooms() -> World:
    """Two 4 x 3 m rooms side by side, joined by a 0.9 m door in the middle of the shared wall."""
    house = hand_house(
        [("bedroom", Rect(0.0, 0.0, 4.0, 3.0)), ("kitchen", Rect(4.0, 0.0, 8.0, 3.0))],
        [(0, 1, 4.0, 1.5, "y", 0.9)],
    )
    world = World(house)
    yield world
    world.close()


@pytest.fixture(scope="session")
def house():
    return generate_house(4)


@pytest.fixture(scope="session")
def world(house) -> World:
    w = World(house)
    yield w
    w.close()

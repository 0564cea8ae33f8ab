"""Shared fixtures: one generated house compiled once per session, and small hand-made houses."""

from __future__ import annotations

import pytest

from tsnav.services.sim.generator import generate_house
from tsnav.services.sim.house import Rect
from tsnav.services.sim.scenes import hand_built_house
from tsnav.services.sim.world import World


@pytest.fixture(scope="session")
def two_rooms() -> World:
    """Two 4 x 3 m rooms side by side, joined by a 0.9 m door in the middle of the shared wall."""
    house = hand_built_house(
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

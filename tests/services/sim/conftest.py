"""Sim fixtures: one generated house compiled once per session (the hand-made one is in tests/conftest.py)."""

from __future__ import annotations

import pytest

from tsnav.services.sim.world import World
from tsnav.world.generator import generate_house


@pytest.fixture(scope="session")
def house():
    return generate_house(4)


@pytest.fixture(scope="session")
def world(house) -> World:
    w = World(house)
    yield w
    w.close()

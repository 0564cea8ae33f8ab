"""Fixtures shared across the suite: a small hand-made house, and tsnav systems of real processes
(tsnav.local starts them)."""

from __future__ import annotations

from collections.abc import Iterator

import pytest

from tsnav import local
from tsnav.services.sim.house import Rect
from tsnav.services.sim.scenes import hand_built_house
from tsnav.services.sim.world import World


@pytest.fixture(scope="session")
def two_rooms() -> Iterator[World]:
    """Two 4 x 3 m rooms side by side, joined by a 0.9 m door in the middle of the shared wall."""
    house = hand_built_house(
        [("bedroom", Rect(0.0, 0.0, 4.0, 3.0)), ("kitchen", Rect(4.0, 0.0, 8.0, 3.0))],
        [(0, 1, 4.0, 1.5, "y", 0.9)],
    )
    world = World(house)
    yield world
    world.close()


@pytest.fixture(scope="module")
def bus_system():
    """A factory: bus_system([("sim", ["--workers", "2"])], "tag") -> LocalSystem, stopped after the module."""
    started: list[local.LocalSystem] = []

    def start(services: list[tuple[str, list[str]]], tag: str) -> local.LocalSystem:
        try:
            started.append(local.start(services, tag))
        except RuntimeError as exc:
            pytest.fail(str(exc))
        return started[-1]

    yield start
    for s in started:
        local.stop(s)

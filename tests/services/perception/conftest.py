"""Panoramas from real renders for the perception tests."""

from __future__ import annotations

import pytest

from tsnav.services.sim.config import SimConfig
from tsnav.services.sim.house import Rect
from tsnav.services.sim.scenes import hand_built_house
from tsnav.services.sim.service import SimWorker
from tsnav.services.sim.world import World


@pytest.fixture(scope="session")
def two_rooms_world():
    house = hand_built_house(
        [("bedroom", Rect(0.0, 0.0, 4.0, 3.0)), ("kitchen", Rect(4.0, 0.0, 8.0, 3.0))],
        [(0, 1, 4.0, 1.5, "y", 0.9)],
    )
    world = World(house)
    yield world
    world.close()


@pytest.fixture(scope="session")
def observation():
    """A sim observation (the panorama map the perception service receives) at val_unseen:0's start."""
    from tsnav.dataset.episodes import find_episode

    e = find_episode("val_unseen:0")
    worker = SimWorker(0, SimConfig())
    obs = worker.handle(
        "reset",
        {
            "episode": {
                "scene": e.scene,
                "start_position": list(e.start_position),
                "start_heading": e.start_heading,
            }
        },
    )
    worker.close()
    return obs

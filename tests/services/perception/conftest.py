"""Panoramas from real renders for the perception tests."""

from __future__ import annotations

import pytest

from tsnav.services.sim.config import SimConfig
from tsnav.services.sim.core import SimWorker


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

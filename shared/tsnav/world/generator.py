"""A whole house from a seed: floor plan, then furniture. Same seed, same house, on any machine."""

from __future__ import annotations

import numpy as np

from tsnav.world.floorplan import generate_plan
from tsnav.world.furnish import Furnisher
from tsnav.world.house import House

GENERATOR_VERSION = "1.0"
MAX_SEED = 2**31 - 1


def generate_house(seed: int) -> House:
    """Generates house `seed` (0 .. 2**31-1)."""
    if not isinstance(seed, int | np.integer) or not 0 <= int(seed) <= MAX_SEED:
        raise ValueError(f"house seed must be an integer in 0..{MAX_SEED}, got {seed!r}")
    seed = int(seed)
    rng = np.random.default_rng([seed, 0x7A5E])
    _types, plan = generate_plan(rng)
    furnisher = Furnisher(rng, plan.outline, plan.doors)
    for room in plan.rooms:
        furnisher.furnish(room)
    return House(
        seed=seed,
        generator_version=GENERATOR_VERSION,
        outline=plan.outline,
        wall_height=plan.wall_height,
        rooms=plan.rooms,
        walls=plan.walls,
        doors=plan.doors,
        objects=furnisher.objects,
    )

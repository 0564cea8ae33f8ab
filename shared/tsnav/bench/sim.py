"""`tsnav bench sim`: the simulator's costs, each against a baseline measured in the same run.

The machine is shared and noisy, so timed variants are interleaved round by round and reported as
medians; ratios against the same-run baseline are the figures to compare across machines.
"""

from __future__ import annotations

import os
import statistics
import time
from collections.abc import Callable
from dataclasses import replace

import mujoco
import numpy as np

from tsnav.services.sim.config import SimConfig
from tsnav.services.sim.scenes import default_pose
from tsnav.services.sim.world import Action, World
from tsnav.world.generator import generate_house


def _bare_loop(world: World, segmentation: bool) -> Callable[[], None]:
    """The same views rendered with nothing but MuJoCo calls: update, render, read RGB and depth."""
    r = world._renderer
    m, d = world.model, world.data

    def run() -> None:
        mujoco.mj_kinematics(m, d)
        mujoco.mj_camlight(m, d)
        for opt, rect, depth, seg in ((r._opt, r._rect, r._depth_buf, False),) + (
            ((r._seg_opt, r._seg_rect, None, True),) if segmentation else ()
        ):
            r._scene.flags[mujoco.mjtRndFlag.mjRND_SEGMENT] = int(seg)
            r._scene.flags[mujoco.mjtRndFlag.mjRND_IDCOLOR] = int(seg)
            buf = r._seg_buf if seg else r._rgb_buf
            for cam in r._cams:
                mujoco.mjv_updateScene(m, d, opt, r._pert, cam, mujoco.mjtCatBit.mjCAT_ALL, r._scene)
                mujoco.mjr_render(rect, r._scene, r._ctx)
                mujoco.mjr_readPixels(buf, depth, rect, r._ctx)
        r._scene.flags[mujoco.mjtRndFlag.mjRND_SEGMENT] = 0
        r._scene.flags[mujoco.mjtRndFlag.mjRND_IDCOLOR] = 0

    return run


def _interleaved(variants: dict[str, Callable[[], None]], rounds: int) -> dict[str, float]:
    """Median milliseconds per call of each variant, run in turn each round after a warm-up."""
    for fn in variants.values():
        fn()
    samples: dict[str, list[float]] = {k: [] for k in variants}
    for _ in range(rounds):
        for name, fn in variants.items():
            t = time.perf_counter()
            fn()
            samples[name].append((time.perf_counter() - t) * 1000)
    return {k: statistics.median(v) for k, v in samples.items()}


def bench_panorama(seed: int, rounds: int) -> dict:
    """Median panorama times against bare MuJoCo rendering, what mesh merging saves, and what shadows and
    the other multisampling setting (4 samples against none, or none against 4) cost."""
    house = generate_house(seed)
    world = World(house)
    x, y, heading = default_pose(world)
    world.reset(x, y, heading)
    world.panorama()  # opens the renderer
    unmerged = World(house, merge_meshes=False)
    unmerged.reset(x, y, heading)
    unmerged.panorama()
    shadows = World(house, replace(world.cfg, sensors=replace(world.cfg.sensors, shadows=True)))
    shadows.reset(x, y, heading)
    shadows.panorama()
    samples = 0 if world.cfg.sensors.multisample else 4
    resampled = World(house, replace(world.cfg, sensors=replace(world.cfg.sensors, multisample=samples)))
    resampled.reset(x, y, heading)
    resampled.panorama()
    times = _interleaved(
        {
            "tsnav": lambda: world.panorama(),
            "bare": _bare_loop(world, segmentation=True),
            "tsnav_no_seg": lambda: world.panorama(segmentation=False),
            "bare_no_seg": _bare_loop(world, segmentation=False),
            "unmerged": lambda: unmerged.panorama(),
            "shadows": lambda: shadows.panorama(),
            "multisample_other": lambda: resampled.panorama(),
        },
        rounds,
    )
    world.panorama()
    unmerged.panorama()
    out = {
        "house": seed,
        "rooms": len(house.rooms),
        "objects": len(house.objects),
        "model_geoms": world.model.ngeom,
        "drawn_geoms_rgb_pass": world._renderer.drawn_geoms,
        "drawn_geoms_unmerged": unmerged._renderer.drawn_geoms,
        "ms": {k: round(v, 2) for k, v in times.items()},
        "ratio_vs_bare": round(times["tsnav"] / times["bare"], 3),
        "ratio_vs_bare_no_seg": round(times["tsnav_no_seg"] / times["bare_no_seg"], 3),
        "merging_speedup": round(times["unmerged"] / times["tsnav"], 2),
        "shadow_cost": round(times["shadows"] / times["tsnav"], 2),
        "multisample": {
            "default": world.cfg.sensors.multisample,
            "other": samples,
            "other_ratio": round(times["multisample_other"] / times["tsnav"], 3),
        },
        "gl": {"platform": os.environ.get("MUJOCO_GL", "egl"), **world._renderer.gl_strings()},
    }
    for w in (world, unmerged, shadows, resampled):
        w.close()
    return out


def bench_actions(seed: int, steps: int) -> dict:
    """Microseconds per random low-level action against one bare MuJoCo collision query."""
    house = generate_house(seed)
    world = World(house)
    x, y, heading = default_pose(world)
    world.reset(x, y, heading)
    rng = np.random.default_rng(0)
    actions = rng.choice([Action.MOVE_FORWARD] * 3 + [Action.TURN_LEFT, Action.TURN_RIGHT], size=steps)
    t = time.perf_counter()
    collisions = sum(world.step(a) for a in actions)
    per_step = (time.perf_counter() - t) / steps * 1e6
    # baseline: one bare MuJoCo collision query at the agent's pose
    t = time.perf_counter()
    for _ in range(steps):
        mujoco.mj_kinematics(world.model, world.data)
        mujoco.mj_collision(world.model, world.data)
    bare = (time.perf_counter() - t) / steps * 1e6
    return {
        "us_per_action": round(per_step, 1),
        "us_bare_collision_query": round(bare, 1),
        "collided_fraction": round(collisions / steps, 3),
    }


def bench_geodesic(seed: int, queries: int) -> dict:
    """Geodesic field build and query times on one house, and how much longer geodesics are than lines."""
    house = generate_house(seed)
    world = World(house)
    grid = world.grid
    free = grid.spec.centre_of(np.argwhere(grid.largest_component()))
    rng = np.random.default_rng(1)
    goals = free[rng.choice(len(free), 5, replace=False)]
    t = time.perf_counter()
    for g in goals:
        grid.field(g)
    build = (time.perf_counter() - t) / len(goals) * 1000
    starts = free[rng.choice(len(free), queries)]
    field = grid.field(goals[0])
    t = time.perf_counter()
    for s in starts:
        field.distance(s[None])
    single = (time.perf_counter() - t) / queries * 1e6
    t = time.perf_counter()
    field.distance(starts)
    batched = (time.perf_counter() - t) / queries * 1e6
    euclid = np.linalg.norm(starts - goals[0], axis=1)
    geo = field.distance(starts)
    return {
        "ms_field_build": round(build, 2),
        "us_per_query": round(single, 1),
        "us_per_query_batched": round(batched, 2),
        "grid_cells": int(grid.navigable.size),
        "geodesic_over_euclid_mean": round(float(np.mean(geo / np.maximum(euclid, 1e-6))), 3),
    }


def bench_generation(seeds: list[int]) -> dict:
    """Median milliseconds to generate, compile and grid the houses of `seeds`."""
    gen, compile_, grid = [], [], []
    for s in seeds:
        t = time.perf_counter()
        house = generate_house(s)
        gen.append(time.perf_counter() - t)
        t = time.perf_counter()
        world = World(house)
        compile_.append(time.perf_counter() - t)
        t = time.perf_counter()
        _ = world.grid
        grid.append(time.perf_counter() - t)
    ms = lambda v: round(1000 * statistics.median(v), 1)  # noqa: E731
    return {
        "houses": len(seeds),
        "ms_generate_median": ms(gen),
        "ms_generate_max": round(1000 * max(gen), 1),
        "ms_compile_median": ms(compile_),
        "ms_grid_median": ms(grid),
    }


def run_sim_bench(
    seed: int = 2000, rounds: int = 15, progress: Callable[[str], None] = lambda _: None
) -> dict:
    """All simulator figures for docs/BENCHMARKS.md."""
    progress("panorama")
    pano = bench_panorama(seed, rounds)
    progress("actions")
    actions = bench_actions(seed, 2000)
    progress("geodesics")
    geo = bench_geodesic(seed, 2000)
    progress("generation")
    gen = bench_generation(list(range(20)))
    return {
        "panorama": pano,
        "actions": actions,
        "geodesic": geo,
        "generation": gen,
        "config": {
            "rgb": SimConfig().sensors.rgb_size,
            "depth": SimConfig().sensors.depth_size,
            "segmentation": SimConfig().sensors.segmentation_size,
            "views": SimConfig().sensors.views,
            "mujoco": mujoco.__version__,
        },
    }

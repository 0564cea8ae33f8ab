import json
import math
import os
import subprocess
import sys
from dataclasses import replace

import numpy as np
import pytest

from tsnav.services.sim.config import SensorConfig, SimConfig
from tsnav.services.sim.render import rasteriser_threads
from tsnav.services.sim.world import World


def test_panorama_shapes_and_ranges(two_rooms):
    two_rooms.reset(2.0, 1.5, 0.0)
    p = two_rooms.panorama()
    assert p.rgb.shape == (12, 224, 224, 3) and p.rgb.dtype == np.uint8
    assert p.depth.shape == (12, 256, 256) and p.depth.dtype == np.float32
    assert p.objects.shape == p.rooms.shape == (12, 128, 128)
    assert p.depth.min() >= 0.0 and p.depth.max() <= 10.0
    assert 40 < p.rgb.mean() < 230  # lit, not black or blown out
    assert p.view_headings == pytest.approx((0.0 - np.arange(12) * math.pi / 6) % (2 * math.pi))


def test_depth_is_metric_along_the_optical_axis(two_rooms):
    # bedroom x 0..4: the shared wall's face is at x = 3.95; the door is at y 1.05..1.95
    two_rooms.reset(2.0, 0.6, 0.0)
    p = two_rooms.panorama(segmentation=False)
    centre = p.depth[0, 120:136, 120:136]
    assert np.median(centre) == pytest.approx(1.95, abs=0.02)
    # view 3 is 90 degrees clockwise: facing -y, the outer wall's inner face is at y = 0.1
    assert np.median(p.depth[3, 120:136, 120:136]) == pytest.approx(0.5, abs=0.02)
    # view 9 (anticlockwise 90): facing +y, wall at y = 2.9
    assert np.median(p.depth[9, 120:136, 120:136]) == pytest.approx(2.3, abs=0.02)


def test_segmentation_names_rooms_through_the_door(two_rooms):
    two_rooms.reset(2.0, 1.5, 0.0)  # looking east through the door into the kitchen
    p = two_rooms.panorama()
    centre_room = np.bincount(p.rooms[0, 60:68, 60:68].ravel() + 1).argmax() - 1
    assert two_rooms.house.rooms[centre_room].type == "kitchen"
    behind = np.bincount(p.rooms[6, 60:68, 60:68].ravel() + 1).argmax() - 1
    assert two_rooms.house.rooms[behind].type == "bedroom"
    assert (p.objects == -1).all()  # no furniture in this house


def test_segmentation_finds_a_known_object(world):
    house = world.house
    grid = world.grid
    for obj in house.objects:
        if obj.category not in ("refrigerator", "wardrobe", "bed", "sofa") or obj.z > 0:
            continue
        # stand 1.3 m in front of it, facing it
        fx, fy = -math.sin(obj.yaw), math.cos(obj.yaw)
        x, y = obj.x + fx * (obj.depth / 2 + 1.3), obj.y + fy * (obj.depth / 2 + 1.3)
        if not grid.is_navigable(np.array([x, y])):
            continue
        world.reset(x, y, math.atan2(-fy, -fx))
        p = world.panorama()
        window = p.objects[0, 72:110, 48:80]  # below the horizon: the camera is 1.25 m up
        ids, counts = np.unique(window, return_counts=True)
        assert ids[np.argmax(counts)] == obj.id, f"looking at {obj.name} saw {ids}"
        assert np.bincount(p.rooms[0, 72:110, 48:80].ravel() + 1).argmax() - 1 == obj.room
        return
    pytest.skip("no large object with a free approach in this house")


def test_sensor_sizes_are_configurable(two_rooms):
    sensors = SensorConfig(views=4, rgb_size=64, depth_size=80, segmentation_size=32)
    world = World(two_rooms.house, replace(SimConfig(), sensors=sensors))
    world.reset(2.0, 1.5, 0.0)
    p = world.panorama()
    assert p.rgb.shape == (4, 64, 64, 3) and p.depth.shape == (4, 80, 80) and p.rooms.shape == (4, 32, 32)
    world.close()


def test_merged_meshes_look_like_the_primitives(world):
    """Baking furniture into meshes must not change what the camera sees."""
    grid = world.grid
    x, y = grid.spec.centre_of(np.argwhere(grid.largest_component() & (grid.clearance > 0.5)))[0]
    world.reset(x, y, 0.3)
    merged = world.panorama(segmentation=False)
    plain = World(world.house, merge_meshes=False)
    plain.reset(x, y, 0.3)
    prims = plain.panorama(segmentation=False)
    plain.close()
    assert np.abs(merged.depth - prims.depth).mean() < 0.02
    assert np.abs(merged.rgb.astype(int) - prims.rgb.astype(int)).mean() < 12


def test_rasteriser_threads_follow_the_setting():
    assert rasteriser_threads(-1) == len(os.sched_getaffinity(0)) + 1
    assert rasteriser_threads(0) is None  # Mesa's own default
    assert rasteriser_threads(5) == 5
    with pytest.raises(ValueError, match="rasteriser_threads"):
        SensorConfig(rasteriser_threads=-2)


RENDER_AND_COUNT = """
import hashlib, json, os, sys
import numpy as np
from dataclasses import replace
from tsnav.services.sim.config import SensorConfig, SimConfig
from tsnav.services.sim.world import World
from tsnav.world.generator import generate_house
sensors = SensorConfig(views=2, rgb_size=64, depth_size=64, segmentation_size=32, rasteriser_threads=int(sys.argv[1]))
world = World(generate_house(4), replace(SimConfig(), sensors=sensors))
x, y = world.grid.spec.centre_of(np.argwhere(world.grid.largest_component()))[0]
world.reset(x, y, 0.0)
p = world.panorama(segmentation=False)
names = [open(f"/proc/self/task/{t}/comm").read().strip() for t in os.listdir("/proc/self/task")]
print(json.dumps({"renderer": world._renderer.gl_strings()["renderer"],
                  "threads": sum(n.startswith("llvmpipe") for n in names),
                  "pixels": hashlib.sha256(p.rgb.tobytes() + p.depth.tobytes()).hexdigest()}))
"""


def _render_in_a_fresh_process(setting: int, lp_num_threads: str | None = None) -> tuple[dict, str]:
    env = {k: v for k, v in os.environ.items() if k != "LP_NUM_THREADS"}
    if lp_num_threads is not None:
        env["LP_NUM_THREADS"] = lp_num_threads
    run = subprocess.run(
        [sys.executable, "-c", RENDER_AND_COUNT, str(setting)],
        env=env,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert run.returncode == 0, run.stderr
    return json.loads(run.stdout.splitlines()[-1]), run.stderr


def test_the_rasteriser_runs_the_threads_asked_for_and_draws_the_same_pixels():
    """The setting reaches Mesa's CPU rasteriser in a process that renders for the first time, the
    environment's LP_NUM_THREADS wins over it, and the thread count changes no pixel."""
    asked, stderr = _render_in_a_fresh_process(3)
    if not asked["renderer"].startswith("llvmpipe"):
        pytest.skip(f"rendered by {asked['renderer']}, not Mesa's CPU rasteriser")
    assert asked["threads"] == 3
    assert "Exception ignored" not in stderr  # the renderer left for exit frees its context quietly
    environment, _ = _render_in_a_fresh_process(3, lp_num_threads="2")
    assert environment["threads"] == 2
    default, _ = _render_in_a_fresh_process(0)
    # Mesa's own count: the CPUs this process may use, or those online, by its version
    assert default["threads"] in (len(os.sched_getaffinity(0)), os.cpu_count())
    assert asked["pixels"] == environment["pixels"] == default["pixels"]


def test_multisampling_is_the_setting_s_and_changes_only_edges(two_rooms):
    """sim.sensors.multisample reaches the compiled model, and the same pose drawn with and without
    antialiasing differs at edges only."""
    drawn = {}
    for samples in (0, 4):
        sensors = SensorConfig(views=4, rgb_size=96, depth_size=96, segmentation_size=32, multisample=samples)
        world = World(two_rooms.house, replace(SimConfig(), sensors=sensors))
        assert world.model.vis.quality.offsamples == samples
        world.reset(2.0, 1.5, 0.3)
        drawn[samples] = world.panorama(segmentation=False)
        world.close()
    rgb = np.abs(drawn[0].rgb.astype(int) - drawn[4].rgb.astype(int))
    depth = np.abs(drawn[0].depth - drawn[4].depth)
    assert rgb.any()  # the setting reached the renderer
    # a multisampled depth is one sample's, off the pixel centre: millimetres on a slanted floor
    assert rgb.mean() < 2.0 and np.median(depth) < 0.01 and depth.mean() < 0.05

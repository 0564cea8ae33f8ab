"""Panoramas at nav-graph nodes with their ground-truth waypoints, for training and for CWP's metrics.

Ground truth follows CWP: at a node, every graph neighbour 0.25 ≤ d < 3.25 m away is a waypoint.
A pose is a node position with a heading drawn from the seed; houses come from the benchmark splits'
seed ranges (tsnav.dataset.build.SPLIT_SPECS), so `train` samples never touch val_unseen houses.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterator
from dataclasses import dataclass

import numpy as np

from tsnav.services.perception.waypoints.base import (
    DISTANCE_BINS,
    DISTANCE_STEP,
    Waypoint,
    relative,
    to_world,
)
from tsnav.services.sim.navgraph import NavGraph
from tsnav.services.sim.world import World
from tsnav.training.common import panoramas_at_nodes


@dataclass
class Sample:
    house: int
    node: int
    xy: np.ndarray
    heading: float  # world heading, anticlockwise from +x
    depth: np.ndarray  # (12, H, W) metres
    rgb: np.ndarray  # (12, h, w, 3) uint8
    gt: np.ndarray  # (K, 2): clockwise-relative heading, distance of each ground-truth waypoint
    world: World
    graph: NavGraph


def ground_truth(graph: NavGraph, node: int, heading: float) -> np.ndarray:
    """CWP's ground truth: (K, 2) relative heading and distance of each neighbour 0.25 ≤ d < 3.25 m away."""
    nbrs = graph.neighbours(node)
    rel, dist = relative(graph.nodes[node], heading, graph.nodes[nbrs])
    keep = (dist >= DISTANCE_STEP) & (dist < (DISTANCE_BINS + 1) * DISTANCE_STEP)
    return np.stack([rel[keep], dist[keep]], axis=1) if keep.any() else np.zeros((0, 2))


def free_steps(world: World, xy: np.ndarray, heading_world: float, steps: int = DISTANCE_BINS) -> int:
    """How many 0.25 m steps along a world heading stay on the navigable floor in straight sight."""
    grid = world.grid
    direction = np.array([math.cos(heading_world), math.sin(heading_world)])
    for k in range(1, steps + 1):
        if not grid.line_of_sight(xy, xy + direction * k * DISTANCE_STEP):
            return k - 1
    return steps


def is_open(world: World, xy: np.ndarray, heading: float, waypoint: Waypoint) -> bool:
    """CWP's %Open: the waypoint lands on navigable floor the agent can walk to in a straight line."""
    target = to_world(xy, heading, waypoint.heading, waypoint.distance)
    return bool(world.grid.is_navigable(target) and world.grid.line_of_sight(xy, target))


def iter_samples(
    houses: tuple[int, ...],
    per_house: int,
    seed: int = 0,
    segmentation: bool = False,
    progress: Callable[[int, int], None] = lambda done, total: None,
) -> Iterator[Sample]:
    """Up to `per_house` panoramas per house at distinct graph nodes, deterministic from `seed`."""
    for shot in panoramas_at_nodes(houses, per_house, lambda h: [seed, h], segmentation, progress=progress):
        pano = shot.panorama
        gt = ground_truth(shot.graph, shot.node, shot.heading)
        yield Sample(
            shot.house_id, shot.node, shot.xy, shot.heading, pano.depth, pano.rgb, gt, shot.world, shot.graph
        )

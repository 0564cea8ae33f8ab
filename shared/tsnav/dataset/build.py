"""Deterministic generation of the benchmark splits from house seeds.

Splits use disjoint house seed ranges (val_seen reuses train houses with new start/goal pairs), so
"unseen" means houses no one trained or tuned on; `test` also uses phrasing families the other
splits never use. Everything follows from the seeds: rebuilding gives byte-identical files.
"""

from __future__ import annotations

import itertools
from collections.abc import Callable, Iterator
from dataclasses import dataclass, replace

import numpy as np

from tsnav.dataset.episodes import Episode
from tsnav.dataset.speaker import SEEN_FAMILIES, UNSEEN_FAMILIES, describe
from tsnav.services.sim.navgraph import NavGraph, build_navgraph
from tsnav.services.sim.world import World
from tsnav.world.generator import generate_house

PATH_SPACING = 0.25


@dataclass(frozen=True)
class SplitSpec:
    houses: tuple[int, ...]
    per_house: int
    style: str
    families: tuple[str, ...]
    distance: tuple[float, float]  # geodesic start-goal range, metres
    typical: float  # distances near this are preferred (R2R's mean is about 9.5 m)
    code: int  # keeps each split's random stream separate
    offset: int = 0  # skip this many episodes per house (val_seen after train in the same houses)


SPLIT_SPECS: dict[str, SplitSpec] = {
    "train": SplitSpec(tuple(range(1000, 1040)), 15, "r2r", SEEN_FAMILIES, (5.0, 20.0), 12.5, 1),
    "val_seen": SplitSpec(tuple(range(1000, 1020)), 5, "r2r", SEEN_FAMILIES, (5.0, 20.0), 12.5, 1, offset=15),
    "val_unseen": SplitSpec(tuple(range(2000, 2010)), 10, "r2r", SEEN_FAMILIES, (5.0, 20.0), 12.5, 2),
    "test": SplitSpec(tuple(range(3000, 3010)), 10, "r2r", UNSEEN_FAMILIES, (5.0, 20.0), 12.5, 3),
    "rxr_val_unseen": SplitSpec(tuple(range(2000, 2010)), 10, "rxr", SEEN_FAMILIES, (8.0, 25.0), 15.0, 4),
    # long instructions in train houses, to develop on without touching rxr_val_unseen
    "rxr_val_seen": SplitSpec(tuple(range(1000, 1020)), 3, "rxr", SEEN_FAMILIES, (8.0, 25.0), 15.0, 5),
    # houses no split and no model has seen, to develop on what unseen houses cost without touching
    # val_unseen (above all, learned perception's gap to the privileged describer)
    "dev_unseen": SplitSpec(tuple(range(6000, 6010)), 10, "r2r", SEEN_FAMILIES, (5.0, 20.0), 12.5, 6),
}


def densify(points: np.ndarray, spacing: float = PATH_SPACING) -> np.ndarray:
    """Points along a polyline about `spacing` apart, keeping every corner and both ends."""
    out = [points[0]]
    for a, b in itertools.pairwise(points):
        n = max(round(np.linalg.norm(b - a) / spacing), 1)
        out.extend(a + (b - a) * t for t in np.linspace(0, 1, n + 1)[1:])
    return np.array(out)


def _pairs(
    world: World, graph: NavGraph, spec: SplitSpec, rng: np.random.Generator
) -> Iterator[tuple[int, int, float]]:
    """Start/goal node pairs in random order, weighted towards the split's typical distance and
    towards leaving the start room, as R2R paths usually do."""
    grid = world.grid
    candidates, weights = [], []
    goals = [i for i in range(len(graph.nodes)) if graph.doorway[i] < 0]
    for g in goals:
        field = grid.field(graph.nodes[g])
        d = field.distance(graph.nodes)
        for s in np.flatnonzero((d >= spec.distance[0]) & (d <= spec.distance[1])):
            candidates.append((int(s), g, float(d[s])))
            w = np.exp(-0.5 * ((d[s] - spec.typical) / 3.0) ** 2)
            weights.append(w * (3.0 if graph.rooms[s] != graph.rooms[g] else 1.0))
    if not candidates:
        return
    p = np.array(weights) / np.sum(weights)
    order = rng.choice(len(candidates), size=len(candidates), replace=False, p=p)
    for k in order:
        yield candidates[k]


def house_episodes(seed: int, split: str, spec: SplitSpec, count: int) -> list[Episode]:
    """Up to `count` episodes in one house (ids are given by build_split); the first k of a larger
    count are the same k episodes, so topping a split up never changes what is already there."""
    house = generate_house(seed)
    world = World(house, drawn=False)  # the grid is all it reads: its collision boxes, nothing drawn
    graph = build_navgraph(house, world.grid, np.random.default_rng([seed, 17]))
    rng = np.random.default_rng([spec.code, seed])
    episodes: list[Episode] = []
    used: set[tuple[int, int]] = set()
    skipped = 0
    for s, g, geo in _pairs(world, graph, spec, rng):
        if (s, g) in used or (g, s) in used:
            continue
        used.add((s, g))
        if skipped < spec.offset:
            skipped += 1
            continue
        route = graph.shortest_route(s, g)
        path = densify(graph.nodes[route])
        heading = float(rng.uniform(0, 2 * np.pi))
        instr = describe(house, path, heading, rng, style=spec.style, families=spec.families)
        episodes.append(
            Episode(
                episode_id="",
                split=split,
                scene=seed,
                start_position=(float(path[0][0]), float(path[0][1])),
                start_heading=round(heading, 5),
                goal_position=(float(path[-1][0]), float(path[-1][1])),
                geodesic_distance=round(geo, 3),
                reference_path=tuple((float(x), float(y)) for x, y in path),
                instruction=instr.text,
                style=instr.style,
                family=instr.family,
                route=tuple(route),
            )
        )
        if len(episodes) == count:
            break
    world.close()
    return episodes


def build_split(split: str, progress: Callable[[int, int], None] = lambda done, total: None) -> list[Episode]:
    """All episodes of a split, numbered in house order. A house too small for its quota is made up
    for by one more episode from each of the following houses that can give one."""
    spec = SPLIT_SPECS[split]
    per_house: dict[int, list[Episode]] = {}
    for k, seed in enumerate(spec.houses):
        per_house[seed] = house_episodes(seed, split, spec, spec.per_house)
        progress(k + 1, len(spec.houses))
    short = spec.per_house * len(spec.houses) - sum(len(v) for v in per_house.values())
    for seed in spec.houses:
        if short <= 0:
            break
        if len(per_house[seed]) == spec.per_house:
            more = house_episodes(seed, split, spec, spec.per_house + 1)
            if len(more) > spec.per_house:
                per_house[seed] = more
                short -= 1
    ordered = [e for seed in spec.houses for e in per_house[seed]]
    return [replace(e, episode_id=f"{split}_{i:04d}") for i, e in enumerate(ordered)]

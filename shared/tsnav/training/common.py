"""What the three trainers share: the houses they fit and hold out, the render cache, the epoch loop,
float16 rounding."""

from __future__ import annotations

import math
import os
import time
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import nn

from tsnav.dataset.build import SPLIT_SPECS

TRAIN_SPLIT_HOUSES: tuple[int, ...] = tuple(SPLIT_SPECS["train"].houses)
# the train split's last 4 houses (1036-1039) are never fitted: checkpoints and thresholds are chosen
# on them; no evaluation split's house is ever rendered for training
FIT_HOUSES: tuple[int, ...] = TRAIN_SPLIT_HOUSES[:-4]
HELDOUT_HOUSES: tuple[int, ...] = TRAIN_SPLIT_HOUSES[-4:]


def cache_dir(name: str) -> Path:
    """Where a trainer keeps its rendered data: ``$TSNAV_CACHE_DIR/<name>`` (default ~/.cache/tsnav)."""
    return Path(os.environ.get("TSNAV_CACHE_DIR", Path.home() / ".cache" / "tsnav")) / name


def cached_arrays(
    path: Path, build: Callable[[], dict[str, np.ndarray]], use: bool = True, compress: bool = False
) -> dict[str, np.ndarray]:
    """The arrays in the .npz at `path` when `use` and it exists; else `build()`'s, written there
    atomically (through a temporary file) when `use`."""
    if use and path.exists():
        with np.load(path) as z:
            return {k: z[k] for k in z.files}
    out = build()
    if use:
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_suffix(".tmp.npz")
        (np.savez_compressed if compress else np.savez)(tmp, **out)
        tmp.replace(path)
    return out


@dataclass
class Shot:
    """One training panorama: where it was taken (a nav-graph node, a heading drawn from `rng`), what
    the sim rendered, and the house's world and graph, for labels that need them."""

    house_id: int
    house: Any  # tsnav.world.house.House
    node: int
    xy: np.ndarray
    heading: float  # world heading, anticlockwise from +x
    panorama: Any  # tsnav.services.sim.world.Panorama
    world: Any  # tsnav.services.sim.world.World
    graph: Any  # tsnav.services.sim.navgraph.NavGraph
    rng: np.random.Generator  # the house's generator, for draws a trainer makes per panorama


def panoramas_at_nodes(
    houses: Sequence[int],
    per_house: int,
    seed_of: Callable[[int], list[int]],
    segmentation: bool = False,
    skip_unfit: bool = False,
    progress: Callable[[int, int], None] = lambda done, total: None,
) -> Iterator[Shot]:
    """`per_house` panoramas per house at nav-graph nodes in an order drawn from
    `np.random.default_rng(seed_of(house))`, each with a heading drawn from it too. With `skip_unfit`, a
    node the agent's body does not fit at is passed over for the next one; else its PoseError stops."""
    from tsnav.services.sim.navgraph import build_navgraph
    from tsnav.services.sim.world import PoseError, World
    from tsnav.world.generator import generate_house

    for k, h in enumerate(houses):
        house = generate_house(h)
        world = World(house)
        try:
            graph = build_navgraph(house, world.grid, np.random.default_rng([h, 17]))
            rng = np.random.default_rng(seed_of(h))
            made = 0
            for n in rng.permutation(len(graph.nodes)):
                if made == per_house:
                    break
                xy = graph.nodes[n]
                heading = float(rng.uniform(0, 2 * math.pi))
                try:
                    world.reset(float(xy[0]), float(xy[1]), heading)
                except PoseError:
                    if not skip_unfit:
                        raise
                    continue
                made += 1
                pano = world.panorama(segmentation=segmentation)
                yield Shot(h, house, int(n), xy, heading, pano, world, graph, rng)
        finally:
            world.close()
        progress(k + 1, len(houses))


EpochDone = Callable[[int, float, float], None]  # (epoch from 0, mean loss, seconds)


def train_epochs(
    model: nn.Module,
    n: int,
    batch_loss: Callable[[torch.Tensor], torch.Tensor],
    *,
    epochs: int,
    batch: int,
    lr: float,
    rng: np.random.Generator,
    weight_decay: float = 1e-4,
    warmup: float = 0.15,
    epoch_done: EpochDone = lambda epoch, loss, seconds: None,
) -> None:
    """AdamW with a one-cycle schedule over `epochs` shuffled passes of `n` examples: `batch_loss`
    gets each batch's indices and returns its loss. The model is left in eval mode."""
    opt = torch.optim.AdamW(model.parameters(), lr=lr, weight_decay=weight_decay)
    steps = max(epochs * math.ceil(n / batch), 1)
    sched = torch.optim.lr_scheduler.OneCycleLR(opt, max_lr=lr, total_steps=steps, pct_start=warmup)
    for epoch in range(epochs):
        model.train()
        order = torch.from_numpy(rng.permutation(n))
        total, t0 = 0.0, time.perf_counter()
        for s in range(0, n, batch):
            idx = order[s : s + batch]
            loss = batch_loss(idx)
            opt.zero_grad(set_to_none=True)
            loss.backward()
            opt.step()
            sched.step()
            total += float(loss.detach()) * len(idx)
        epoch_done(epoch, total / max(n, 1), time.perf_counter() - t0)
    model.eval()


def round_to_float16(model: nn.Module) -> None:
    """Round the weights in place to what the float16 file stores, so metrics are those of the shipped model."""
    with torch.no_grad():
        for t in model.state_dict().values():
            if t.is_floating_point():
                t.copy_(t.half().float())

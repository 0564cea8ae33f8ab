"""What the three trainers share: the houses they fit and hold out, the render cache, the epoch loop,
float16 rounding."""

from __future__ import annotations

import math
import os
import time
from collections.abc import Callable
from pathlib import Path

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

"""The segmenter's second look: each object group it finds is named again from the group as a whole.

The per-pixel model sees a 64x64 view, and it names one piece of furniture by a look-alike's class
(a sideboard read as a sofa, a dresser and an armchair at once) or a wall as something tall; those
phantoms near the agent end episodes early (docs/RESULTS.md). A group's pixels together say more than
any one of them: its mean probability over every class, how many pixels it has, how far off it is,
how high it reaches and how wide and deep it is in metres, its colour and room. A small network over
those features, fitted on the groups the shipped segmenter finds in generated houses that no split
uses and no segmenter weights were fitted on, names the group again: a category, or room structure or
nothing (the group is then dropped). It sees only what the segmenter made of the pixels.

Fitting it is tsnav.training.group_reader's (`tsnav train groups`).
"""

from __future__ import annotations

import hashlib
import math
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import torch
from torch import nn

from tsnav.services.perception.checkpoints import read_checkpoint, restore

if TYPE_CHECKING:
    from tsnav.services.perception.segmenter import PanoramaMaps

READER_FILE = "groups.pt"
READER_CARD_FILE = "groups_card.json"
READER_README_FILE = "groups.md"
FORMAT_VERSION = 1
GEOMETRY = 12  # log pixels, median distance, height / across / along percentiles, same-room probability
HIDDEN = 128


def feature_count(classes: int, rooms: int, colours: int) -> int:
    """The length of group_features' vector for a model with these heads."""
    return 2 * classes + GEOMETRY + rooms + colours


def group_features(maps: PanoramaMaps, pixels: np.ndarray) -> np.ndarray:
    """One group's features from the flat indices of its pixels in the (V, S, S) maps: mean class
    probabilities and their logs, then its size and extent in metres (5th, 50th and 95th percentiles of
    height, of the offset across and of the distance along its mean bearing), its mean same-room,
    room-type and colour probabilities."""
    if maps.probs is None:
        raise ValueError("the group reader needs the segmenter's class probabilities (segment with probs)")
    view, row, col = np.unravel_index(pixels, maps.cls.shape)
    probs = maps.probs[view, row, col].astype(np.float32, copy=False).mean(0)
    az = maps.azimuth[view, row, col].astype(np.float64)
    dist = maps.dist[view, row, col].astype(np.float64)
    height = maps.height[view, row, col]
    bearing = float(np.angle(np.mean(np.exp(1j * az))))
    across, along = dist * np.sin(az - bearing), dist * np.cos(az - bearing)
    room = maps.room[view, :, row, col].astype(np.float32)  # (pixels, R): no copy of the whole map
    colour = maps.colour[view, :, row, col].astype(np.float32)
    spread = np.percentile(np.stack([height, across, along]), [5, 50, 95], axis=1).T.ravel()
    geometry = [
        [math.log(len(pixels)), float(np.median(dist))],
        spread,
        [float(maps.same[view, row, col].astype(np.float32).mean())],
    ]
    return np.concatenate([probs, np.log(probs + 1e-4), *geometry, room.mean(0), colour.mean(0)]).astype(
        np.float32
    )


class GroupNet(nn.Module):
    """Standardised features -> class logits: two hidden layers."""

    def __init__(self, features: int, classes: int, hidden: int = HIDDEN):
        super().__init__()
        self.register_buffer("mean", torch.zeros(features))
        self.register_buffer("scale", torch.ones(features))
        self.net = nn.Sequential(
            nn.Linear(features, hidden),
            nn.ReLU(),
            nn.Dropout(0.2),
            nn.Linear(hidden, hidden),
            nn.ReLU(),
            nn.Linear(hidden, classes),
        )

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.net((x - self.mean) / self.scale)


def file_digest(path: Path) -> str:
    """The SHA-256 of a weights file: a reader names the segmenter weights its features came from."""
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


class ReaderWeightsError(RuntimeError):
    """The group reader's weights are missing, unreadable, or fitted on other segmenter weights."""


class GroupReader:
    """Class probabilities for object groups, from the features of each."""

    def __init__(self, path: str | Path, segmenter_weights: str | Path):
        self.path = Path(path)
        ckpt = read_checkpoint(
            self.path,
            FORMAT_VERSION,
            ReaderWeightsError,
            "segmenter group reader",
            "`tsnav train groups` (or set perception.segmenter_groups=false)",
        )
        if ckpt["segmenter_sha256"] != file_digest(Path(segmenter_weights)):
            raise ReaderWeightsError(
                f"the group reader at {self.path} was fitted on other segmenter weights than "
                f"{segmenter_weights}; refit it with `tsnav train groups` or set perception.segmenter_groups=false"
            )
        self.classes: tuple[str, ...] = tuple(ckpt["classes"])
        self.model = restore(GroupNet(int(ckpt["features"]), len(self.classes)), ckpt)

    @torch.no_grad()
    def __call__(self, features: np.ndarray) -> np.ndarray:
        """(N, F) features -> (N, C) class probabilities."""
        if len(features) == 0:
            return np.zeros((0, len(self.classes)), np.float32)
        logits = self.model(torch.from_numpy(np.asarray(features, np.float32)))
        return torch.softmax(logits, -1).numpy()

"""The `tagger` describer: a small multi-label CNN that tags a candidate's view from its RGB alone.

The `semantic` describer reads the simulator's segmentation, so its labels are never wrong. This one
replaces them with what a model trained on our renders sees, so perception makes real mistakes.

Model: 5 conv layers (batch norm, ReLU, 4 of them stride 2), global average pooling and two linear
heads: sigmoid multi-label object tags over a fixed vocabulary (the catalogue categories with at least
MIN_VIEWS positive views in the fitting houses) and softmax over ROOM_TYPES. Loss BCE + CE, AdamW,
horizontal flips (tsnav.training.tagger fits it). Weights ship as a float16 state_dict in tagger_weights/tagger.pt with card.json.
"""

from __future__ import annotations

from collections.abc import Sequence
from importlib import resources
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import torch
from torch import nn

from tsnav.kernel.descriptions import article, heading_word
from tsnav.services.perception.checkpoints import read_checkpoint, restore
from tsnav.world.catalogue import CATALOGUE
from tsnav.world.house import ROOM_TYPES

WEIGHTS_FILE = "tagger.pt"
CARD_FILE = "card.json"
FORMAT_VERSION = 1
MAX_TAGS = 3  # in the text (the semantic describer lists up to describe.MAX_OBJECTS)
CATEGORIES: tuple[str, ...] = tuple(sorted(CATALOGUE))
DEFAULT_CONFIG: dict[str, Any] = {"input_size": 64, "channels": (32, 48, 64, 96, 128)}


class TaggerWeightsError(RuntimeError):
    """The tagger's weights file is missing or unreadable."""


def default_weights_path() -> Path:
    """The shipped weights file in the package's tagger_weights/ folder."""
    return Path(str(resources.files("tsnav.services.perception") / "tagger_weights" / WEIGHTS_FILE))


def downsample(rgb: np.ndarray, size: int) -> np.ndarray:
    """The view resized to size x size by area averaging (just made contiguous when already that size)."""
    if rgb.shape[0] == size and rgb.shape[1] == size:
        return np.ascontiguousarray(rgb)
    return cv2.resize(rgb, (size, size), interpolation=cv2.INTER_AREA)


class TaggerNet(nn.Module):
    def __init__(
        self, n_tags: int, n_rooms: int = len(ROOM_TYPES), channels: Sequence[int] = (32, 48, 64, 96, 128)
    ):
        super().__init__()
        layers: list[nn.Module] = []
        c_in = 3
        for k, c in enumerate(channels):
            stride = 1 if k == 1 else 2  # the second layer keeps the resolution
            layers += [nn.Conv2d(c_in, c, 3, stride, 1, bias=False), nn.BatchNorm2d(c), nn.ReLU(inplace=True)]
            c_in = c
        self.features = nn.Sequential(*layers)
        self.tags = nn.Linear(c_in, n_tags)
        self.room = nn.Linear(c_in, n_rooms)
        self.register_buffer("mean", torch.tensor([0.5, 0.5, 0.5]).view(1, 3, 1, 1))

    def forward(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """x: (B, 3, S, S) float in [0, 1] -> (tag logits (B, T), room logits (B, R))."""
        h = self.features(x - self.mean).mean(dim=(2, 3))
        return self.tags(h), self.room(h)


def to_tensor(rgb: np.ndarray) -> torch.Tensor:
    """(N, S, S, 3) or (S, S, 3) uint8 -> (N, 3, S, S) float in [0, 1]."""
    t = torch.from_numpy(np.ascontiguousarray(rgb))
    if t.ndim == 3:
        t = t[None]
    return t.permute(0, 3, 1, 2).float().div_(255.0)


@torch.no_grad()
def predict(model: TaggerNet, rgb: np.ndarray, batch: int = 256) -> tuple[np.ndarray, np.ndarray]:
    """(tag probabilities (N, T), room probabilities (N, R))."""
    model.eval()
    tp, rp = [], []
    for s in range(0, len(rgb), batch):
        lt, lr_ = model(to_tensor(rgb[s : s + batch]))
        tp.append(torch.sigmoid(lt).numpy())
        rp.append(torch.softmax(lr_, 1).numpy())
    return np.concatenate(tp), np.concatenate(rp)


def load_weights(path: Path) -> tuple[TaggerNet, dict]:
    """The model and checkpoint from `path`; TaggerWeightsError when missing, unreadable or stale."""
    ckpt = read_checkpoint(
        path,
        FORMAT_VERSION,
        TaggerWeightsError,
        "tagger",
        "`python -m tsnav.training.tagger --train`",
    )
    model = TaggerNet(len(ckpt["vocabulary"]), len(ckpt["rooms"]), ckpt["config"]["channels"])
    return restore(model, ckpt), ckpt


class Tagger:
    """Tags one view: the vocabulary's categories above the tuned threshold, and the room type it shows."""

    def __init__(self, weights: str | Path | None = None, threads: int | None = None):
        if threads is not None:
            torch.set_num_threads(max(int(threads), 1))
        self.weights = Path(weights) if weights is not None else default_weights_path()
        self.model, ckpt = load_weights(self.weights)
        self.vocabulary: list[str] = list(ckpt["vocabulary"])
        self.rooms: list[str] = list(ckpt["rooms"])
        self.threshold = float(ckpt["threshold"])
        self.input_size = int(ckpt["config"]["input_size"])

    @torch.no_grad()
    def probabilities(self, view_rgb: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(tag probabilities (T,), room-type probabilities (R,)) of one uint8 (H, W, 3) view."""
        if view_rgb.dtype != np.uint8 or view_rgb.ndim != 3 or view_rgb.shape[2] != 3:
            raise ValueError(f"a view must be uint8 (H, W, 3), got {view_rgb.dtype} {view_rgb.shape}")
        lt, lr_ = self.model(to_tensor(downsample(view_rgb, self.input_size)))
        return torch.sigmoid(lt)[0].numpy(), torch.softmax(lr_, 1)[0].numpy()

    def tags(self, view_rgb: np.ndarray) -> tuple[list[tuple[str, float]], str, float]:
        """([(category, probability)] above the threshold, most probable first; room type; its probability)."""
        tp, rp = self.probabilities(view_rgb)
        order = np.argsort(-tp)
        found = [(self.vocabulary[j], float(tp[j])) for j in order if tp[j] >= self.threshold]
        r = int(rp.argmax())
        return found, self.rooms[r], float(rp[r])


def describe_with_tags(
    tagger: Tagger, heading: float, distance: float, view_rgb: np.ndarray
) -> tuple[str, list[tuple[str, float]], str, None]:
    """(text, tags, the room type the view shows, leads_to) from the candidate's view alone.

    Like the semantic describer's text, e.g. "1.8 m slightly left towards a kitchen; a refrigerator, a
    stove", but without colours, per-object bearings or distances: the tagger sees only the RGB view and
    predicts category tags and one room type, with no depth and no object instances, so any such detail
    would be made up. It cannot tell the agent's room from one seen through a doorway either, so the
    room is the room type the view mostly shows and leads_to is always None.
    """
    found, room, _ = tagger.tags(view_rgb)
    room_words = room.replace("_", " ")
    head = f"{distance:.1f} m {heading_word(heading)} towards {article(room_words)} {room_words}"
    names = [c.replace("_", " ") for c, _ in found[:MAX_TAGS]]
    text = head + ("; " + ", ".join(f"{article(n)} {n}" for n in names) if names else "")
    return text, found, room, None

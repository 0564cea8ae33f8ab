"""The learned waypoint predictor: a small CWP-style model (Hong et al., CVPR 2022) sized for 2 CPU cores.

Architecture (see weights/card.json for the shipped configuration):

- Each of the 12 depth views is block-pooled from the render size (256) to `input_size` (64) into two
  channels, the mean and the minimum of each block, in metres divided by the fixed DEPTH_SCALE (10 m, the
  sensor's range) -- metric scale is kept, never per-image min-max.
- A small CNN (4 strided conv layers with batch norm) encodes each view; a linear layer projects it to a
  `d_model`-wide token. An optional RGB CNN (off by default) adds its own projected token.
- A 2-layer pre-norm transformer encoder over the 12 view tokens, without positional embeddings, where each
  view attends only to itself and its two circular neighbours (an attention mask).
- A per-view head gives 10 angle bins x 12 distance bins. View v looks v * 30 deg clockwise of straight
  ahead, so its 10 slots are angle bins v*10-5 .. v*10+4; the (12*10, 12) map is rolled by -5 so that
  angle bin 0 is straight ahead and bins increase clockwise (base.py's convention).
- Inference: softmax (or sigmoid) over the 1,440 cells, then greedy non-maximum suppression with a box of
  +-7 angle bins (wrapping around 0/360 deg) and +-5 distance bins, keeping at most 5 cells above a
  threshold that was tuned on held-out *train* houses and is stored with the weights.
"""

from __future__ import annotations

import json
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import nn
from torch.nn import functional as F

from tsnav.services.perception.waypoints.base import (
    ANGLE_BINS,
    DISTANCE_BINS,
    DISTANCE_STEP,
    MAX_WAYPOINTS,
    PanoramaMismatch,
    Waypoint,
    WaypointPredictor,
    bin_heading,
)

VIEWS = 12
BINS_PER_VIEW = ANGLE_BINS // VIEWS  # 10
HALF_VIEW = BINS_PER_VIEW // 2  # view v covers bins v*10-5 .. v*10+4
DEPTH_SCALE = 10.0  # metres; the depth sensor's range, a fixed normaliser
NMS_BOX = (7, 5)  # +- angle bins, +- distance bins
WEIGHTS_FILE = "cwp_small.pt"
FORMAT_VERSION = 1

DEFAULT_CONFIG: dict[str, Any] = {
    "render_size": 256,  # the depth views' size the weights expect
    "input_size": 64,  # after block pooling
    "rgb_size": 224,
    "rgb_input_size": 56,
    "use_rgb": False,
    "d_model": 128,
    "heads": 4,
    "layers": 2,
    "ff": 256,
    "channels": (32, 64, 64, 64),
    "dropout": 0.1,
}


class WeightsError(RuntimeError):
    """The learned predictor's weights file is missing, unreadable or for another input size."""


def default_weights_path() -> Path:
    """The shipped checkpoint in the package's weights/ folder."""
    return Path(str(resources.files("tsnav.services.perception.waypoints") / "weights" / WEIGHTS_FILE))


def neighbour_mask(views: int = VIEWS) -> torch.Tensor:
    """(views, views) bool mask for nn.MultiheadAttention: True where attention is NOT allowed.

    Each view attends to itself and its circular neighbours (view 0 sees 11, 0 and 1).
    """
    i = torch.arange(views)
    diff = (i[:, None] - i[None, :]) % views
    allowed = (diff == 0) | (diff == 1) | (diff == views - 1)
    return ~allowed


def views_to_heatmap(per_view: torch.Tensor) -> torch.Tensor:
    """(B, 12, 10, 12) per-view slots -> (B, 120, 12) heatmap, angle bin 0 straight ahead, clockwise.

    Slot j of view v is angle bin v*10 + j - 5, so heatmap[b] = flat[(b + 5) % 120].
    """
    b = per_view.shape[0]
    flat = per_view.reshape(b, VIEWS * BINS_PER_VIEW, DISTANCE_BINS)
    return torch.roll(flat, shifts=-HALF_VIEW, dims=1)


def heatmap_to_views(heat: torch.Tensor) -> torch.Tensor:
    """The inverse of views_to_heatmap."""
    b = heat.shape[0]
    return torch.roll(heat, shifts=HALF_VIEW, dims=1).reshape(b, VIEWS, BINS_PER_VIEW, DISTANCE_BINS)


def _block(x: np.ndarray, size: int) -> tuple[int, int]:
    """The (height, width) of the blocks that pool a (V, H, W, ...) panorama to size x size views."""
    h, w = x.shape[1:3]
    if h % size or w % size:
        raise ValueError(f"a {h}x{w} view cannot be block-pooled to {size}x{size}")
    return h // size, w // size


def _pool(x: np.ndarray, size: int, reduce) -> np.ndarray:
    fh, fw = _block(x, size)
    return reduce(x.reshape(x.shape[0], size, fh, size, fw, *x.shape[3:]), axis=(2, 4))


def _block_min(x: np.ndarray, size: int) -> np.ndarray:
    """(V, H, W) -> (V, size, size) block minima, as _pool(x, size, np.min) gives them exactly: numpy's
    reduction over two strided axes took 8 ms a panorama here, torch's pooling of the negation 0.8."""
    block = _block(x, size)
    with torch.inference_mode():
        return (-F.max_pool2d(torch.from_numpy(-x), block)).numpy()


def _block_mean(x: np.ndarray, size: int) -> np.ndarray:
    """(V, H, W) float32 -> (V, size, size) block means, bit for bit as _pool(x, size, np.mean) gives
    them, in a fifth of the time: numpy adds each block row's fewer than 8 values in turn, then the
    rows in turn, and divides; wider blocks (where numpy sums pairwise) are left to numpy."""
    fh, fw = _block(x, size)
    if fw >= 8 or x.dtype != np.float32:
        return _pool(x, size, np.mean)
    blocks = x.reshape(x.shape[0], size, fh, size, fw)
    total = None
    for r in range(fh):
        row = blocks[:, :, r, :, 0].copy()
        for c in range(1, fw):
            row += blocks[:, :, r, :, c]
        total = row if total is None else np.add(total, row, out=total)
    return total / (fh * fw)


def preprocess_depth(depth: np.ndarray, input_size: int) -> np.ndarray:
    """(12, H, W) metres -> (12, 2, s, s) float32: block mean and block min, divided by DEPTH_SCALE."""
    d = np.clip(np.asarray(depth, dtype=np.float32), 0.0, DEPTH_SCALE)
    mean = _block_mean(d, input_size)
    low = _block_min(d, input_size)
    return (np.stack([mean, low], axis=1) / DEPTH_SCALE).astype(np.float32)


def preprocess_rgb(rgb: np.ndarray, input_size: int) -> np.ndarray:
    """(12, h, w, 3) uint8 -> (12, 3, s, s) float32 in [0, 1]."""
    x = _pool(np.asarray(rgb, dtype=np.float32), input_size, np.mean) / 255.0
    return np.ascontiguousarray(x.transpose(0, 3, 1, 2))


def _cnn(cin: int, channels, size: int) -> tuple[nn.Sequential, int]:
    layers: list[nn.Module] = []
    c = cin
    for k, out in enumerate(channels):
        kernel = 5 if k == 0 else 3
        layers += [nn.Conv2d(c, out, kernel, stride=2, padding=kernel // 2, bias=False), nn.BatchNorm2d(out)]
        layers.append(nn.ReLU(inplace=True))
        c = out
        size = (size + 1) // 2
    layers.append(nn.Flatten())
    return nn.Sequential(*layers), c * size * size


class CWPSmall(nn.Module):
    """Depth (and optionally RGB) panorama -> (B, 120, 12) logits."""

    def __init__(self, config: dict[str, Any] | None = None):
        super().__init__()
        cfg = {**DEFAULT_CONFIG, **(config or {})}
        self.config = cfg
        d = cfg["d_model"]
        self.depth_cnn, flat = _cnn(2, cfg["channels"], cfg["input_size"])
        self.depth_proj = nn.Sequential(nn.Linear(flat, d), nn.LayerNorm(d))
        if cfg["use_rgb"]:
            rgb_channels = tuple(max(c // 2, 8) for c in cfg["channels"])
            self.rgb_cnn, rflat = _cnn(3, rgb_channels, cfg["rgb_input_size"])
            self.rgb_proj = nn.Sequential(nn.Linear(rflat, d), nn.LayerNorm(d))
        layer = nn.TransformerEncoderLayer(
            d, cfg["heads"], cfg["ff"], cfg["dropout"], batch_first=True, norm_first=True
        )
        self.encoder = nn.TransformerEncoder(layer, cfg["layers"], enable_nested_tensor=False)
        self.norm = nn.LayerNorm(d)
        self.head = nn.Sequential(
            nn.Linear(d, d), nn.ReLU(inplace=True), nn.Linear(d, BINS_PER_VIEW * DISTANCE_BINS)
        )
        self.register_buffer("mask", neighbour_mask(), persistent=False)

    def forward(self, depth: torch.Tensor, rgb: torch.Tensor | None = None) -> torch.Tensor:
        """depth: (B, 12, 2, s, s) preprocessed; rgb: (B, 12, 3, r, r) or None."""
        b = depth.shape[0]
        tok = self.depth_proj(self.depth_cnn(depth.flatten(0, 1)))
        if self.config["use_rgb"]:
            if rgb is None:
                raise ValueError("this model was trained with RGB; pass rgb")
            tok = tok + self.rgb_proj(self.rgb_cnn(rgb.flatten(0, 1)))
        tok = tok.view(b, VIEWS, -1)
        tok = self.norm(self.encoder(tok, mask=self.mask))
        per_view = self.head(tok).view(b, VIEWS, BINS_PER_VIEW, DISTANCE_BINS)
        return views_to_heatmap(per_view)


def activate(logits: np.ndarray | torch.Tensor, activation: str) -> np.ndarray:
    """(…, 120, 12) logits -> scores: softmax over the 1,440 cells, or an element-wise sigmoid."""
    t = torch.as_tensor(logits, dtype=torch.float32)
    if activation == "softmax":
        out = torch.softmax(t.flatten(-2), dim=-1).view_as(t)
    elif activation == "sigmoid":
        out = torch.sigmoid(t)
    else:
        raise ValueError(f"unknown activation {activation!r}")
    return out.numpy()


def nms(
    scores: np.ndarray, threshold: float, max_keep: int = MAX_WAYPOINTS, box: tuple[int, int] = NMS_BOX
) -> list[tuple[int, int, float]]:
    """Greedy NMS on a (120, 12) map: (angle bin, distance bin, score), best first.

    A kept cell suppresses every cell within +-box[0] angle bins (circularly, so across 0/360 deg) and
    +-box[1] distance bins; at most `max_keep` cells at or above `threshold` are kept.
    """
    s = np.array(scores, dtype=np.float64, copy=True)
    na, nd = s.shape
    out: list[tuple[int, int, float]] = []
    while len(out) < max_keep:
        idx = int(np.argmax(s))
        a, d = divmod(idx, nd)
        best = s[a, d]
        if not np.isfinite(best) or best < threshold:
            break
        out.append((a, d, float(best)))
        rows = np.arange(a - box[0], a + box[0] + 1) % na
        s[rows, max(d - box[1], 0) : d + box[1] + 1] = -np.inf
    return out


def decode(scores: np.ndarray, threshold: float, max_keep: int = MAX_WAYPOINTS) -> list[Waypoint]:
    """Waypoints at the cells NMS keeps in a (120, 12) score map, best first."""
    return [
        Waypoint(bin_heading(a), (d + 1) * DISTANCE_STEP, score)
        for a, d, score in nms(scores, threshold, max_keep)
    ]


def save_checkpoint(
    path: Path, model: CWPSmall, threshold: float, activation: str, extra: dict | None = None
) -> None:
    """Writes the model in float16 with its config, tuned threshold, activation and `extra` (plain JSON)."""
    state = {k: (v.half() if v.is_floating_point() else v) for k, v in model.state_dict().items()}
    torch.save(
        {
            "format": FORMAT_VERSION,
            "config": {k: list(v) if isinstance(v, tuple) else v for k, v in model.config.items()},
            "state_dict": state,
            "threshold": float(threshold),
            "activation": activation,
            "extra": json.loads(json.dumps(extra or {}, default=str)),  # plain types: weights_only loads
        },
        path,
    )


def load_checkpoint(path: Path | str) -> tuple[CWPSmall, dict]:
    """The model (float32, eval mode) and checkpoint; WeightsError when missing, unreadable or stale."""
    path = Path(path)
    if not path.is_file():
        raise WeightsError(
            f"learned waypoint weights not found at {path}; train them with `tsnav train waypoints` "
            "(tsnav.training.waypoints.train) or pass weights=PATH"
        )
    try:
        ckpt = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as e:  # a truncated or foreign file
        raise WeightsError(f"cannot read learned waypoint weights {path}: {e}") from e
    if not isinstance(ckpt, dict) or ckpt.get("format") != FORMAT_VERSION:
        raise WeightsError(f"{path} is not a tsnav CWP checkpoint (format {FORMAT_VERSION})")
    cfg = dict(ckpt["config"])
    cfg["channels"] = tuple(cfg["channels"])
    model = CWPSmall(cfg)
    model.load_state_dict(
        {k: v.float() if v.is_floating_point() else v for k, v in ckpt["state_dict"].items()}
    )
    model.eval()
    return model, ckpt


class LearnedPredictor(WaypointPredictor):
    """CWP-style learned waypoints from the depth panorama (see the module docstring)."""

    name = "learned"

    def __init__(
        self,
        weights: str | Path | None = None,
        threads: int = 2,
        threshold: float | None = None,
        input_size: int | None = None,
    ):
        """weights: a checkpoint (default: the package's weights/cwp_small.pt); threads: torch CPU threads;
        threshold: overrides the tuned one; input_size: if given, must match what the weights were trained on.
        """
        torch.set_num_threads(max(int(threads), 1))
        self.weights = Path(weights) if weights is not None else default_weights_path()
        self.model, ckpt = load_checkpoint(self.weights)
        self.config = self.model.config
        if input_size is not None and input_size != self.config["input_size"]:
            raise WeightsError(
                f"{self.weights} was trained for {self.config['input_size']}px depth input, not {input_size}px"
            )
        self.threshold = float(ckpt["threshold"] if threshold is None else threshold)
        self.activation = ckpt["activation"]
        self.card = ckpt.get("extra", {})

    def _check(self, depth: np.ndarray) -> None:
        size = self.config["render_size"]
        if depth.ndim != 3 or depth.shape[0] != VIEWS or depth.shape[1:] != (size, size):
            raise PanoramaMismatch(
                f"the learned waypoint weights were trained for ({VIEWS}, {size}, {size}) depth panoramas, "
                f"got {tuple(depth.shape)}"
            )

    def scores(self, depth: np.ndarray, rgb: np.ndarray | None = None) -> np.ndarray:
        """The (120, 12) score map after the activation, before NMS."""
        depth = np.asarray(depth)
        self._check(depth)
        with torch.inference_mode():
            x = torch.from_numpy(preprocess_depth(depth, self.config["input_size"]))[None]
            r = None
            if self.config["use_rgb"]:
                if rgb is None:
                    raise ValueError("these learned waypoint weights use RGB; pass rgb")
                r = torch.from_numpy(preprocess_rgb(rgb, self.config["rgb_input_size"]))[None]
            logits = self.model(x, r)[0]
        return activate(logits, self.activation)

    def predict(self, depth: np.ndarray, rgb: np.ndarray | None = None) -> list[Waypoint]:
        """The waypoints NMS keeps from the score map at or above the threshold, best first."""
        return decode(self.scores(depth, rgb), self.threshold)


def parameter_count(model: nn.Module) -> int:
    """Number of parameters in the model."""
    return sum(p.numel() for p in model.parameters())


__all__ = [
    "DEPTH_SCALE",
    "CWPSmall",
    "LearnedPredictor",
    "WeightsError",
    "activate",
    "decode",
    "default_weights_path",
    "heatmap_to_views",
    "neighbour_mask",
    "nms",
    "views_to_heatmap",
]

"""The `segmenter` describer: a small per-pixel segmenter over the panorama's RGB-D, and `semantic`'s text.

The `semantic` describer reads the simulator's segmentation and labels (exact identities, colours and
room ids), a privileged input. This one sees only pixels: the RGB and depth of the panorama's views,
the same panorama every candidate's view is re-projected from. A U-Net-like CNN labels every pixel
of each view with

- what it shows: nothing (a door frame, the void), a room surface (floor, wall, ceiling), or one of
  the catalogue's categories (shared/tsnav/world/catalogue.py, shared by every split);
- the type of the room that surface or object belongs to (ROOM_TYPES);
- whether that room is the one the agent stands in, or another seen through a doorway;
- for objects, the colour word of the object (from its pixels: the model sees only the image).

`describe_pixels` then builds the same text as `describe.describe` from those maps and the depth:
objects within ±25° of the candidate's heading (pixels of one category grouped into instances by
where they stand on the floor), each with its colour when the model is sure of it, its bearing and
median metric distance; the room the agent is in (its "same room" pixels), or "a doorway into a
kitchen" when another room fills DOORWAY_SHARE of the window's room pixels. So the reasoner reads it
unchanged.

Each object group is then read again as a whole by the group reader beside the weights
(group_reader.py), which drops the groups it is sure are wall or nothing and renames the ones it is
sure are another category.

Fitting it and measuring it is tsnav.training.segmenter's (`tsnav train segmenter`).
"""

from __future__ import annotations

import functools
import math
from collections.abc import Sequence
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np
import torch
from scipy import ndimage
from torch import nn
from torch.nn import functional as F

from tsnav.kernel.descriptions import description
from tsnav.services.perception.checkpoints import read_checkpoint, restore
from tsnav.services.perception.describe import (
    DOORWAY_SHARE,
    MAX_OBJECTS,
    WINDOW,
    SeenObject,
    _pixel_geometry,
)
from tsnav.services.perception.group_reader import READER_FILE, GroupReader, group_features
from tsnav.services.perception.tagger import downsample
from tsnav.world.catalogue import CATALOGUE, COLOURS
from tsnav.world.house import ROOM_TYPES

WEIGHTS_FILE = "segmenter.pt"
CARD_FILE = "card.json"
FORMAT_VERSION = 1
CATEGORIES: tuple[str, ...] = tuple(sorted(CATALOGUE))
COLOUR_WORDS: tuple[str, ...] = tuple(COLOURS)
NOTHING, STRUCTURE = 0, 1  # class ids; category k is class 2 + k
CLASSES: tuple[str, ...] = ("nothing", "structure", *CATEGORIES)
# the two deepest stages and the first decoder were 64, 96 and 64 wide: widening them (417,885 ->
# 720,317 parameters, about a quarter more compute) took held-out object mean IoU from 0.483 to 0.518
DEFAULT_CONFIG: dict[str, Any] = {
    "input_size": 64,
    "channels": (16, 24, 48, 96, 128),
    "decoder": (96, 48, 32),
}
CAMERA_HEIGHT = 1.25
HFOV = 90.0
DEPTH_SCALE = 10.0
# the describer: a group needs this share of a view's pixels (describe.MIN_PIXELS = 12 of 128 x 128)
MIN_FRACTION = 24 / 128**2
INSTANCE_CELL = 1.0  # metres: pixels of one category in touching floor cells of this size are one object
MIN_CONFIDENCE = 0.4  # an object group's mean class probability
PIXEL_MIN_P = 0.3  # an object pixel counts when its class probability reaches this
COLOUR_MIN_P = 0.6  # a colour is named only when the group's mean probability reaches this
OTHER_ROOM_P = 0.4  # a pixel whose same-room probability is below this shows another room
# the group reader (group_reader.py) drops a group it reads as room structure or nothing at this
# probability, and renames one only when this sure of another category: named outright by its argmax,
# the groups lost the look-alike names that still guide the navigator (object recall 0.82 -> 0.73
# against `semantic`, development SR down 2 episodes in 260); so (docs/RESULTS.md)
READER_DROP_P = 0.7
READER_RENAME_P = 0.8
HERE_RADIUS = 1.5  # metres: the floor around the agent says which room it is in (as describe.py)


class SegmenterWeightsError(RuntimeError):
    """The segmenter's weights file is missing or unreadable."""


def default_weights_path() -> Path:
    """The shipped weights file in the package's segmenter_weights/ folder."""
    return Path(str(resources.files("tsnav.services.perception") / "segmenter_weights" / WEIGHTS_FILE))


def pixel_geometry(
    size: int, views: int = 12, hfov: float = HFOV
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per pixel of (views, size, size): azimuth (clockwise from ahead), 1/cos factor, tan of elevation."""
    azimuth, horiz, up = _pixel_geometry(views, size, hfov)
    return azimuth, np.broadcast_to(horiz, azimuth.shape), np.broadcast_to(up, azimuth.shape)


def sample_depth(depth: np.ndarray, size: int) -> np.ndarray:
    """(V, H, W) metres -> (V, size, size): the pixel nearest each output pixel's centre (no mixing across
    edges, as describe.py samples it)."""
    _, h, w = depth.shape
    iy = ((np.arange(size) + 0.5) * h / size).astype(int)
    ix = ((np.arange(size) + 0.5) * w / size).astype(int)
    return np.ascontiguousarray(depth[:, iy][:, :, ix], dtype=np.float32)


def model_input(rgb: np.ndarray, depth: np.ndarray, size: int, hfov: float = HFOV) -> np.ndarray:
    """(V, h, w, 3) uint8 and (V, H, W) metres -> (V, 6, size, size) float32: RGB - 0.5, depth / 10,
    horizontal distance / 10, height above the floor / 3 (from depth and the camera's known pose), and
    the pixel row's elevation."""
    views = rgb.shape[0]
    small = np.stack([downsample(rgb[v], size) for v in range(views)]).astype(np.float32) / 255.0 - 0.5
    z = sample_depth(depth, size)
    _, horiz, up = pixel_geometry(size, views, hfov)
    dist = z * horiz
    height = CAMERA_HEIGHT + z * up
    x = np.concatenate(
        [
            small.transpose(0, 3, 1, 2),
            (z / DEPTH_SCALE)[:, None],
            (dist / DEPTH_SCALE)[:, None],
            (height / 3.0)[:, None],
            np.broadcast_to(up[:, None] / math.tan(math.radians(hfov) / 2), (views, 1, size, size)),
        ],
        axis=1,
    )
    return np.ascontiguousarray(x, dtype=np.float32)


INPUT_CHANNELS = 7


def here_room(rooms: np.ndarray, depth_small: np.ndarray, hfov: float = HFOV) -> int | None:
    """The room id whose floor lies within HERE_RADIUS around the agent (describe.py's rule)."""
    views, size = rooms.shape[:2]
    _, horiz, up = pixel_geometry(size, views, hfov)
    floor = (CAMERA_HEIGHT + depth_small * up < 0.05) & (depth_small * horiz < HERE_RADIUS) & (rooms >= 0)
    ids = rooms[floor]
    return int(np.bincount(ids).argmax()) if ids.size else None


def _block(c_in: int, c_out: int, stride: int = 1) -> nn.Sequential:
    return nn.Sequential(
        nn.Conv2d(c_in, c_out, 3, stride, 1, bias=False), nn.BatchNorm2d(c_out), nn.ReLU(inplace=True)
    )


class SegmenterNet(nn.Module):
    """A small U-Net: a full-resolution stem, four stride-2 stages (the last with the view's pooled
    context added, which the room type needs), three decoder stages with skips, 1x1 heads at half
    resolution, logits upsampled bilinearly to the input size."""

    def __init__(
        self,
        channels: Sequence[int] = DEFAULT_CONFIG["channels"],
        decoder: Sequence[int] = DEFAULT_CONFIG["decoder"],
        n_classes: int = len(CLASSES),
        n_rooms: int = len(ROOM_TYPES),
        n_colours: int = len(COLOUR_WORDS),
    ):
        super().__init__()
        c0, c1, c2, c3, c4 = channels
        d3, d2, d1 = decoder
        self.stem = _block(INPUT_CHANNELS, c0)
        self.e1 = nn.Sequential(_block(c0, c1, 2), _block(c1, c1))
        self.e2 = nn.Sequential(_block(c1, c2, 2), _block(c2, c2))
        self.e3 = nn.Sequential(_block(c2, c3, 2), _block(c3, c3))
        self.e4 = nn.Sequential(_block(c3, c4, 2), _block(c4, c4))
        self.context = nn.Linear(c4, c4)
        self.d3 = _block(c4 + c3, d3)
        self.d2 = _block(d3 + c2, d2)
        self.d1 = _block(d2 + c1, d1)
        self.sizes = (n_classes, n_rooms, 1, n_colours)
        self.head = nn.Conv2d(d1, sum(self.sizes), 1)

    def forward(self, x: torch.Tensor) -> tuple[torch.Tensor, ...]:
        """x (B, 7, S, S) -> logits: class (B, C, S, S), room type (B, R, S, S), same room (B, S, S), colour."""
        s = self.stem(x)
        h1 = self.e1(s)
        h2 = self.e2(h1)
        h3 = self.e3(h2)
        h4 = self.e4(h3)
        h4 = h4 + self.context(h4.mean(dim=(2, 3)))[:, :, None, None]
        up = lambda a, b: torch.cat([F.interpolate(a, size=b.shape[2:], mode="nearest"), b], 1)  # noqa: E731
        y = self.d1(up(self.d2(up(self.d3(up(h4, h3)), h2)), h1))
        y = F.interpolate(self.head(y), size=x.shape[2:], mode="bilinear", align_corners=False)
        cls, room, same, colour = torch.split(y, self.sizes, 1)
        return cls, room, same[:, 0], colour


READING = "each view and its mirror image, their probabilities averaged (predict_maps flip)"


@torch.no_grad()
def predict_maps(
    model: SegmenterNet, x: np.ndarray, batch: int = 64, flip: bool = True, probs: bool = False
) -> dict[str, np.ndarray]:
    """(N, 7, S, S) -> class (N, S, S) int16 and its probability, room-type probabilities (N, R, S, S),
    same-room probability (N, S, S), colour probabilities (N, K, S, S); float16 maps. With `probs`, also
    every class's probability (N, S, S, C), float16 values in float32 (the group reader reads them per
    group, and numpy's float16 conversion is slow).

    With `flip`, each view is also read mirrored left to right and the two readings' probabilities are
    averaged: every input channel is symmetric about the view's vertical axis, so the mirrored view is
    as valid an input, and the average is steadier on look-alike furniture (held-out mean IoU
    0.580 -> 0.591 with the round-16 weights) for twice the model's time (about 35 ms a panorama here).

    The model runs on channels-last tensors: on this CPU its convolutions and the head's bilinear
    upsampling are 2.4x and 15x faster so (docs/BENCHMARKS.md, "One decision step")."""
    model.eval()
    out: dict[str, list[np.ndarray]] = {"cls": [], "cls_p": [], "room": [], "same": [], "colour": []}
    if probs:
        out["probs"] = []
    for s in range(0, len(x), batch):
        t = torch.from_numpy(np.asarray(x[s : s + batch], np.float32))
        t = t.contiguous(memory_format=torch.channels_last)
        p, room, same, colour = _probabilities(model, t)
        if flip:  # averaged in place: x * 0.5 is x / 2 exactly
            for a, b in zip(
                (p, room, same, colour), _probabilities(model, torch.flip(t, [3]), True), strict=True
            ):
                a.add_(b).mul_(0.5)
        conf, arg = p.max(-1)
        out["cls"].append(arg.to(torch.int16).numpy())
        out["cls_p"].append(conf.half().numpy())
        out["room"].append(room.half().numpy())
        out["same"].append(same.half().numpy())
        out["colour"].append(colour.half().numpy())
        if probs:
            out["probs"].append(p.half().float().numpy())  # float16 values; torch converts 5x faster
    # one batch (a panorama's views) is returned as it is: concatenating it copied its 12 MB of maps again
    return {k: v[0] if len(v) == 1 else np.concatenate(v) for k, v in out.items()}


def _probabilities(model: SegmenterNet, x: torch.Tensor, mirrored: bool = False) -> tuple[torch.Tensor, ...]:
    """Class probabilities (N, S, S, C), room type (N, R, S, S), same room (N, S, S), colour (N, K, S, S);
    of `x` read mirrored, the logits are first flipped back to the view's own left and right.

    The logits come channels-last. The class softmax runs over each pixel's contiguous channels; the
    room and colour maps have few channels, and their softmax is faster in the usual layout. Each
    softmax is per pixel, so flipping the logits gives the same values as flipping the probabilities
    (bit for bit, docs/BENCHMARKS.md), and the flip's copy is contiguous already."""
    cls, room, same, colour = model(x)
    cls = cls.permute(0, 2, 3, 1)
    same = torch.sigmoid(same)  # on the head's own layout, as the first reading: flipped after
    if mirrored:  # (N, S, S, C): the width is dim 2; the others' is the last
        cls, room, same, colour = (
            torch.flip(cls, [2]),
            torch.flip(room, [-1]),
            torch.flip(same, [-1]),
            torch.flip(colour, [-1]),
        )
    # cls is a strided view of the head's channels, on which the softmax is 1.4x slower than on a copy
    return (
        torch.softmax(cls.contiguous(), -1),
        torch.softmax(room.contiguous(), 1),
        same,
        torch.softmax(colour.contiguous(), 1),
    )


def load_weights(path: Path) -> tuple[SegmenterNet, dict]:
    """The model and checkpoint from `path`; SegmenterWeightsError if trained for another catalogue."""
    ckpt = read_checkpoint(
        path, FORMAT_VERSION, SegmenterWeightsError, "segmenter", "`tsnav train segmenter`"
    )
    if tuple(ckpt["classes"]) != CLASSES or tuple(ckpt["colours"]) != COLOUR_WORDS:
        raise SegmenterWeightsError(f"segmenter weights at {path} were trained for another catalogue")
    cfg = ckpt["config"]
    model = SegmenterNet(cfg["channels"], cfg["decoder"], len(ckpt["classes"]), len(ckpt["rooms"]))
    return restore(model, ckpt), ckpt


@dataclass
class PanoramaMaps:
    """What the segmenter made of one panorama, with the per-pixel geometry from its depth."""

    cls: np.ndarray  # (V, S, S) class id
    cls_p: np.ndarray  # (V, S, S) its probability
    room: np.ndarray  # (V, R, S, S) room-type probabilities
    same: np.ndarray  # (V, S, S) probability that the pixel's room is the agent's
    colour: np.ndarray  # (V, K, S, S) colour probabilities
    azimuth: np.ndarray  # (V, S, S) radians clockwise from ahead
    dist: np.ndarray  # (V, S, S) horizontal metres
    height: np.ndarray  # (V, S, S) metres above the floor
    rooms: tuple[str, ...] = ROOM_TYPES
    here: int | None = None  # room type index of the agent's room
    probs: np.ndarray | None = None  # (V, S, S, C) every class's probability, for a group reader

    # what every candidate's description asks of the maps alike, made once for all of them
    @functools.cached_property
    def object_pixels(self) -> np.ndarray:
        """Pixels that may belong to an object: an object class at PIXEL_MIN_P."""
        return (self.cls >= 2) & (self.cls_p >= PIXEL_MIN_P)

    @functools.cached_property
    def surfaces(self) -> np.ndarray:
        """Pixels that show a room's structure or an object (not nothing)."""
        return self.cls != NOTHING

    @functools.cached_property
    def elsewhere(self) -> np.ndarray:
        """Surfaces of another room than the agent's (same-room probability under OTHER_ROOM_P)."""
        return self.surfaces & (self.same < OTHER_ROOM_P)

    @functools.cached_property
    def azimuth_row(self) -> np.ndarray | None:
        """(V, 1, S): each view's azimuths, when every row of the view has the same (a pinhole view's
        azimuth depends on the column only), so that a window is found on one row; else None."""
        row = self.azimuth[:, :1, :]
        return row if np.array_equal(self.azimuth, np.broadcast_to(row, self.azimuth.shape)) else None


class Segmenter:
    """Segments a panorama (RGB + depth only) and describes candidates from the result."""

    def __init__(
        self,
        weights: str | Path | None = None,
        threads: int | None = None,
        mirror: bool = True,
        groups: bool | None = None,
    ):
        """`groups`: name each object group again with the group reader beside the weights
        (group_reader.READER_FILE, fitted on these weights' outputs): True needs it, None reads it
        when it is there (hand-made weights have none), False never."""
        self.mirror = mirror  # read each view mirrored too (predict_maps flip)
        if threads is not None:
            torch.set_num_threads(max(int(threads), 1))
        self.weights = Path(weights) if weights is not None else default_weights_path()
        self.model, ckpt = load_weights(self.weights)
        self.model = self.model.to(memory_format=torch.channels_last)  # predict_maps feeds it so
        self.rooms: tuple[str, ...] = tuple(ckpt["rooms"])
        self.input_size = int(ckpt["config"]["input_size"])
        reader = self.weights.parent / READER_FILE
        use = reader.is_file() if groups is None else groups
        self.reader = GroupReader(reader, self.weights) if use else None

    def segment(
        self, rgb: np.ndarray, depth: np.ndarray, hfov: float = HFOV, probs: bool | None = None
    ) -> PanoramaMaps:
        """The maps of a (V, h, w, 3) uint8 RGB and (V, H, W) metres depth panorama; nothing else is read.
        Every class's probability is kept when `probs` (by default when the group reader reads it)."""
        if rgb.dtype != np.uint8 or rgb.ndim != 4 or rgb.shape[3] != 3:
            raise ValueError(f"rgb must be uint8 (V, H, W, 3), got {rgb.dtype} {rgb.shape}")
        size = self.input_size
        x = model_input(rgb, depth, size, hfov)
        maps = predict_maps(
            self.model,
            x,
            batch=len(x),
            flip=self.mirror,
            probs=self.reader is not None if probs is None else probs,
        )
        z = sample_depth(depth, size)
        azimuth, horiz, up = pixel_geometry(size, rgb.shape[0], hfov)
        dist = z * horiz
        height = CAMERA_HEIGHT + z * up
        out = PanoramaMaps(
            maps["cls"],
            maps["cls_p"],
            maps["room"],
            maps["same"],
            maps["colour"],
            azimuth,
            dist,
            height,
            self.rooms,
            probs=maps.get("probs"),
        )
        # the agent's room: the type its own room's pixels show, the floor around it first
        own = (maps["cls"] != NOTHING) & (maps["same"] >= 0.5)
        floor = own & (height < 0.05) & (dist < HERE_RADIUS)
        room = maps["room"].transpose(0, 2, 3, 1)
        for mask in (floor, own):
            if mask.sum() >= 4:
                out.here = room_type(room[mask])
                break
        return out


def room_type(room: np.ndarray) -> int:
    """The room type of a set of pixels: the model's mean room-type probability over them."""
    return int(room.astype(np.float32).mean(0).argmax())


def _room_name(maps: PanoramaMaps, index: int | None) -> str | None:
    return None if index is None else maps.rooms[index].replace("_", " ")


@dataclass(frozen=True)
class ObjectGroup:
    """One object the segmenter sees towards a heading: its class's pixels in touching floor cells."""

    name: str  # the class, with its colour word when the model is sure of the colour
    pixels: int
    confidence: float  # the pixels' mean class probability
    bearing: float  # radians clockwise from ahead
    distance: float  # median horizontal metres


def _near(maps: PanoramaMaps, heading: float) -> np.ndarray:
    """The pixels within WINDOW of `heading` (a read-only view when found on one row per view)."""
    row = maps.azimuth_row
    azimuth = maps.azimuth if row is None else row
    near = np.abs((azimuth - heading + math.pi) % (2 * math.pi) - math.pi) <= WINDOW
    return near if row is None else np.broadcast_to(near, maps.azimuth.shape)


def _min_pixels(maps: PanoramaMaps) -> int:
    return max(3, round(MIN_FRACTION * maps.cls.shape[1] * maps.cls.shape[2]))


def object_groups(maps: PanoramaMaps, heading: float, reader: GroupReader | None = None) -> list[ObjectGroup]:
    """Every object group within ±25° of `heading` with MIN_FRACTION of a view's pixels and a mean
    class probability of MIN_CONFIDENCE, the largest first (describe_pixels names the first five);
    with a `reader`, as it names them again."""
    return _groups(maps, _near(maps, heading), _min_pixels(maps), reader)


Found = list[tuple[int, np.ndarray, float]]  # (class, flat indices of its pixels, a confidence)


def _pixel_groups(maps: PanoramaMaps, near: np.ndarray, min_pixels: int) -> Found:
    """(class, flat indices of its pixels, their mean class probability) of each group within `near`:
    pixels of one class at PIXEL_MIN_P in touching INSTANCE_CELL floor cells, with `min_pixels` and
    MIN_CONFIDENCE."""
    found: Found = []
    obj = near & maps.object_pixels
    if not obj.any():
        return found
    index = np.flatnonzero(obj)
    cls = maps.cls.ravel()[index]
    conf = maps.cls_p.ravel()[index].astype(np.float32)
    cell_x, cell_y = _cells(maps, index)
    for c in np.unique(cls):
        m = cls == c
        if m.sum() < min_pixels:
            continue
        gx, gy = cell_x[m], cell_y[m]
        gx0, gy0 = gx.min(), gy.min()
        grid = np.zeros((gx.max() - gx0 + 1, gy.max() - gy0 + 1), bool)
        grid[gx - gx0, gy - gy0] = True
        lab, n = ndimage.label(grid, structure=np.ones((3, 3)))
        inst = lab[gx - gx0, gy - gy0]
        for k in range(1, n + 1):
            mk = inst == k
            sure = float(conf[m][mk].mean())
            if mk.sum() >= min_pixels and sure >= MIN_CONFIDENCE:
                found.append((int(c), index[m][mk], sure))
    return found


def _cells(maps: PanoramaMaps, index: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The INSTANCE_CELL floor cell (x, y) of each pixel in `index`."""
    az, dist = maps.azimuth.ravel()[index], maps.dist.ravel()[index]
    return (
        np.floor(dist * np.sin(az) / INSTANCE_CELL).astype(int),
        np.floor(dist * np.cos(az) / INSTANCE_CELL).astype(int),
    )


def _named_again(maps: PanoramaMaps, found: Found, reader: GroupReader) -> Found:
    """The groups as the reader names them: (class, pixels, the reader's probability of it). A group
    it reads as structure or nothing at READER_DROP_P is dropped; one it reads as another category at
    READER_RENAME_P is renamed, else it keeps the pixels' class. Groups of one class whose floor cells
    touch are joined (one sideboard that the pixels read as a sofa and a dresser is one sideboard)."""
    probs = reader(np.stack([group_features(maps, pixels) for _, pixels, _ in found]))
    named: Found = []
    for p, (c, pixels, _) in zip(probs, found, strict=True):
        if p[NOTHING] + p[STRUCTURE] >= READER_DROP_P:
            continue
        k = 2 + int(p[2:].argmax())
        if k != c and p[k] < READER_RENAME_P:
            k = c
        named.append((k, pixels, float(p[k])))
    joined: list[tuple[int, np.ndarray, float, set[tuple[int, int]]]] = []  # and its floor cells
    for c, pixels, p in sorted(named, key=lambda n: -len(n[1])):
        cells = set(zip(*_cells(maps, pixels), strict=True))
        for k, (c2, pixels2, p2, cells2) in enumerate(joined):
            if c2 == c and _touch(cells, cells2):
                n, n2 = len(pixels), len(pixels2)
                joined[k] = (
                    c,
                    np.concatenate([pixels2, pixels]),
                    (p * n + p2 * n2) / (n + n2),
                    cells | cells2,
                )
                break
        else:
            joined.append((c, pixels, p, cells))
    return [(c, pixels, p) for c, pixels, p, _ in joined]


def _touch(a: set[tuple[int, int]], b: set[tuple[int, int]]) -> bool:
    return any((x + dx, y + dy) in b for x, y in a for dx in (-1, 0, 1) for dy in (-1, 0, 1))


def _groups(
    maps: PanoramaMaps, near: np.ndarray, min_pixels: int, reader: GroupReader | None = None
) -> list[ObjectGroup]:
    found = _pixel_groups(maps, near, min_pixels)
    named = _named_again(maps, found, reader) if reader is not None and found else found
    groups: list[ObjectGroup] = []
    for c, pixels, sure in named:
        name = CLASSES[c].replace("_", " ")
        view, row, col = np.unravel_index(pixels, maps.cls.shape)
        p = maps.colour[view, :, row, col].astype(np.float32).mean(0)  # (pixels, K), no copy of the map
        if p.max() >= COLOUR_MIN_P:
            name = f"{COLOUR_WORDS[int(p.argmax())]} {name}"
        az = maps.azimuth.ravel()[pixels]
        bearing = float(np.angle(np.mean(np.exp(1j * az))))
        distance = float(np.median(maps.dist.ravel()[pixels]))
        groups.append(ObjectGroup(name, len(pixels), sure, bearing, distance))
    return sorted(groups, key=lambda g: -g.pixels)


def describe_pixels(
    maps: PanoramaMaps, heading: float, distance: float, reader: GroupReader | None = None
) -> tuple[str, list[SeenObject], str | None, str | None]:
    """(text, objects towards the candidate, the agent's room, the room the candidate leads into),
    as describe.describe gives them, from the segmenter's maps of the panorama; with a `reader`, the
    objects as it names them again (Segmenter.reader)."""
    near = _near(maps, heading)
    min_pixels = _min_pixels(maps)
    groups = _groups(maps, near, min_pixels, reader)[:MAX_OBJECTS]  # the window's mask made once
    seen = [SeenObject(k, g.name, g.bearing, g.distance) for k, g in enumerate(groups)]
    leads = None
    room_px = near & maps.surfaces
    if room_px.any():
        other = near & maps.elsewhere
        if other.sum() >= DOORWAY_SHARE * room_px.sum() and other.sum() >= min_pixels:
            leads = room_type(maps.room.transpose(0, 2, 3, 1)[other])
            d_leads = float(np.percentile(maps.dist[other], 2))
    here_name, leads_name = _room_name(maps, maps.here), _room_name(maps, leads)
    door = None if leads_name is None else (leads_name, d_leads)
    return description(heading, distance, seen, here_name, door), seen, here_name, leads_name

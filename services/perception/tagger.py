"""The `tagger` describer: a small multi-label CNN that tags a candidate's view from its RGB alone.

The `semantic` describer reads the simulator's segmentation, so its labels are never wrong. This one
replaces them with what a model trained on our renders sees, so perception makes real mistakes.

Data (train houses only, see tsnav.dataset.build.SPLIT_SPECS): panoramas at nav-graph nodes (as in
waypoints/data.py); each of the 12 views is one example, its RGB downsampled (cv2.INTER_AREA) to
`input_size` x `input_size`. Labels come from the 128 x 128 segmentation view: an object category is
present when its pixels cover at least OBJECT_MIN_FRACTION (1 %) of the view; the room type is that of
the room id covering the most labelled pixels (floor, walls, ceiling and the room's objects), none when
nothing is labelled. Houses 1000-1035 are fitted, 1036-1039 are held out to pick the tag threshold;
val_unseen (2000-2009) is only measured, never tuned on. Rendered data is cached under ~/.cache/tsnav.

Model: 5 conv layers (batch norm, ReLU, 4 of them stride 2), global average pooling and two linear
heads: sigmoid multi-label object tags over a fixed vocabulary (the catalogue categories with at least
MIN_VIEWS positive views in the fitting houses) and softmax over ROOM_TYPES. Loss BCE + CE, AdamW,
horizontal flips. Weights ship as a float16 state_dict in tagger_weights/tagger.pt with card.json.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import math
import sys
import time
from collections.abc import Callable, Sequence
from importlib import resources
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import torch
from torch import nn
from torch.nn import functional as F

from tsnav.kernel.descriptions import article, heading_word
from tsnav.services.perception.checkpoints import cache_dir, read_checkpoint, restore, save_half
from tsnav.world.catalogue import CATALOGUE
from tsnav.world.house import ROOM_TYPES

WEIGHTS_FILE = "tagger.pt"
CARD_FILE = "card.json"
FORMAT_VERSION = 1
OBJECT_MIN_FRACTION = 0.01  # of the segmentation view's pixels
MIN_VIEWS = 30  # a category enters the vocabulary with at least this many positive fitting views
MAX_TAGS = 3  # in the text (the semantic describer lists up to describe.MAX_OBJECTS)
FIT_HOUSES = tuple(range(1000, 1036))
HELDOUT_HOUSES = tuple(range(1036, 1040))
CATEGORIES: tuple[str, ...] = tuple(sorted(CATALOGUE))
DEFAULT_CONFIG: dict[str, Any] = {"input_size": 64, "channels": (32, 48, 64, 96, 128)}
DEFAULT_EPOCHS = 10
DEFAULT_PER_HOUSE = 30
SEED = 0


class TaggerWeightsError(RuntimeError):
    """The tagger's weights file is missing or unreadable."""


def default_weights_path() -> Path:
    """The shipped weights file in the package's tagger_weights/ folder."""
    return Path(str(resources.files("tsnav.services.perception") / "tagger_weights" / WEIGHTS_FILE))


# ---------------------------------------------------------------------------------------------- labels


def view_labels(
    objects: np.ndarray,
    rooms: np.ndarray,
    object_category: Sequence[str],
    room_type: Sequence[str],
) -> tuple[np.ndarray, int]:
    """Labels of one (S, S) segmentation view: each CATEGORIES entry's pixel fraction, and the room type.

    object_category[i] / room_type[r] name object id i / room id r. The room type is an index into
    ROOM_TYPES of the room id covering the most labelled pixels, or -1 when none is labelled.
    """
    fractions = np.zeros(len(CATEGORIES), np.float32)
    ids, counts = np.unique(objects[objects >= 0], return_counts=True)
    for i, c in zip(ids.tolist(), counts.tolist(), strict=True):
        fractions[CATEGORIES.index(object_category[i])] += c / objects.size
    labelled = rooms[rooms >= 0]
    if not labelled.size:
        return fractions, -1
    return fractions, ROOM_TYPES.index(room_type[int(np.bincount(labelled).argmax())])


def downsample(rgb: np.ndarray, size: int) -> np.ndarray:
    """The view resized to size x size by area averaging (just made contiguous when already that size)."""
    if rgb.shape[0] == size and rgb.shape[1] == size:
        return np.ascontiguousarray(rgb)
    return cv2.resize(rgb, (size, size), interpolation=cv2.INTER_AREA)


def render_views(
    houses: Sequence[int],
    per_house: int,
    size: int,
    seed: int = SEED,
    progress: Callable[[int, int], None] = lambda done, total: None,
    cache: bool = True,
) -> dict[str, np.ndarray]:
    """The 12 views of `per_house` panoramas per house: rgb (N, size, size, 3), fractions, room, house."""
    key = hashlib.sha1(json.dumps([list(houses), per_house, size, seed, CATEGORIES]).encode()).hexdigest()
    path = cache_dir("tagger") / f"views_{key[:16]}.npz"
    if cache and path.exists():
        with np.load(path) as z:
            return {k: z[k] for k in z.files}
    from tsnav.services.sim.navgraph import build_navgraph
    from tsnav.services.sim.world import World
    from tsnav.world.generator import generate_house

    rgb, frac, room, house_of = [], [], [], []
    for k, h in enumerate(houses):
        house = generate_house(h)
        world = World(house)
        graph = build_navgraph(house, world.grid, np.random.default_rng([h, 17]))
        rng = np.random.default_rng([seed, h])
        cats = [o.category for o in house.objects]
        types = [r.type for r in house.rooms]
        for n in rng.permutation(len(graph.nodes))[:per_house]:
            xy = graph.nodes[n]
            world.reset(float(xy[0]), float(xy[1]), float(rng.uniform(0, 2 * math.pi)))
            pano = world.panorama(segmentation=True)
            for v in range(pano.rgb.shape[0]):
                f, r = view_labels(pano.objects[v], pano.rooms[v], cats, types)
                rgb.append(downsample(pano.rgb[v], size))
                frac.append(f)
                room.append(r)
                house_of.append(h)
        world.close()
        progress(k + 1, len(houses))
    out = {
        "rgb": np.stack(rgb),
        "fractions": np.stack(frac).astype(np.float16),
        "room": np.array(room, np.int64),
        "house": np.array(house_of, np.int32),
    }
    if cache:
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_suffix(".tmp.npz")
        np.savez_compressed(tmp, **out)
        tmp.replace(path)
    return out


def vocabulary_of(fractions: np.ndarray, min_views: int = MIN_VIEWS) -> list[str]:
    """Categories present (OBJECT_MIN_FRACTION of a view) in at least `min_views` views, CATEGORIES order."""
    counts = (fractions >= OBJECT_MIN_FRACTION).sum(axis=0)
    return [c for c, n in zip(CATEGORIES, counts.tolist(), strict=True) if n >= min_views]


def targets(fractions: np.ndarray, vocab: Sequence[str]) -> np.ndarray:
    """(N, len(vocab)) float32 0/1: whether each vocabulary category is present in each view."""
    cols = [CATEGORIES.index(c) for c in vocab]
    return (fractions[:, cols] >= OBJECT_MIN_FRACTION).astype(np.float32)


# ----------------------------------------------------------------------------------------------- model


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


def round_to_float16(model: nn.Module) -> None:
    """Round the weights in place to what the float16 file stores, so metrics are those of the shipped model."""
    with torch.no_grad():
        for t in model.state_dict().values():
            if t.is_floating_point():
                t.copy_(t.half().float())


def fit(
    rgb: np.ndarray,
    tags: np.ndarray,
    room: np.ndarray,
    n_tags: int,
    channels: Sequence[int],
    epochs: int,
    seed: int = SEED,
    batch: int = 64,
    lr: float = 3e-3,
    progress: Callable[[str], None] = lambda msg: None,
) -> TaggerNet:
    """Trains a new tagger (tag BCE, rare tags weighted up, plus room-type CE); weights rounded to float16."""
    torch.manual_seed(seed)
    rng = np.random.default_rng(seed)
    model = TaggerNet(n_tags, len(ROOM_TYPES), channels)
    opt = torch.optim.AdamW(model.parameters(), lr=lr, weight_decay=1e-4)
    steps = max(epochs * math.ceil(len(rgb) / batch), 1)
    sched = torch.optim.lr_scheduler.OneCycleLR(opt, max_lr=lr, total_steps=steps, pct_start=0.15)
    x_all, y_all, r_all = to_tensor(rgb), torch.from_numpy(tags), torch.from_numpy(room)
    # positive weights for rare tags, capped, so the loss does not only learn "absent"
    pos = y_all.mean(0).clamp_min(1e-3)
    pos_weight = ((1 - pos) / pos).sqrt().clamp(1.0, 10.0)
    for epoch in range(epochs):
        model.train()
        order = torch.from_numpy(rng.permutation(len(rgb)))
        total, t0 = 0.0, time.time()
        for s in range(0, len(order), batch):
            idx = order[s : s + batch]
            x = x_all[idx]
            flip = torch.from_numpy(rng.random(len(idx)) < 0.5)
            x[flip] = x[flip].flip(3)
            x = x * torch.empty(len(idx), 1, 1, 1).uniform_(0.8, 1.2)  # brightness jitter
            lt, lr_ = model(x)
            loss = F.binary_cross_entropy_with_logits(lt, y_all[idx], pos_weight=pos_weight)
            loss = loss + F.cross_entropy(lr_, r_all[idx], ignore_index=-1)
            opt.zero_grad()
            loss.backward()
            opt.step()
            sched.step()
            total += loss.item() * len(idx)
        progress(f"epoch {epoch + 1}/{epochs} loss {total / len(rgb):.4f} ({time.time() - t0:.0f} s)")
    model.eval()
    round_to_float16(model)
    return model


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


def metrics(
    probs: np.ndarray,
    truth: np.ndarray,
    room_probs: np.ndarray,
    room: np.ndarray,
    threshold: float,
    vocab: Sequence[str],
    top: int = 10,
) -> dict[str, Any]:
    """Micro precision/recall/F1 at `threshold`, room accuracy, per-category scores of the `top` commonest."""
    pred = probs >= threshold
    t = truth > 0.5
    tp, fp, fn = (pred & t).sum(0), (pred & ~t).sum(0), (~pred & t).sum(0)
    p = float(tp.sum() / max(tp.sum() + fp.sum(), 1))
    r = float(tp.sum() / max(tp.sum() + fn.sum(), 1))
    has_room = room >= 0
    per = {}
    for j in np.argsort(-t.sum(0))[:top]:
        per[vocab[j]] = {
            "support": int(t[:, j].sum()),
            "precision": round(float(tp[j] / max(tp[j] + fp[j], 1)), 3),
            "recall": round(float(tp[j] / max(tp[j] + fn[j], 1)), 3),
        }
    return {
        "views": len(probs),
        "threshold": round(float(threshold), 3),
        "precision": round(p, 3),
        "recall": round(r, 3),
        "f1": round(2 * p * r / max(p + r, 1e-9), 3),
        "room_accuracy": round(float((room_probs[has_room].argmax(1) == room[has_room]).mean()), 3)
        if has_room.any()
        else None,
        "per_category": per,
    }


def tune_threshold(probs: np.ndarray, truth: np.ndarray) -> float:
    """The single tag threshold maximising micro F1."""
    t = truth > 0.5
    best, best_f1 = 0.5, -1.0
    for th in np.arange(0.2, 0.91, 0.025):
        pred = probs >= th
        tp = (pred & t).sum()
        f1 = 2 * tp / max(pred.sum() + t.sum(), 1)
        if f1 > best_f1:
            best, best_f1 = float(th), float(f1)
    return round(best, 3)


def save_weights(path: Path, model: TaggerNet, vocab: Sequence[str], threshold: float, config: dict) -> None:
    """Writes the model in float16 with its vocabulary, room types, threshold and architecture."""
    save_half(
        path,
        model,
        FORMAT_VERSION,
        vocabulary=list(vocab),
        rooms=list(ROOM_TYPES),
        threshold=float(threshold),
        config={"input_size": int(config["input_size"]), "channels": list(config["channels"])},
    )


def load_weights(path: Path) -> tuple[TaggerNet, dict]:
    """The model and checkpoint from `path`; TaggerWeightsError when missing, unreadable or stale."""
    ckpt = read_checkpoint(
        path,
        FORMAT_VERSION,
        TaggerWeightsError,
        "tagger",
        "`python -m tsnav.services.perception.tagger --train`",
    )
    model = TaggerNet(len(ckpt["vocabulary"]), len(ckpt["rooms"]), ckpt["config"]["channels"])
    return restore(model, ckpt), ckpt


# ------------------------------------------------------------------------------------------- inference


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


# -------------------------------------------------------------------------------------- train, evaluate


def train_tagger(
    out_dir: str | Path | None = None,
    epochs: int | None = None,
    per_house: int | None = None,
    threads: int = 1,
    progress: Callable[[str], None] = print,
    fit_houses: Sequence[int] = FIT_HOUSES,
    heldout_houses: Sequence[int] = HELDOUT_HOUSES,
    config: dict | None = None,
    min_views: int = MIN_VIEWS,
    cache: bool = True,
) -> dict:
    """Render (or load cached) train views, fit, tune the threshold on held-out train houses, save.

    Returns the card (also written as card.json next to tagger.pt in out_dir, default the package's
    tagger_weights/).
    """
    torch.set_num_threads(max(int(threads), 1))
    cfg = {**DEFAULT_CONFIG, **(config or {})}
    epochs = DEFAULT_EPOCHS if epochs is None else int(epochs)
    per_house = DEFAULT_PER_HOUSE if per_house is None else int(per_house)
    out = Path(out_dir) if out_dir is not None else default_weights_path().parent
    t0 = time.time()

    def rendered(done: int, total: int) -> None:
        progress(f"rendered {done}/{total} houses ({time.time() - t0:.0f} s)")

    tr = render_views(fit_houses, per_house, cfg["input_size"], progress=rendered, cache=cache)
    ho = render_views(heldout_houses, per_house, cfg["input_size"], progress=rendered, cache=cache)
    t_data = time.time() - t0
    vocab = vocabulary_of(tr["fractions"].astype(np.float32), min_views)
    if not vocab:
        raise ValueError("no category has enough positive views; render more panoramas")
    y_tr = targets(tr["fractions"].astype(np.float32), vocab)
    y_ho = targets(ho["fractions"].astype(np.float32), vocab)
    progress(f"{len(tr['rgb'])} fitting views, {len(ho['rgb'])} held-out views, {len(vocab)} tags")
    t1 = time.time()
    model = fit(tr["rgb"], y_tr, tr["room"], len(vocab), cfg["channels"], epochs, progress=progress)
    t_fit = time.time() - t1
    probs, room_probs = predict(model, ho["rgb"])
    threshold = tune_threshold(probs, y_ho)
    held = metrics(probs, y_ho, room_probs, ho["room"], threshold, vocab)
    progress(f"held-out: {json.dumps({k: v for k, v in held.items() if k != 'per_category'})}")
    save_weights(out / WEIGHTS_FILE, model, vocab, threshold, cfg)
    card = {
        "describer": "tagger",
        "format": FORMAT_VERSION,
        "command": "python -m tsnav.services.perception.tagger --train"
        + (f" --epochs {epochs}" if epochs != DEFAULT_EPOCHS else "")
        + (f" --per-house {per_house}" if per_house != DEFAULT_PER_HOUSE else "")
        + (f" --threads {threads}" if threads != 1 else ""),
        "architecture": f"{len(cfg['channels'])} conv3x3+BN+ReLU {list(cfg['channels'])} (stride 2 except the "
        "second), global average pooling, linear sigmoid tag head + linear softmax room head",
        "input": f"RGB view downsampled (cv2.INTER_AREA) to {cfg['input_size']}x{cfg['input_size']}",
        "config": {"input_size": cfg["input_size"], "channels": list(cfg["channels"])},
        "parameters": sum(p.numel() for p in model.parameters()),
        "weights_bytes": (out / WEIGHTS_FILE).stat().st_size,
        "labels": {
            "object_min_fraction": OBJECT_MIN_FRACTION,
            "segmentation_view": "128x128, the same camera as the RGB view",
            "room": "type of the room id covering the most labelled pixels of the view (floor, walls, "
            "ceiling, the room's objects); views with none are ignored by the room loss",
            "vocabulary_rule": f"catalogue categories with >= {min_views} positive fitting views",
        },
        "vocabulary": vocab,
        "rooms": list(ROOM_TYPES),
        "threshold": threshold,
        "threshold_rule": "one threshold for all tags maximising micro F1 on the held-out train houses",
        "data": {
            "fit_houses": [min(fit_houses), max(fit_houses)],
            "heldout_houses": [min(heldout_houses), max(heldout_houses)],
            "panoramas_per_house": per_house,
            "views_per_panorama": 12,
            "fit_views": len(tr["rgb"]),
            "heldout_views": len(ho["rgb"]),
            "seed": SEED,
        },
        "training": {
            "epochs": epochs,
            "optimiser": "AdamW lr 3e-3 one-cycle, weight decay 1e-4, batch 64",
            "loss": "BCE (pos_weight sqrt((1-p)/p) capped 1..10) + CE",
            "augmentation": "horizontal flip, brightness x0.8-1.2",
            "threads": threads,
            "render_s": round(t_data, 1),
            "fit_s": round(t_fit, 1),
            "wall_s": round(time.time() - t0, 1),
        },
        "heldout_train": held,
    }
    (out / CARD_FILE).write_text(json.dumps(card, indent=2) + "\n")
    return card


def evaluate_tagger(
    split: str = "val_unseen",
    per_house: int = 10,
    weights: str | Path | None = None,
    progress: Callable[[str], None] = lambda msg: None,
    top: int = 10,
) -> dict:
    """Micro precision/recall of the tags (and per category for the `top` commonest) and room accuracy."""
    from tsnav.dataset.build import SPLIT_SPECS

    tagger = Tagger(weights)
    houses = SPLIT_SPECS[split].houses
    data = render_views(
        houses, per_house, tagger.input_size, progress=lambda d, t: progress(f"rendered {d}/{t} houses")
    )
    y = targets(data["fractions"].astype(np.float32), tagger.vocabulary)
    probs, room_probs = predict(tagger.model, data["rgb"])
    out = metrics(probs, y, room_probs, data["room"], tagger.threshold, tagger.vocabulary, top)
    out.update(split=split, houses=[min(houses), max(houses)], panoramas_per_house=per_house)
    return out


def main(argv: Sequence[str] | None = None) -> int:
    """Command line: train the shipped weights and/or evaluate them on a split; returns the exit code."""
    ap = argparse.ArgumentParser(
        prog="python -m tsnav.services.perception.tagger", description=__doc__.split("\n")[0]
    )
    ap.add_argument("--train", action="store_true", help="train and save the shipped weights and card")
    ap.add_argument("--evaluate", metavar="SPLIT", help="evaluate the weights on a split (e.g. val_unseen)")
    ap.add_argument("--epochs", type=int, default=None)
    ap.add_argument("--per-house", type=int, default=None)
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--out", default=None, help="output folder (default: the package's tagger_weights/)")
    ap.add_argument("--record", action="store_true", help="with --evaluate: store the metrics in card.json")
    args = ap.parse_args(argv)
    if not (args.train or args.evaluate):
        ap.error("nothing to do: give --train and/or --evaluate SPLIT")
    torch.set_num_threads(max(args.threads, 1))
    out = Path(args.out) if args.out else default_weights_path().parent
    if args.train:
        train_tagger(out, args.epochs, args.per_house, args.threads, progress=lambda m: print(m, flush=True))
    if args.evaluate:
        res = evaluate_tagger(args.evaluate, args.per_house or 10, out / WEIGHTS_FILE, progress=print)
        print(json.dumps(res, indent=2))
        if args.record:
            card_path = out / CARD_FILE
            card = json.loads(card_path.read_text())
            card[args.evaluate] = res
            card_path.write_text(json.dumps(card, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())

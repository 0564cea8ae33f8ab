"""Fitting the `tagger` describer, and measuring it (`tsnav train tagger`).

Data (train houses only, see tsnav.dataset.build.SPLIT_SPECS): panoramas at nav-graph nodes (as in
tsnav.training.waypoints.data); each of the 12 views is one example, its RGB downsampled
(cv2.INTER_AREA) to `input_size` x `input_size`. Labels come from the 128 x 128 segmentation view: an
object category is present when its pixels cover at least OBJECT_MIN_FRACTION (1 %) of the view; the
room type is that of the room id covering the most labelled pixels (floor, walls, ceiling and the
room's objects), none when nothing is labelled. Houses 1000-1035 are fitted, 1036-1039 are held out to
pick the tag threshold; val_unseen (2000-2009) is only measured, never tuned on. Rendered data is
cached under ~/.cache/tsnav. Loss BCE + CE, AdamW, horizontal flips.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch.nn import functional as F

from tsnav.services.perception.checkpoints import save_half
from tsnav.services.perception.tagger import (
    CARD_FILE,
    CATEGORIES,
    DEFAULT_CONFIG,
    FORMAT_VERSION,
    WEIGHTS_FILE,
    Tagger,
    TaggerNet,
    default_weights_path,
    downsample,
    predict,
    to_tensor,
)
from tsnav.training.common import (
    FIT_HOUSES,
    HELDOUT_HOUSES,
    cache_dir,
    cached_arrays,
    panoramas_at_nodes,
    round_to_float16,
    train_epochs,
)
from tsnav.world.house import ROOM_TYPES

OBJECT_MIN_FRACTION = 0.01  # of the segmentation view's pixels
MIN_VIEWS = 30  # a category enters the vocabulary with at least this many positive fitting views
DEFAULT_EPOCHS = 10
DEFAULT_PER_HOUSE = 30
SEED = 0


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

    def render() -> dict[str, np.ndarray]:
        rgb, frac, room, house_of = [], [], [], []
        for shot in panoramas_at_nodes(houses, per_house, lambda h: [seed, h], True, progress=progress):
            pano = shot.panorama
            cats = [o.category for o in shot.house.objects]
            types = [r.type for r in shot.house.rooms]
            for v in range(pano.rgb.shape[0]):
                f, r = view_labels(pano.objects[v], pano.rooms[v], cats, types)
                rgb.append(downsample(pano.rgb[v], size))
                frac.append(f)
                room.append(r)
                house_of.append(shot.house_id)
        return {
            "rgb": np.stack(rgb),
            "fractions": np.stack(frac).astype(np.float16),
            "room": np.array(room, np.int64),
            "house": np.array(house_of, np.int32),
        }

    return cached_arrays(cache_dir("tagger") / f"views_{key[:16]}.npz", render, cache, compress=True)


def vocabulary_of(fractions: np.ndarray, min_views: int = MIN_VIEWS) -> list[str]:
    """Categories present (OBJECT_MIN_FRACTION of a view) in at least `min_views` views, CATEGORIES order."""
    counts = (fractions >= OBJECT_MIN_FRACTION).sum(axis=0)
    return [c for c, n in zip(CATEGORIES, counts.tolist(), strict=True) if n >= min_views]


def targets(fractions: np.ndarray, vocab: Sequence[str]) -> np.ndarray:
    """(N, len(vocab)) float32 0/1: whether each vocabulary category is present in each view."""
    cols = [CATEGORIES.index(c) for c in vocab]
    return (fractions[:, cols] >= OBJECT_MIN_FRACTION).astype(np.float32)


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
    x_all, y_all, r_all = to_tensor(rgb), torch.from_numpy(tags), torch.from_numpy(room)
    # positive weights for rare tags, capped, so the loss does not only learn "absent"
    pos = y_all.mean(0).clamp_min(1e-3)
    pos_weight = ((1 - pos) / pos).sqrt().clamp(1.0, 10.0)

    def batch_loss(idx: torch.Tensor) -> torch.Tensor:
        x = x_all[idx]
        flip = torch.from_numpy(rng.random(len(idx)) < 0.5)
        x[flip] = x[flip].flip(3)
        x = x * torch.empty(len(idx), 1, 1, 1).uniform_(0.8, 1.2)  # brightness jitter
        lt, lr_ = model(x)
        loss = F.binary_cross_entropy_with_logits(lt, y_all[idx], pos_weight=pos_weight)
        return loss + F.cross_entropy(lr_, r_all[idx], ignore_index=-1)

    def epoch_done(epoch: int, loss: float, seconds: float) -> None:
        progress(f"epoch {epoch + 1}/{epochs} loss {loss:.4f} ({seconds:.0f} s)")

    train_epochs(
        model, len(rgb), batch_loss, epochs=epochs, batch=batch, lr=lr, rng=rng, epoch_done=epoch_done
    )
    round_to_float16(model)
    return model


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
    recipe = {"epochs": epochs, "per_house": per_house, "threads": threads, "min_views": min_views}
    timing = {"render_s": t_data, "fit_s": t_fit, "wall_s": time.time() - t0}
    houses = {
        "fit": fit_houses,
        "heldout": heldout_houses,
        "fit_views": len(tr["rgb"]),
        "heldout_views": len(ho["rgb"]),
    }
    card = _card(cfg, model, out, recipe, houses, vocab, threshold, held, timing)
    (out / CARD_FILE).write_text(json.dumps(card, indent=2) + "\n")
    return card


def _card(
    cfg: dict,
    model: TaggerNet,
    out: Path,
    recipe: dict[str, Any],
    houses: dict[str, Any],
    vocab: list[str],
    threshold: float,
    held: dict[str, Any],
    timing: dict[str, float],
) -> dict[str, Any]:
    """card.json: the model, its labels, vocabulary and threshold, the data and the held-out figures."""
    epochs, per_house, threads, min_views = (
        recipe[k] for k in ("epochs", "per_house", "threads", "min_views")
    )
    card = {
        "describer": "tagger",
        "format": FORMAT_VERSION,
        "command": "python -m tsnav.training.tagger --train"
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
            "fit_houses": [min(houses["fit"]), max(houses["fit"])],
            "heldout_houses": [min(houses["heldout"]), max(houses["heldout"])],
            "panoramas_per_house": per_house,
            "views_per_panorama": 12,
            "fit_views": houses["fit_views"],
            "heldout_views": houses["heldout_views"],
            "seed": SEED,
        },
        "training": {
            "epochs": epochs,
            "optimiser": "AdamW lr 3e-3 one-cycle, weight decay 1e-4, batch 64",
            "loss": "BCE (pos_weight sqrt((1-p)/p) capped 1..10) + CE",
            "augmentation": "horizontal flip, brightness x0.8-1.2",
            "threads": threads,
            "render_s": round(timing["render_s"], 1),
            "fit_s": round(timing["fit_s"], 1),
            "wall_s": round(timing["wall_s"], 1),
        },
        "heldout_train": held,
    }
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
    ap = argparse.ArgumentParser(prog="python -m tsnav.training.tagger", description=__doc__.split("\n")[0])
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

"""Fitting the pixels-only `segmenter` describer, and measuring it (`tsnav train segmenter`).

Data (never an evaluation house, see tsnav.dataset.build.SPLIT_SPECS): panoramas at nav-graph nodes
with a random heading, as the tagger's; every other view of each (6 of 12, at a random offset), in the
train houses and in EXTRA_HOUSES, more houses from the same generator with seeds no split uses. Labels come
free from the 128x128 segmentation render (object and room ids, each object's category and colour,
each room's type; the agent's room is the one whose floor lies around it). Houses 1000-1035 are
fitted with the extra houses, 1036-1039 held out (checkpoint and threshold choices); val_unseen and
test houses are never used. Rendered data is cached under ~/.cache/tsnav/segmenter.

`python -m tsnav.training.segmenter --evaluate-val-seen [--record]` measures the shipped weights.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import platform
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch import nn
from torch.nn import functional as F

from tsnav.services.perception.checkpoints import save_half
from tsnav.services.perception.segmenter import (
    CARD_FILE,
    CATEGORIES,
    CLASSES,
    COLOUR_WORDS,
    DEFAULT_CONFIG,
    FORMAT_VERSION,
    NOTHING,
    READING,
    STRUCTURE,
    WEIGHTS_FILE,
    Segmenter,
    SegmenterNet,
    default_weights_path,
    here_room,
    load_weights,
    model_input,
    predict_maps,
    sample_depth,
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

# more houses from the same generator, with seeds no split uses (tsnav.dataset.build.SPLIT_SPECS): on the
# train split's 36 houses alone the room-type head learnt the houses (0.98 of their panoramas' rooms
# right, 0.92 on held-out train houses), so it is fitted on these too; no evaluation house is among them
EXTRA_HOUSES = tuple(range(5000, 5240))
EXTRA_CHUNK = 120  # extra houses are rendered (and cached) this many at a time, so more add to the cache
VAL_SEEN_HOUSES = tuple(range(1000, 1020))  # val_seen reuses train houses (docs/DATASET.md)
DEFAULT_EPOCHS = 5  # over 156 houses (4 before the deep stages widened; 12 over 36 houses)
DEFAULT_LR = 3e-3
DEFAULT_PER_HOUSE = 40
VIEWS_KEPT = 6  # of a panorama's 12 views: neighbours overlap by 60 degrees
SEED = 0


def pixel_labels(
    objects: np.ndarray,
    rooms: np.ndarray,
    here: int | None,
    object_category: Sequence[str],
    object_colour: Sequence[str],
    room_type: Sequence[str],
) -> np.ndarray:
    """(V, S, S) ids -> (V, 4, S, S) int8: class, room type, same room as the agent, colour (-1: ignored)."""
    cat_of = np.array([2 + CATEGORIES.index(c) for c in object_category] + [NOTHING], np.int16)
    col_of = np.array([COLOUR_WORDS.index(c) for c in object_colour] + [-1], np.int16)
    type_of = np.array([ROOM_TYPES.index(t) for t in room_type] + [-1], np.int16)
    cls = np.where(objects >= 0, cat_of[objects], np.where(rooms >= 0, STRUCTURE, NOTHING))
    rtype = type_of[rooms]  # -1 indexes the sentinel
    same = np.where(rooms >= 0, (rooms == (-2 if here is None else here)).astype(np.int16), -1)
    if here is None:
        same[:] = -1
    colour = col_of[objects]
    return np.stack([cls, rtype, same, colour], axis=1).astype(np.int8)


def panorama_labels(pano: Any, house: Any, size: int, here: int | None) -> np.ndarray:
    """(V, 4, S, S) pixel_labels of a rendered panorama's views, its segmentation subsampled to S x S."""
    idx = ((np.arange(size) + 0.5) * pano.objects.shape[1] / size).astype(int)
    return pixel_labels(
        pano.objects[:, idx][:, :, idx],
        pano.rooms[:, idx][:, :, idx],
        here,
        [o.category for o in house.objects],
        [o.colour for o in house.objects],
        [r.type for r in house.rooms],
    )


def render_dataset(
    houses: Sequence[int],
    per_house: int,
    size: int,
    seed: int = SEED,
    views_kept: int = VIEWS_KEPT,
    progress: Callable[[int, int], None] = lambda done, total: None,
    cache: bool = True,
) -> dict[str, np.ndarray]:
    """`per_house` panoramas per house at nav-graph nodes: x (N, 7, S, S) float16, labels (N, 4, S, S)
    int8, house (N,). The labels' maps are the segmentation render subsampled to S x S; a node the
    agent's body does not fit at is passed over."""
    key = [list(houses), per_house, size, seed, views_kept, CATEGORIES, COLOUR_WORDS, "seg-v1"]
    digest = hashlib.sha1(json.dumps(key).encode()).hexdigest()[:16]

    def render() -> dict[str, np.ndarray]:
        xs, ys, house_of = [], [], []
        shots = panoramas_at_nodes(houses, per_house, lambda h: [seed, h, 5], True, True, progress)
        for shot in shots:
            pano, house = shot.panorama, shot.house
            views = pano.rgb.shape[0]
            seg = pano.objects.shape[1]
            here = here_room(pano.rooms, sample_depth(pano.depth, seg))
            keep = (
                int(shot.rng.integers(views // views_kept)) + np.arange(views_kept) * (views // views_kept)
            ) % views
            x = model_input(pano.rgb, pano.depth, size)[keep]
            xs.append(x.astype(np.float16))
            ys.append(panorama_labels(pano, house, size, here)[keep])
            house_of += [shot.house_id] * len(keep)
        return {"x": np.concatenate(xs), "labels": np.concatenate(ys), "house": np.array(house_of, np.int32)}

    return cached_arrays(cache_dir("segmenter") / f"data_{digest}.npz", render, cache)


def parameter_count(model: nn.Module) -> int:
    """Number of parameters in the model."""
    return sum(p.numel() for p in model.parameters())


def class_weights(labels: np.ndarray, n: int, cap: float = 10.0) -> torch.Tensor:
    """Inverse square-root frequency per class, normalised to 1 for the commonest, capped."""
    counts = np.bincount(labels[:, 0].ravel().astype(np.int64), minlength=n).astype(np.float64)
    w = np.sqrt(counts.max() / np.maximum(counts, 1.0))
    return torch.tensor(np.minimum(w, cap), dtype=torch.float32)


def fit(
    x: np.ndarray,
    labels: np.ndarray,
    config: dict,
    epochs: int,
    seed: int = SEED,
    batch: int = 32,
    lr: float = DEFAULT_LR,
    progress: Callable[[str], None] = lambda msg: None,
    init: SegmenterNet | None = None,
) -> SegmenterNet:
    """Fit a new model, or go on fitting `init` (its weights are changed in place)."""
    torch.manual_seed(seed)
    rng = np.random.default_rng(seed)
    model = init if init is not None else SegmenterNet(config["channels"], config["decoder"])
    # channels-last: a training step is about twice as fast on this CPU (as predict_maps reads it)
    model = model.float().to(memory_format=torch.channels_last)
    weights = class_weights(labels, len(CLASSES))
    x_all, y_all = torch.from_numpy(x), torch.from_numpy(labels)

    def batch_loss(idx: torch.Tensor) -> torch.Tensor:
        xb = x_all[idx].float()
        yb = y_all[idx].long()
        flip = torch.from_numpy(rng.random(len(idx)) < 0.5)
        xb[flip] = xb[flip].flip(3)
        yb[flip] = yb[flip].flip(3)
        gain = torch.empty(len(idx), 1, 1, 1).uniform_(0.8, 1.2)
        xb[:, :3] = (xb[:, :3] + 0.5) * gain - 0.5  # brightness jitter on the colour channels
        cls, room, same, colour = model(xb.contiguous(memory_format=torch.channels_last))
        loss = F.cross_entropy(cls, yb[:, 0], weight=weights)
        loss = loss + F.cross_entropy(room, yb[:, 1], ignore_index=-1)
        m = yb[:, 2] >= 0
        if m.any():
            loss = loss + F.binary_cross_entropy_with_logits(same[m], yb[:, 2][m].float())
        if (yb[:, 3] >= 0).any():
            loss = loss + 0.5 * F.cross_entropy(colour, yb[:, 3], ignore_index=-1)
        return loss

    def epoch_done(epoch: int, loss: float, seconds: float) -> None:
        progress(f"epoch {epoch + 1}/{epochs} loss {loss:.4f} ({seconds:.0f} s)")

    train_epochs(model, len(x), batch_loss, epochs=epochs, batch=batch, lr=lr, rng=rng, epoch_done=epoch_done)
    round_to_float16(model)
    return model


def iou_table(pred: np.ndarray, truth: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray]:
    """Per class IoU (nan where the class is neither predicted nor present) and pixel support."""
    k = truth.ravel().astype(np.int64) * n + pred.ravel().astype(np.int64)
    conf = np.bincount(k, minlength=n * n).reshape(n, n).astype(np.float64)
    tp = np.diag(conf)
    union = conf.sum(0) + conf.sum(1) - tp
    with np.errstate(invalid="ignore", divide="ignore"):
        iou = np.where(union > 0, tp / union, np.nan)
    return iou, conf.sum(1)


def evaluate_maps(maps: dict[str, np.ndarray], labels: np.ndarray) -> dict[str, Any]:
    """Per-class IoU of the class map, mean IoU over classes present, room-type / same-room / colour
    pixel accuracy where labelled."""
    iou, support = iou_table(maps["cls"], labels[:, 0], len(CLASSES))
    present = support > 0
    rt = labels[:, 1] >= 0
    room_pred = maps["room"].argmax(1)
    same = labels[:, 2] >= 0
    col = labels[:, 3] >= 0
    col_pred = maps["colour"].argmax(1)
    obj = labels[:, 0] >= 2
    return {
        "views": len(labels),
        "pixel_accuracy": round(float((maps["cls"] == labels[:, 0]).mean()), 3),
        "mean_iou": round(float(np.nanmean(iou[present])), 3),
        "object_mean_iou": round(float(np.nanmean(iou[2:][present[2:]])), 3),
        "room_type_accuracy": round(float((room_pred[rt] == labels[:, 1][rt]).mean()), 3),
        "same_room_accuracy": round(
            float(((maps["same"][same] >= 0.5) == (labels[:, 2][same] == 1)).mean()), 3
        ),
        "colour_accuracy_object_pixels": round(
            float((col_pred[col & obj] == labels[:, 3][col & obj]).mean()), 3
        ),
        "per_class_iou": {
            CLASSES[c]: {"iou": round(float(iou[c]), 3), "pixels": int(support[c])}
            for c in np.argsort(-support)
            if support[c] > 0
        },
    }


def save_weights(path: Path, model: SegmenterNet, config: dict) -> None:
    """Writes the model in float16 with the class, room and colour lists and its architecture."""
    save_half(
        path,
        model,
        FORMAT_VERSION,
        classes=list(CLASSES),
        rooms=list(ROOM_TYPES),
        colours=list(COLOUR_WORDS),
        config={
            "input_size": int(config["input_size"]),
            "channels": list(config["channels"]),
            "decoder": list(config["decoder"]),
        },
    )


def check_extra_houses(houses: Sequence[int]) -> None:
    """Refuse extra fitting houses that a split uses: the train houses are fitted anyway, and the
    evaluation splits' houses must stay unseen (val_seen and rxr_val_seen reuse train houses)."""
    from tsnav.dataset.build import SPLIT_SPECS

    for name, spec in SPLIT_SPECS.items():
        clash = sorted(set(houses) & set(spec.houses))
        if clash:
            raise ValueError(f"extra houses {clash[:5]} belong to the {name} split; pick seeds no split uses")


def parse_houses(text: str) -> tuple[int, ...]:
    """'5000-5239' or '5000' -> the house seeds."""
    first, dash, last = text.partition("-")
    try:
        lo, hi = int(first), int(last if dash else first)
    except ValueError:
        raise ValueError(f"houses must be a seed or a range like 5000-5239, got {text!r}") from None
    if hi < lo:
        raise ValueError(f"empty house range {text!r}")
    return tuple(range(lo, hi + 1))


def train_segmenter(
    out_dir: str | Path | None = None,
    epochs: int | None = None,
    per_house: int | None = None,
    threads: int = 1,
    progress: Callable[[str], None] = print,
    fit_houses: Sequence[int] = FIT_HOUSES,
    heldout_houses: Sequence[int] = HELDOUT_HOUSES,
    config: dict | None = None,
    cache: bool = True,
    command: str = "tsnav train segmenter",
    extra_houses: Sequence[int] = EXTRA_HOUSES,
    init: str | Path | None = None,
    lr: float | None = None,
) -> dict:
    """Render (or load cached) views of the train houses and the extra generated houses, fit (from the
    weights at `init` when given: the same data, more epochs), measure on held-out train houses, save the
    weights and card.json in out_dir."""
    check_extra_houses(extra_houses)  # before any rendering
    torch.set_num_threads(max(int(threads), 1))
    cfg = {**DEFAULT_CONFIG, **(config or {})}
    lr = DEFAULT_LR if lr is None else float(lr)
    start, before = None, None
    if init is not None:
        init = Path(init)
        start, ckpt = load_weights(init)
        cfg = {**cfg, **ckpt["config"]}  # the architecture and input size are the weights'
        card_before = init.parent / CARD_FILE
        before = json.loads(card_before.read_text()) if card_before.exists() else None
    epochs = DEFAULT_EPOCHS if epochs is None else int(epochs)
    per_house = DEFAULT_PER_HOUSE if per_house is None else int(per_house)
    out = Path(out_dir) if out_dir is not None else default_weights_path().parent
    t0 = time.time()

    def rendered(done: int, total: int) -> None:
        progress(f"rendered {done}/{total} houses ({time.time() - t0:.0f} s)")

    size = int(cfg["input_size"])
    tr = _fitting_views(fit_houses, extra_houses, per_house, size, rendered, cache)
    ho = render_dataset(heldout_houses, per_house, size, progress=rendered, cache=cache)
    t_data = time.time() - t0
    progress(f"{len(tr['x'])} fitting views, {len(ho['x'])} held-out views")
    t1 = time.time()
    model = fit(tr["x"], tr["labels"], cfg, epochs, lr=lr, progress=progress, init=start)
    t_fit = time.time() - t1
    held = evaluate_maps(predict_maps(model, ho["x"]), ho["labels"])
    progress(f"held-out: {json.dumps({k: v for k, v in held.items() if k != 'per_class_iou'})}")
    save_weights(out / WEIGHTS_FILE, model, cfg)
    recipe = {"epochs": epochs, "per_house": per_house, "threads": threads, "lr": lr, "init": init}
    recipe |= {
        "command": command,
        "before": before,
        "fit_s": t_fit,
        "render_s": t_data,
        "wall_s": time.time() - t0,
    }
    houses = {"fit": fit_houses, "extra": extra_houses, "heldout": heldout_houses}
    card = _card(cfg, model, out, recipe, houses, len(tr["x"]), len(ho["x"]), held)
    (out / CARD_FILE).write_text(json.dumps(card, indent=2) + "\n")
    (out / "README.md").write_text(card_readme(card))
    return card


def _fitting_views(
    fit_houses: Sequence[int],
    extra_houses: Sequence[int],
    per_house: int,
    size: int,
    rendered: Callable[[int, int], None],
    cache: bool,
) -> dict[str, np.ndarray]:
    """The train houses' views and the extra houses', rendered (or read from the cache) EXTRA_CHUNK
    houses at a time, so that more extra houses add to the renders already made."""
    parts = [render_dataset(fit_houses, per_house, size, progress=rendered, cache=cache)]
    for k in range(0, len(extra_houses), EXTRA_CHUNK):
        chunk = extra_houses[k : k + EXTRA_CHUNK]
        parts.append(render_dataset(chunk, per_house, size, progress=rendered, cache=cache))
    return {k: np.concatenate([p[k] for p in parts]) for k in parts[0]}


def _command_line(recipe: dict[str, Any], extra_houses: Sequence[int]) -> str:
    """The command that reproduces the fit: the given one with every setting that is not the default."""
    epochs, per_house, threads, lr, init = (
        recipe[k] for k in ("epochs", "per_house", "threads", "lr", "init")
    )
    return (
        recipe["command"]
        + (f" --epochs {epochs}" if epochs != DEFAULT_EPOCHS else "")
        + (f" --per-house {per_house}" if per_house != DEFAULT_PER_HOUSE else "")
        + (f" --threads {threads}" if threads != 1 else "")
        + (
            f" --extra-houses {min(extra_houses)}-{max(extra_houses)}"
            if extra_houses and tuple(extra_houses) != EXTRA_HOUSES
            else ""
        )
        + (
            f" --init {init} --lr {lr:g}"
            if init is not None
            else (f" --lr {lr:g}" if lr != DEFAULT_LR else "")
        )
    )


def _card(
    cfg: dict,
    model: SegmenterNet,
    out: Path,
    recipe: dict[str, Any],
    houses: dict[str, Sequence[int]],
    fit_views: int,
    heldout_views: int,
    held: dict[str, Any],
) -> dict[str, Any]:
    """card.json: what the weights are, what they were fitted on and how, and the held-out figures."""
    size = int(cfg["input_size"])
    epochs, per_house, threads, lr, init = (
        recipe[k] for k in ("epochs", "per_house", "threads", "lr", "init")
    )
    fit_houses, extra_houses, heldout_houses = houses["fit"], houses["extra"], houses["heldout"]
    card = {
        "describer": "segmenter",
        "format": FORMAT_VERSION,
        "reading": READING,
        "command": _command_line(recipe, extra_houses),
        "architecture": (
            f"U-Net-like CNN: conv3x3+BN+ReLU stem {cfg['channels'][0]} at full resolution, four stride-2 "
            f"stages {list(cfg['channels'][1:])} (two convs each; the last adds a linear map of its global "
            f"average), three decoder convs {list(cfg['decoder'])} with nearest upsampling and skips, a 1x1 "
            "head at half resolution upsampled bilinearly: class, room type, same room, colour"
        ),
        "input": (
            f"per view, {size}x{size}: RGB (cv2.INTER_AREA) - 0.5; depth / 10, horizontal distance / 10, "
            "height above the floor / 3 (from depth and the 1.25 m, 90-degree camera), the row's elevation"
        ),
        "config": {"input_size": size, "channels": list(cfg["channels"]), "decoder": list(cfg["decoder"])},
        "parameters": parameter_count(model),
        "weights_bytes": (out / WEIGHTS_FILE).stat().st_size,
        "classes": list(CLASSES),
        "rooms": list(ROOM_TYPES),
        "colours": list(COLOUR_WORDS),
        "labels": {
            "class": "0 nothing (door frames, no geometry), 1 room structure (floor, wall, ceiling), 2+ the "
            "object's catalogue category; from the sim's 128x128 segmentation subsampled to the input size",
            "room_type": "type of the room the pixel's surface or object belongs to (ignored where none)",
            "same_room": "the pixel's room is the one whose floor lies within 1.5 m around the agent",
            "colour": "the object's colour word (object pixels only)",
        },
        "data": {
            "fit_houses": [min(fit_houses), max(fit_houses)],
            "extra_houses": [min(extra_houses), max(extra_houses)] if extra_houses else [],
            "extra_note": "the same generator, seeds no split uses: none is an evaluation house",
            "heldout_houses": [min(heldout_houses), max(heldout_houses)],
            "poses": "nav-graph nodes, uniform random heading (seed [0, house, 5])",
            "panoramas_per_house": per_house,
            "views_per_panorama": VIEWS_KEPT,
            "fit_views": fit_views,
            "heldout_views": heldout_views,
            "seed": SEED,
        },
        "training": {
            "epochs": epochs,
            "optimiser": f"AdamW lr {lr:g} one-cycle, weight decay 1e-4, batch 32",
            "init": None if init is None else init_record(init.name, recipe["before"]),
            "loss": "CE class (inverse-sqrt-frequency weights capped at 10) + CE room type + BCE same room "
            "+ 0.5 CE colour",
            "augmentation": "horizontal flip, brightness x0.8-1.2",
            "threads": threads,
            "machine": f"{platform.machine()} {os.cpu_count()}-core CPU (shared), torch {torch.__version__}",
            "render_s": round(recipe["render_s"], 1),
            "fit_s": round(recipe["fit_s"], 1),
            "wall_s": round(recipe["wall_s"], 1),
        },
        "heldout_train_houses": held,
        "licence": "Apache-2.0 (as the project); trained here on renders of the project's generated houses",
    }
    return card


def init_record(weights: str, before: dict | None) -> dict:
    """What a fit went on from: the earlier card's command, epochs, time and extra houses, and what that
    one went on from in turn, so the card holds every step that made the weights."""
    if before is None:
        return {"weights": weights, "command": None}
    t = before.get("training", {})
    return {
        "weights": weights,
        "command": before.get("command"),
        "extra_houses": before.get("data", {}).get("extra_houses"),
        "epochs": t.get("epochs"),
        "wall_s": t.get("wall_s"),
        "init": t.get("init"),
    }


def _chain(step: dict | None) -> str:
    """', made by `CMD` (N epochs, M minutes; extra houses A-B), itself from …' for the README."""
    if not step or not step.get("command"):
        return ""
    houses = step.get("extra_houses")
    about = [f"{step['epochs']} epochs"] if step.get("epochs") else []
    if step.get("wall_s"):
        about.append(f"{step['wall_s'] / 60:.0f} minutes")
    if houses:
        about.append(f"extra houses {houses[0]}-{houses[1]}")
    text = f", made by `{step['command']}` ({'; '.join(about)})"
    inner = _chain(step.get("init"))
    return text + (f"; that went on from `{step['init']['weights']}`{inner}" if inner else "")


def card_readme(card: dict) -> str:
    """The model card as markdown (README.md next to the weights), from card.json."""
    held, seen = card.get("heldout_train_houses", {}), card.get("val_seen_houses", {})
    d, t = card["data"], card["training"]
    lines = [
        "# segmenter weights: model card",
        "",
        "The `segmenter` describer's per-pixel model (services/perception/segmenter.py). It sees only the",
        "panorama's RGB and depth; the simulator's segmentation is used for training labels only.",
        "Generated from card.json by `tsnav train segmenter` (and `--evaluate-val-seen --record`).",
        "",
        f"- **Files**: `{WEIGHTS_FILE}` (float16 state_dict, {card['weights_bytes']:,} bytes, "
        f"{card['parameters']:,} parameters), `card.json` (everything below, machine-readable).",
        "- **Group reader**: `groups.pt` names each object group these weights find again; it is fitted on",
        "  their outputs by `tsnav train groups`, and its card is `groups.md`.",
        f"- **Architecture**: {card['architecture']}.",
        f"- **Input**: {card['input']}.",
        f"- **Reading**: {card.get('reading', 'each view once')}; the metrics below are of this reading.",
        f"- **Classes** ({len(card['classes'])}): `nothing` (door frames, no geometry), `structure` (floor, "
        "walls, ceiling), and the 51 catalogue categories; plus per pixel the room type "
        f"({', '.join(card['rooms'])}), whether that room is the agent's, and an object's colour word "
        f"({', '.join(card['colours'])}).",
        f"- **Data**: train houses {d['fit_houses'][0]}-{d['fit_houses'][1]} fitted"
        + (
            f" with generated houses {d['extra_houses'][0]}-{d['extra_houses'][1]} ({d['extra_note']})"
            if d.get("extra_houses")
            else ""
        )
        + f", train houses {d['heldout_houses'][0]}-{d['heldout_houses'][1]} held out; {d['poses']}; up to "
        f"{d['panoramas_per_house']} panoramas per house, {d['views_per_panorama']} of the 12 views each "
        f"({d['fit_views']} fitting views, {d['heldout_views']} held-out views). No val_unseen or test house "
        "(2000-2009, 3000-3009) was rendered for training or any choice.",
        f"- **Labels**: {'; '.join(f'{k}: {v}' for k, v in card['labels'].items())}.",
        f"- **Training**: `{card['command']}`; {t['epochs']} epochs, {t['optimiser']}; loss {t['loss']}; "
        f"augmentation {t['augmentation']}; {t['threads']} thread on {t['machine']}: rendering "
        f"{t['render_s']:.0f} s, fitting {t['fit_s']:.0f} s, {t['wall_s'] / 60:.0f} minutes in all"
        + (f" ({t['render_note']})" if t.get("render_note") else "")
        + (f"; fitting went on from `{t['init']['weights']}`{_chain(t['init'])}" if t.get("init") else "")
        + ".",
        f"- **Licence**: {card['licence']}.",
        "",
        "## Measured",
        "",
        "Pixel metrics at the input resolution. `val_seen houses` are train houses (1000-1019, the houses",
        "val_seen's episodes use) rendered at poses drawn with another seed than training's; `held-out",
        "train houses` (1036-1039) were never fitted.",
        "",
        "| metric | held-out train houses | val_seen houses |",
        "|---|---|---|",
    ]
    for key in (
        "views",
        "pixel_accuracy",
        "mean_iou",
        "object_mean_iou",
        "room_type_accuracy",
        "same_room_accuracy",
        "colour_accuracy_object_pixels",
    ):
        lines.append(f"| {key.replace('_', ' ')} | {held.get(key, '-')} | {seen.get(key, '-')} |")
    lines += ["", "Per-class IoU (pixels of the class in the truth), commonest first:", ""]
    lines += [
        "| class | held-out IoU | held-out pixels | val_seen IoU | val_seen pixels |",
        "|---|---|---|---|---|",
    ]
    per_h, per_s = held.get("per_class_iou", {}), seen.get("per_class_iou", {})
    for c in sorted(set(per_h) | set(per_s), key=lambda c: -per_s.get(c, per_h.get(c, {})).get("pixels", 0)):
        h, v = per_h.get(c, {}), per_s.get(c, {})
        lines.append(
            f"| {c} | {h.get('iou', '-')} | {h.get('pixels', 0)} | {v.get('iou', '-')} | {v.get('pixels', 0)} |"
        )
    absent = [c for c in card["classes"] if c not in per_h and c not in per_s]
    if absent:
        lines += ["", f"Classes with no pixel in either set: {', '.join(absent)}."]
    return "\n".join(lines) + "\n"


def evaluate_segmenter(
    houses: Sequence[int],
    per_house: int = 5,
    weights: str | Path | None = None,
    seed: int = 1,
    progress: Callable[[str], None] = lambda msg: None,
) -> dict:
    """The maps' metrics on renders of `houses` at poses drawn with another seed than training's."""
    seg = Segmenter(weights, groups=False)  # pixel metrics: the group reader plays no part
    data = render_dataset(
        houses,
        per_house,
        seg.input_size,
        seed=seed,
        progress=lambda d, t: progress(f"rendered {d}/{t} houses"),
    )
    out = evaluate_maps(predict_maps(seg.model, data["x"]), data["labels"])
    out.update(houses=[min(houses), max(houses)], panoramas_per_house=per_house, pose_seed=seed)
    return out


def main(argv: Sequence[str] | None = None) -> int:
    """Command line: trains the shipped weights and/or measures them on val_seen; returns the exit code."""
    ap = argparse.ArgumentParser(
        prog="python -m tsnav.training.segmenter", description=__doc__.split("\n")[0]
    )
    ap.add_argument("--train", action="store_true", help="train and save the shipped weights and card")
    ap.add_argument("--evaluate-val-seen", action="store_true", help="measure on val_seen-house renders")
    ap.add_argument("--epochs", type=int, default=None)
    ap.add_argument("--per-house", type=int, default=None)
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--init", default=None, help="go on fitting these weights (same data, more epochs)")
    ap.add_argument("--lr", type=float, default=None, help=f"peak learning rate (default {DEFAULT_LR:g})")
    ap.add_argument("--out", default=None, help="output folder (default: the package's segmenter_weights/)")
    ap.add_argument(
        "--extra-houses",
        default=None,
        help="generated houses to fit on too, e.g. 5000-5359 (default 5000-5239)",
    )
    ap.add_argument(
        "--record",
        action="store_true",
        help="store the val_seen metrics, and the held-out ones measured again, in card.json",
    )
    args = ap.parse_args(argv)
    if not (args.train or args.evaluate_val_seen):
        ap.error("nothing to do: give --train and/or --evaluate-val-seen")
    try:
        extra = parse_houses(args.extra_houses) if args.extra_houses else EXTRA_HOUSES
        check_extra_houses(extra)
    except ValueError as e:
        ap.error(f"--extra-houses: {e}")
    torch.set_num_threads(max(args.threads, 1))
    out = Path(args.out) if args.out else default_weights_path().parent
    if args.train:
        train_segmenter(
            out,
            args.epochs,
            args.per_house,
            args.threads,
            progress=lambda m: print(m, flush=True),
            init=args.init,
            lr=args.lr,
            extra_houses=extra,
        )
    if args.evaluate_val_seen:
        res = evaluate_segmenter(VAL_SEEN_HOUSES, 5, out / WEIGHTS_FILE, progress=print)
        print(json.dumps({k: v for k, v in res.items() if k != "per_class_iou"}, indent=2))
        if args.record:
            card_path = out / CARD_FILE
            card = json.loads(card_path.read_text())
            card["val_seen_houses"] = res
            card["val_seen_command"] = "python -m tsnav.training.segmenter --evaluate-val-seen --record"
            # the held-out metrics again too, so both are of the reading the service uses now
            d = card["data"]
            held = range(d["heldout_houses"][0], d["heldout_houses"][1] + 1)
            again = evaluate_segmenter(
                held, d["panoramas_per_house"], out / WEIGHTS_FILE, seed=SEED, progress=print
            )
            card["heldout_train_houses"] = {
                k: v for k, v in again.items() if k not in ("houses", "pose_seed")
            }
            card["reading"] = READING
            card_path.write_text(json.dumps(card, indent=2) + "\n")
            (out / "README.md").write_text(card_readme(card))
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""Fitting the segmenter's group reader (services/perception/group_reader.py): `tsnav train groups`.

Panoramas are rendered at nav-graph nodes of generated houses that no split uses and the shipped
segmenter was not fitted on (5240-5479 by default), so the groups it finds there are as unsure as on an
unseen house. The segmenter reads each one as the describer does (mirrored too), finds the object
groups towards each of the 12 view centres, and each group is labelled with the class most of its
pixels really show in the sim's segmentation, room structure and nothing included. A small network
then learns those labels from the groups' features. It is chosen on, and reported for, the held-out
train houses 1036-1039, which no model is fitted on.
"""

from __future__ import annotations

import hashlib
import json
import math
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch.nn import functional as F

from tsnav.services.perception import segmenter as S
from tsnav.services.perception.checkpoints import save_half
from tsnav.services.perception.group_reader import (
    FORMAT_VERSION,
    READER_CARD_FILE,
    READER_FILE,
    READER_README_FILE,
    GroupNet,
    GroupReader,
    feature_count,
    file_digest,
    group_features,
)
from tsnav.training.common import HELDOUT_HOUSES, cache_dir, cached_arrays, panoramas_at_nodes, train_epochs
from tsnav.training.segmenter import panorama_labels

HOUSES = tuple(range(5240, 5480))  # generated, no split's and not the shipped segmenter's (5000-5239)
PER_HOUSE = 10
HELDOUT_PER_HOUSE = 20
EPOCHS = 30
LR = 2e-3
BATCH = 256
NEAR = 2.0  # metres: groups this close decide a stop ("the bed is within 2 m")
SEED = 0


def view_centres(views: int) -> list[float]:
    """Each view's centre, radians clockwise from ahead, in (-pi, pi]: the headings groups are read at."""
    return [math.remainder(2 * math.pi * k / views, 2 * math.pi) for k in range(views)]


def group_examples(
    houses: Sequence[int],
    per_house: int,
    segmenter: S.Segmenter,
    seed: int = SEED,
    progress: Callable[[int, int], None] = lambda done, total: None,
    cache: bool = True,
) -> dict[str, np.ndarray]:
    """Every object group the segmenter finds towards each view centre of `per_house` panoramas per
    house: features X (N, F), the class most of its pixels show y (N,), the class the pixels named
    it by pixels_said (N,), its median distance (N,) and house (N,)."""
    digest = file_digest(segmenter.weights)
    key = [list(houses), per_house, seed, segmenter.mirror, digest, list(S.CLASSES), "groups-v1"]
    name = hashlib.sha1(json.dumps(key).encode()).hexdigest()[:16]

    def build() -> dict[str, np.ndarray]:
        rows: dict[str, list[Any]] = {"X": [], "y": [], "pixels_said": [], "distance": [], "house": []}
        shots = panoramas_at_nodes(houses, per_house, lambda h: [seed, h, 9], True, True, progress)
        for shot in shots:
            pano, house = shot.panorama, shot.house
            maps = segmenter.segment(pano.rgb, pano.depth, probs=True)
            truth = panorama_labels(pano, house, maps.cls.shape[1], None)[:, 0].ravel()
            for heading in view_centres(len(maps.cls)):
                for c, pixels, _ in S._pixel_groups(maps, S._near(maps, heading), S._min_pixels(maps)):
                    rows["X"].append(group_features(maps, pixels))
                    rows["y"].append(int(np.bincount(truth[pixels], minlength=len(S.CLASSES)).argmax()))
                    rows["pixels_said"].append(c)
                    rows["distance"].append(float(np.median(maps.dist.ravel()[pixels])))
                    rows["house"].append(shot.house_id)
        features = feature_count(len(S.CLASSES), len(S.ROOM_TYPES), len(S.COLOUR_WORDS))
        return {
            "X": np.array(rows["X"], np.float32).reshape(-1, features),
            "y": np.array(rows["y"], np.int16),
            "pixels_said": np.array(rows["pixels_said"], np.int16),
            "distance": np.array(rows["distance"], np.float32),
            "house": np.array(rows["house"], np.int32),
        }

    return cached_arrays(cache_dir("groups") / f"groups_{name}.npz", build, cache)


def fit_reader(
    data: dict[str, np.ndarray], epochs: int = EPOCHS, lr: float = LR, seed: int = SEED
) -> GroupNet:
    """A GroupNet fitted to the groups' labels, its standardisation taken from their features."""
    torch.manual_seed(seed)
    x = torch.from_numpy(data["X"])
    y = torch.from_numpy(data["y"].astype(np.int64))
    model = GroupNet(x.shape[1], len(S.CLASSES))
    model.mean.copy_(x.mean(0))
    model.scale.copy_(x.std(0) + 1e-3)
    train_epochs(
        model,
        len(x),
        lambda idx: F.cross_entropy(model(x[idx]), y[idx]),
        epochs=epochs,
        batch=BATCH,
        lr=lr,
        rng=np.random.default_rng(seed),
        weight_decay=1e-3,
    )
    return model


def evaluate_reader(reader: GroupReader, data: dict[str, np.ndarray]) -> dict[str, Any]:
    """How often a group is named by the class most of its pixels show, by the per-pixel classes and by
    the reader, over all groups and over those within NEAR; and the share of near groups that show
    only room structure or nothing, and the share the reader drops."""
    said = reader(data["X"]).argmax(1)
    y, pixels_said, near = data["y"], data["pixels_said"], data["distance"] <= NEAR
    return {
        "groups": len(y),
        "accuracy_pixels": round(float(np.mean(pixels_said == y)), 3),
        "accuracy_reader": round(float(np.mean(said == y)), 3),
        "near_groups": int(near.sum()),
        "near_accuracy_pixels": round(float(np.mean(pixels_said[near] == y[near])), 3),
        "near_accuracy_reader": round(float(np.mean(said[near] == y[near])), 3),
        "near_structure_or_nothing": round(float(np.mean(y[near] < 2)), 3),
        "near_dropped_by_reader": round(float(np.mean(said[near] < 2)), 3),
    }


def train_group_reader(
    out_dir: str | Path | None = None,
    weights: str | Path | None = None,
    houses: Sequence[int] = HOUSES,
    per_house: int = PER_HOUSE,
    epochs: int = EPOCHS,
    threads: int = 1,
    heldout_per_house: int = HELDOUT_PER_HOUSE,
    progress: Callable[[str], None] = lambda msg: None,
    cache: bool = True,
) -> dict[str, Any]:
    """Render, fit, and write groups.pt and its card to `out_dir` (default: beside the segmenter
    `weights`, the package's by default); the reader is fitted on those weights' outputs, and the
    segmenter reads it from beside them."""
    torch.set_num_threads(max(int(threads), 1))
    weights = Path(weights) if weights is not None else S.default_weights_path()
    out = Path(out_dir) if out_dir is not None else weights.parent
    segmenter = S.Segmenter(weights, groups=False)
    t0 = time.perf_counter()
    fit = group_examples(
        houses, per_house, segmenter, progress=lambda d, n: progress(f"rendering houses {d}/{n}"), cache=cache
    )
    held = group_examples(
        HELDOUT_HOUSES,
        heldout_per_house,
        segmenter,
        progress=lambda d, n: progress(f"held-out {d}/{n}"),
        cache=cache,
    )
    rendered = time.perf_counter()
    progress("fitting")
    model = fit_reader(fit, epochs)
    fitted = time.perf_counter()
    save_half(
        out / READER_FILE,
        model,
        FORMAT_VERSION,
        classes=list(S.CLASSES),
        features=int(fit["X"].shape[1]),
        segmenter_sha256=file_digest(weights),
    )
    card = {
        "model": "group reader: an MLP over each object group's features (two hidden layers of "
        f"{model.net[0].out_features}, dropout 0.2)",
        "format": FORMAT_VERSION,
        "features": "mean class probabilities and their logs; log pixels, median distance; 5th/50th/95th "
        "percentiles of height, of the offset across and of the distance along the group's bearing; mean "
        "same-room, room-type and colour probabilities",
        "labels": "the class most of the group's pixels show in the sim's segmentation (nothing and room "
        "structure included), at the segmenter's input size",
        "segmenter_sha256": file_digest(weights),
        "fit_houses": [min(houses), max(houses)],
        "fit_note": "generated houses no split uses, none the segmenter weights were fitted on",
        "panoramas_per_house": per_house,
        "fit_groups": len(fit["y"]),
        "epochs": epochs,
        "optimiser": f"AdamW lr {LR} one-cycle, weight decay 1e-3, batch {BATCH}",
        "command": f"tsnav train groups --houses {min(houses)}-{max(houses)} --per-house {per_house} "
        f"--epochs {epochs} --threads {threads}",
        "machine": "x86_64 2-core CPU (shared), torch " + torch.__version__,
        "render_s": round(rendered - t0, 1),
        "fit_s": round(fitted - rendered, 1),
        "heldout_train_houses": {
            "houses": [min(HELDOUT_HOUSES), max(HELDOUT_HOUSES)],
            "panoramas_per_house": heldout_per_house,
            **evaluate_reader(GroupReader(out / READER_FILE, weights), held),
        },
        "licence": "Apache-2.0 (as the project); fitted here on renders of the project's generated houses",
    }
    (out / READER_CARD_FILE).write_text(json.dumps(card, indent=2) + "\n")
    (out / READER_README_FILE).write_text(reader_readme(card))
    return card


def reader_readme(card: dict[str, Any]) -> str:
    """The group reader's card as markdown (groups.md beside the weights), from groups_card.json."""
    held = card["heldout_train_houses"]
    rows = [
        ("groups", "groups", "-"),
        ("named by the class most of their pixels show", "accuracy_pixels", "accuracy_reader"),
        ("of those within 2 m", "near_accuracy_pixels", "near_accuracy_reader"),
    ]
    lines = [
        "# segmenter group reader: model card",
        "",
        "The second look of the `segmenter` describer (services/perception/group_reader.py): it names each",
        "object group the per-pixel model finds again, from the group as a whole, or drops it as wall or",
        "nothing. It sees only the segmenter's outputs over the panorama's RGB-D; the simulator's",
        "segmentation gave the training labels only. Generated from groups_card.json by `tsnav train groups`.",
        "",
        f"- **Files**: `{READER_FILE}` (float16 state_dict), `{READER_CARD_FILE}` (everything below).",
        f"- **Model**: {card['model']}.",
        f"- **Features**: {card['features']}.",
        f"- **Labels**: {card['labels']}.",
        f"- **Bound to**: the segmenter weights with SHA-256 `{card['segmenter_sha256'][:16]}…` (a reader "
        "fitted on other weights is refused).",
        f"- **Data**: generated houses {card['fit_houses'][0]}-{card['fit_houses'][1]} ({card['fit_note']}), "
        f"{card['panoramas_per_house']} panoramas each at nav-graph nodes, the groups towards each of the 12 "
        f"view centres: {card['fit_groups']:,} groups.",
        f"- **Training**: `{card['command']}`; {card['epochs']} epochs, {card['optimiser']}; on "
        f"{card['machine']}: rendering {card['render_s']:.0f} s, fitting {card['fit_s']:.0f} s.",
        f"- **Licence**: {card['licence']}.",
        "",
        "## Measured",
        "",
        f"On the held-out train houses {held['houses'][0]}-{held['houses'][1]} (never fitted by either model), "
        f"{held['panoramas_per_house']} panoramas each:",
        "",
        "| | the per-pixel classes | the group reader |",
        "|---|---|---|",
        *(f"| {label} | {held[a]} | {held.get(b, '-')} |" for label, a, b in rows),
        "",
        f"Of the groups within 2 m, {held['near_structure_or_nothing']} show only room structure or nothing;"
        f" the reader drops {held['near_dropped_by_reader']} of all near groups as such.",
    ]
    return "\n".join(lines) + "\n"

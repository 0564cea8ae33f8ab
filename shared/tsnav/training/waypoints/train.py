"""Training the learned (CWP-style) waypoint predictor, and evaluating it with CWP's metrics.

Data: panoramas at nav-graph nodes of the *train* houses (tsnav.dataset.build.SPLIT_SPECS["train"],
1000-1039), rendered with data.iter_samples. Houses 1000-1035 train the model; 1036-1039 are held out
for choosing the checkpoint, the activation and the NMS threshold. val_unseen / test houses are never
used for any choice; `evaluate` only reports on them.

Targets follow CWP: every ground-truth neighbour becomes a cell (nearest of 120 angle bins, distance
index int(d / 0.25) - 1, the farther one if two share an angle bin), the binary map is Gaussian-smoothed
(sigma 1 angle bin, 2 distance bins, wrapping in angle), max-normalised to a peak of 10, and cells past
the first blocked 0.25 m step along each of the 120 headings (data.free_steps) are zeroed. Samples
whose peak is under 7.5 after masking are dropped. The loss is MSE between logits and targets, AdamW.

Every training panorama is also augmented exactly: rolling the 12 views by k rotates the agent by
k * 30 deg (targets roll by 10k angle bins), and mirroring each view left-right while reversing the
view order mirrors the world (targets' angle bin b -> -b).

The rendered dataset is cached as a compressed .npz under $TSNAV_CACHE_DIR (default
~/.cache/tsnav/waypoints), keyed by DATASET_TAG and the sampling parameters.

CLI: `python -m tsnav.training.waypoints.train [--epochs N] [--per-house N] ...`, or
`tsnav train waypoints` once the CLI wires it to `main`. `--evaluate` reports a weights file on
val_unseen instead of training.
"""

from __future__ import annotations

import argparse
import json
import math
import platform
import shlex
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import torch
from scipy.ndimage import gaussian_filter

from tsnav.dataset.build import SPLIT_SPECS
from tsnav.services.perception.waypoints.base import (
    ANGLE_BINS,
    DISTANCE_BINS,
    DISTANCE_STEP,
    Waypoint,
    angle_bin,
    bin_heading,
)
from tsnav.services.perception.waypoints.learned import (
    DEFAULT_CONFIG,
    VIEWS,
    WEIGHTS_FILE,
    CWPSmall,
    LearnedPredictor,
    activate,
    load_checkpoint,
    nms,
    parameter_count,
    preprocess_depth,
    preprocess_rgb,
    save_checkpoint,
)
from tsnav.training.common import FIT_HOUSES, HELDOUT_HOUSES, cache_dir, train_epochs
from tsnav.training.waypoints import data
from tsnav.training.waypoints.metrics import mean_metrics, panorama_metrics

DATASET_TAG = "cwp-targets-v1"  # bump when the targets or the stored arrays change
TARGET_PEAK = 10.0
MIN_PEAK = 7.5
SIGMA = (1.0, 2.0)  # angle bins, distance bins

VAL_HOUSES: tuple[int, ...] = tuple(SPLIT_SPECS["val_unseen"].houses)

DEFAULTS: dict[str, Any] = {
    "epochs": 10,
    "per_house": 64,  # at most this many distinct nodes per house and pass (houses have ~20-60)
    "seeds": (0, 1),  # rendering passes over the fit houses: each a fresh heading per node
    "holdout_seed": 0,
    "batch_size": 32,
    "lr": 2e-3,
    "weight_decay": 0.01,
    "seed": 0,
}

Progress = Callable[[str, int, int], None]


def _quiet(stage: str, done: int, total: int) -> None:
    pass


def default_out_dir() -> Path:
    """The package's weights/ folder, where training writes by default."""
    return Path(__file__).resolve().parent / "weights"


# ----------------------------------------------------------------------------------------------- targets


def cwp_binary(gt: np.ndarray) -> np.ndarray:
    """(120, 12) binary map: each ground-truth waypoint at its nearest angle bin, distance int(d/0.25)-1;
    at most one per angle bin, the farther."""
    out = np.zeros((ANGLE_BINS, DISTANCE_BINS), dtype=np.float32)
    far = np.full(ANGLE_BINS, -1)
    for heading, dist in np.asarray(gt, dtype=np.float64).reshape(-1, 2):
        k = int(dist / DISTANCE_STEP) - 1
        if not 0 <= k < DISTANCE_BINS:
            continue
        a = angle_bin(float(heading))
        far[a] = max(far[a], k)
    rows = np.nonzero(far >= 0)[0]
    out[rows, far[rows]] = 1.0
    return out


def obstacle_mask(free: np.ndarray) -> np.ndarray:
    """(120, 12) bool, True past the first blocked step: cell k ((k+1) * 0.25 m) needs k + 1 free steps."""
    k = np.arange(DISTANCE_BINS)[None, :]
    return k >= np.asarray(free).reshape(-1, 1)


def cwp_target(gt: np.ndarray, free: np.ndarray) -> tuple[np.ndarray, float]:
    """CWP's regression target (120, 12) and its peak after the obstacle mask."""
    binary = cwp_binary(gt)
    if not binary.any():
        return np.zeros_like(binary), 0.0
    smooth = gaussian_filter(binary, sigma=SIGMA, mode=("wrap", "constant"))
    smooth = smooth / smooth.max() * TARGET_PEAK
    smooth[obstacle_mask(free)] = 0.0
    return smooth.astype(np.float32), float(smooth.max())


def free_per_bin(world, xy: np.ndarray, heading: float) -> np.ndarray:
    """data.free_steps along each of the 120 clockwise-relative headings (world heading = agent - rel)."""
    return np.array(
        [data.free_steps(world, xy, heading - b * 2 * math.pi / ANGLE_BINS) for b in range(ANGLE_BINS)],
        dtype=np.int8,
    )


# ----------------------------------------------------------------------------------------------- dataset


def build_dataset(
    houses: Sequence[int],
    per_house: int,
    seed: int,
    input_size: int = DEFAULT_CONFIG["input_size"],
    use_rgb: bool = False,
    rgb_input_size: int = DEFAULT_CONFIG["rgb_input_size"],
    progress: Progress = _quiet,
) -> dict[str, np.ndarray]:
    """Renders panoramas at nav-graph nodes (data.iter_samples) and builds CWP targets for each.

    Returns arrays: depth (N, 12, 2, s, s) float16 (preprocessed as the predictor does), optionally rgb
    (N, 12, r, r, 3) uint8 (block-pooled), target (N, 120, 12) float16, peak (N,), free (N, 120) int8,
    gt (M, 2) with gt_count (N,) (the ground truth of sample i is the next gt_count[i] rows), house,
    node, heading (N,). Nothing is dropped here; `keep = peak >= MIN_PEAK` selects training samples.
    """
    cols: dict[str, list] = {k: [] for k in ("depth", "rgb", "target", "peak", "free", "gt", "gt_count")}
    cols.update(house=[], node=[], heading=[])
    houses = tuple(houses)
    for s in data.iter_samples(houses, per_house, seed, progress=lambda d, t: progress("render", d, t)):
        free = free_per_bin(s.world, s.xy, s.heading)
        target, peak = cwp_target(s.gt, free)
        cols["depth"].append(preprocess_depth(s.depth, input_size).astype(np.float16))
        if use_rgb:
            pooled = preprocess_rgb(s.rgb, rgb_input_size).transpose(0, 2, 3, 1) * 255.0
            cols["rgb"].append(np.round(pooled).astype(np.uint8))
        cols["target"].append(target.astype(np.float16))
        cols["peak"].append(peak)
        cols["free"].append(free)
        cols["gt"].append(np.asarray(s.gt, dtype=np.float32).reshape(-1, 2))
        cols["gt_count"].append(len(s.gt))
        cols["house"].append(s.house)
        cols["node"].append(s.node)
        cols["heading"].append(s.heading)
    n = len(cols["depth"])
    s_ = input_size
    out = {
        "depth": np.stack(cols["depth"]) if n else np.zeros((0, VIEWS, 2, s_, s_), np.float16),
        "target": np.stack(cols["target"]) if n else np.zeros((0, ANGLE_BINS, DISTANCE_BINS), np.float16),
        "peak": np.array(cols["peak"], dtype=np.float32),
        "free": np.stack(cols["free"]) if n else np.zeros((0, ANGLE_BINS), np.int8),
        "gt": np.concatenate(cols["gt"]) if n else np.zeros((0, 2), np.float32),
        "gt_count": np.array(cols["gt_count"], dtype=np.int16),
        "house": np.array(cols["house"], dtype=np.int32),
        "node": np.array(cols["node"], dtype=np.int32),
        "heading": np.array(cols["heading"], dtype=np.float64),
    }
    if use_rgb:
        out["rgb"] = np.stack(cols["rgb"])
    return out


def dataset_key(houses: Sequence[int], per_house: int, seed: int, input_size: int, use_rgb: bool) -> str:
    """The cache file stem of a dataset: dataset and generator versions and every parameter that shapes it."""
    from tsnav.dataset.episodes import DATASET_NAME, DATASET_VERSION
    from tsnav.world.generator import GENERATOR_VERSION

    h = tuple(houses)
    rgb = "_rgb" if use_rgb else ""
    return (
        f"{DATASET_TAG}_{DATASET_NAME}-{DATASET_VERSION}_gen{GENERATOR_VERSION}_h{h[0]}-{h[-1]}n{len(h)}"
        f"_ph{per_house}_s{seed}_in{input_size}{rgb}"
    )


def cached_dataset(
    houses: Sequence[int],
    per_house: int,
    seed: int,
    input_size: int = DEFAULT_CONFIG["input_size"],
    use_rgb: bool = False,
    directory: Path | None = None,
    progress: Progress = _quiet,
) -> tuple[dict[str, np.ndarray], Path, bool]:
    """build_dataset, cached as a compressed .npz; returns (arrays, path, whether it came from the cache)."""
    directory = Path(directory) if directory is not None else cache_dir("waypoints")
    path = directory / f"{dataset_key(houses, per_house, seed, input_size, use_rgb)}.npz"
    if path.is_file():
        with np.load(path) as z:
            return {k: z[k] for k in z.files}, path, True
    ds = build_dataset(houses, per_house, seed, input_size, use_rgb, progress=progress)
    directory.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".tmp.npz")
    np.savez_compressed(tmp, **ds)
    tmp.replace(path)
    return ds, path, False


def concat(parts: Sequence[dict[str, np.ndarray]]) -> dict[str, np.ndarray]:
    """Datasets joined sample-wise, key by key."""
    return {k: np.concatenate([p[k] for p in parts]) for k in parts[0]}


def select(ds: dict[str, np.ndarray], keep: np.ndarray) -> dict[str, np.ndarray]:
    """Samples where `keep` is True (keeps the ragged gt rows consistent)."""
    starts = np.concatenate([[0], np.cumsum(ds["gt_count"])])
    rows = np.concatenate(
        [np.arange(starts[i], starts[i + 1]) for i in np.nonzero(keep)[0]] + [np.zeros(0, int)]
    )
    out = {k: v[keep] for k, v in ds.items() if k != "gt"}
    out["gt"] = ds["gt"][rows]
    return out


def gt_list(ds: dict[str, np.ndarray]) -> list[np.ndarray]:
    """The ragged ground truth split back into one (K, 2) array per sample."""
    return np.split(ds["gt"].astype(np.float64), np.cumsum(ds["gt_count"])[:-1])


# ---------------------------------------------------------------------------------------------- training


def augment(
    depth: torch.Tensor, target: torch.Tensor, rng: np.random.Generator, rgb: torch.Tensor | None = None
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor | None]:
    """Exact panorama symmetries per sample: a random roll by k views and a random mirror."""
    b = depth.shape[0]
    k = rng.integers(0, VIEWS, size=b)
    flip = rng.random(b) < 0.5
    v = np.arange(VIEWS)
    a = np.arange(ANGLE_BINS)
    view_idx = np.where(flip[:, None], (-(v[None] + k[:, None])) % VIEWS, (v[None] + k[:, None]) % VIEWS)
    # rolled by k: new view i = old view i + k, new bin b = old bin b + 10k; mirrored: i -> -i, b -> -b
    shift = (k * (ANGLE_BINS // VIEWS))[:, None]
    bin_idx = np.where(flip[:, None], (-(a[None] + shift)) % ANGLE_BINS, (a[None] + shift) % ANGLE_BINS)
    rows = torch.arange(b)[:, None]
    vi = torch.from_numpy(view_idx)
    d = depth[rows, vi]
    fl = torch.from_numpy(flip)
    d = torch.where(fl[:, None, None, None, None], d.flip(-1), d)
    t = target[rows, torch.from_numpy(bin_idx)]
    r = None
    if rgb is not None:
        r = rgb[rows, vi]
        r = torch.where(fl[:, None, None, None, None], r.flip(-1), r)
    return d, t, r


def _rgb_tensor(x: np.ndarray) -> torch.Tensor:
    """(N, 12, r, r, 3) uint8 -> (N, 12, 3, r, r) float32 in [0, 1]."""
    return torch.from_numpy(x).permute(0, 1, 4, 2, 3).float() / 255.0


def predict_logits(model: CWPSmall, ds: dict[str, np.ndarray], batch: int = 64) -> np.ndarray:
    """(N, 120, 12) logits of the model over a dataset, in batches."""
    model.eval()
    out = []
    with torch.inference_mode():
        for i in range(0, len(ds["depth"]), batch):
            d = torch.from_numpy(ds["depth"][i : i + batch].astype(np.float32))
            r = _rgb_tensor(ds["rgb"][i : i + batch]) if "rgb" in ds and model.config["use_rgb"] else None
            out.append(model(d, r).numpy())
    return np.concatenate(out) if out else np.zeros((0, ANGLE_BINS, DISTANCE_BINS), np.float32)


def proxy_metrics(
    ranked: list[list[tuple[int, int, float]]], threshold: float, gts: list[np.ndarray], free: np.ndarray
) -> dict[str, float]:
    """CWP metrics on cached data: a cell (a, k) is open iff its k + 1 steps are free along heading a
    (the same straight-line test as data.is_open, sampled at 0.25 m)."""
    rows = []
    for cells, gt, fr in zip(ranked, gts, free, strict=True):
        kept = [c for c in cells if c[2] >= threshold]
        pred = [Waypoint(bin_heading(a), (k + 1) * DISTANCE_STEP, s) for a, k, s in kept]
        rows.append(panorama_metrics(pred, gt, [k + 1 <= int(fr[a]) for a, k, _ in kept]))
    return mean_metrics(rows)


THRESHOLDS = {
    "softmax": [float(x) for x in np.geomspace(1e-3, 0.3, 40)],
    "sigmoid": [float(1 / (1 + math.exp(-x))) for x in np.linspace(0.5, 9.5, 37)],
}


def selection_score(m: dict[str, float]) -> float:
    """Lower is better: d_C, the issue's headline metric (ties broken by d_H)."""
    return m["d_c"] + 1e-3 * m["d_h"]


def tune_threshold(logits: np.ndarray, gts: list[np.ndarray], free: np.ndarray) -> dict[str, Any]:
    """The activation and threshold with the best selection score on held-out (train-house) data."""
    best: dict[str, Any] | None = None
    for activation, grid in THRESHOLDS.items():
        scores = activate(logits, activation)
        ranked = [nms(s, threshold=grid[0]) for s in scores]
        for thr in grid:
            m = proxy_metrics(ranked, thr, gts, free)
            if best is None or selection_score(m) < selection_score(best["metrics"]):
                best = {"activation": activation, "threshold": thr, "metrics": m}
    assert best is not None
    return best


def fit(
    train_ds: dict[str, np.ndarray],
    holdout: dict[str, np.ndarray] | None,
    config: dict[str, Any] | None = None,
    epochs: int = DEFAULTS["epochs"],
    batch_size: int = DEFAULTS["batch_size"],
    lr: float = DEFAULTS["lr"],
    weight_decay: float = DEFAULTS["weight_decay"],
    seed: int = DEFAULTS["seed"],
    progress: Progress = _quiet,
) -> tuple[CWPSmall, dict[str, Any]]:
    """Trains a CWPSmall with MSE on logits; returns the best model on the held-out houses and a history."""
    torch.manual_seed(seed)
    rng = np.random.default_rng(seed)
    model = CWPSmall(config)
    use_rgb = model.config["use_rgb"]
    n = len(train_ds["depth"])
    depth_all = torch.from_numpy(train_ds["depth"])
    target_all = torch.from_numpy(train_ds["target"])
    rgb_all = torch.from_numpy(train_ds["rgb"]) if use_rgb else None
    history: list[dict[str, Any]] = []
    best: dict[str, Any] | None = None
    best_state = None
    gts = gt_list(holdout) if holdout is not None and len(holdout["depth"]) else None

    def batch_loss(idx: torch.Tensor) -> torch.Tensor:
        d = depth_all[idx].float()
        t = target_all[idx].float()
        r = rgb_all[idx].permute(0, 1, 4, 2, 3).float() / 255.0 if rgb_all is not None else None
        d, t, r = augment(d, t, rng, r)
        return torch.nn.functional.mse_loss(model(d, r), t)

    def epoch_done(epoch: int, loss: float, seconds: float) -> None:
        nonlocal best, best_state
        row: dict[str, Any] = {"epoch": epoch + 1, "loss": loss, "seconds": seconds}
        if gts is not None:
            tuned = tune_threshold(predict_logits(model, holdout), gts, holdout["free"])
            row.update(tuned)
            if best is None or selection_score(tuned["metrics"]) < selection_score(best["metrics"]):
                best = {**tuned, "epoch": epoch + 1}
                best_state = {k: v.detach().clone() for k, v in model.state_dict().items()}
        history.append(row)
        progress("train", epoch + 1, epochs)

    train_epochs(
        model,
        n,
        batch_loss,
        epochs=epochs,
        batch=batch_size,
        lr=lr,
        rng=rng,
        weight_decay=weight_decay,
        warmup=0.1,
        epoch_done=epoch_done,
    )
    if best_state is not None:
        model.load_state_dict(best_state)
    else:
        best = {
            "activation": "softmax",
            "threshold": THRESHOLDS["softmax"][10],
            "metrics": {},
            "epoch": epochs,
        }
    model.eval()
    return model, {"history": history, "best": best}


# ------------------------------------------------------------------------------------------ entry points


def train_waypoints(
    out_dir: str | Path | None = None,
    epochs: int | None = None,
    per_house: int | None = None,
    threads: int = 2,
    progress: Progress = _quiet,
    *,
    seeds: Sequence[int] | None = None,
    use_rgb: bool = False,
    cache: str | Path | None = None,
    command: str | None = None,
) -> dict[str, Any]:
    """Renders (or loads the cached) train-house panoramas, trains CWPSmall and writes the weights.

    out_dir: where `cwp_small.pt` and `card.json` go (default: the package's weights/ folder).
    epochs / per_house / seeds: default DEFAULTS (10 epochs, up to 64 nodes per house, passes 0 and 1).
    threads: torch CPU threads. progress(stage, done, total): called per rendered house ("render",
    "holdout") and per epoch ("train"). use_rgb: adds the RGB encoder. cache: the .npz cache folder.
    Returns the card (also written to card.json): dataset, samples, sizes, epochs, command, wall time,
    held-out metrics, threshold.
    """
    start = time.perf_counter()
    torch.set_num_threads(max(int(threads), 1))
    epochs = DEFAULTS["epochs"] if epochs is None else int(epochs)
    per_house = DEFAULTS["per_house"] if per_house is None else int(per_house)
    seeds = tuple(DEFAULTS["seeds"] if seeds is None else seeds)
    out = Path(out_dir) if out_dir is not None else default_out_dir()
    cache_path = Path(cache) if cache is not None else None
    size = DEFAULT_CONFIG["input_size"]

    full, hold, sources = _rendered(per_house, seeds, size, use_rgb, cache_path, progress)
    keep = full["peak"] >= MIN_PEAK
    train_ds = select(full, keep)
    render_s = time.perf_counter() - start

    config = {**DEFAULT_CONFIG, "use_rgb": use_rgb}
    t0 = time.perf_counter()
    model, info = fit(train_ds, hold, config, epochs=epochs, progress=progress)
    train_s = time.perf_counter() - t0
    best = info["best"]

    timing = {"render": render_s, "train": train_s, "total": time.perf_counter() - start}
    recipe = {
        "per_house": per_house,
        "seeds": seeds,
        "epochs": epochs,
        "threads": threads,
        "command": command,
    }
    card = _card(model, config, info, recipe, full, keep, hold, sources, timing)
    out.mkdir(parents=True, exist_ok=True)
    save_checkpoint(out / WEIGHTS_FILE, model, best["threshold"], best["activation"], extra=card)
    card["weights_bytes"] = (out / WEIGHTS_FILE).stat().st_size
    card["wall_time_s"]["total"] = time.perf_counter() - start
    (out / "card.json").write_text(json.dumps(card, indent=2) + "\n")
    return card


def _rendered(
    per_house: int,
    seeds: Sequence[int],
    size: int,
    use_rgb: bool,
    cache_path: Path | None,
    progress: Progress,
) -> tuple[dict[str, np.ndarray], dict[str, np.ndarray], list[dict[str, Any]]]:
    """The fit houses' samples over every seed's pass, the held-out houses' samples, and where each came
    from (rendered now or read from the cache)."""
    parts, sources = [], []
    for s in seeds:
        ds, path, hit = cached_dataset(FIT_HOUSES, per_house, s, size, use_rgb, cache_path, progress)
        parts.append(ds)
        sources.append({"path": str(path), "cached": hit})
    hold, hpath, hhit = cached_dataset(
        HELDOUT_HOUSES,
        per_house,
        DEFAULTS["holdout_seed"],
        size,
        use_rgb,
        cache_path,
        lambda st, d, t: progress("holdout", d, t),
    )
    sources.append({"path": str(hpath), "cached": hhit})
    return concat(parts), hold, sources


def _card(
    model: CWPSmall,
    config: dict[str, Any],
    info: dict[str, Any],
    recipe: dict[str, Any],
    full: dict[str, np.ndarray],
    keep: np.ndarray,
    hold: dict[str, np.ndarray],
    sources: list[dict[str, Any]],
    timing: dict[str, float],
) -> dict[str, Any]:
    """card.json: the model, the data it was fitted on, how, and its held-out figures."""
    per_house, seeds, epochs, threads, command = (
        recipe[k] for k in ("per_house", "seeds", "epochs", "threads", "command")
    )
    use_rgb, size, best = config["use_rgb"], DEFAULT_CONFIG["input_size"], info["best"]
    from tsnav.dataset.episodes import DATASET_NAME, DATASET_VERSION, dataset_id
    from tsnav.world.generator import GENERATOR_VERSION

    try:
        train_id = dataset_id("train")
    except OSError:
        train_id = f"{DATASET_NAME}-{DATASET_VERSION}/train"
    card: dict[str, Any] = {
        "model": "CWPSmall (tsnav.services.perception.waypoints.learned)",
        "weights": WEIGHTS_FILE,
        "parameters": parameter_count(model),
        "config": {k: list(v) if isinstance(v, tuple) else v for k, v in model.config.items()},
        "dataset": {
            "tsnav_dataset": train_id,
            "house_generator": GENERATOR_VERSION,
            "targets": DATASET_TAG,
            "fit_houses": [FIT_HOUSES[0], FIT_HOUSES[-1]],
            "holdout_houses": [HELDOUT_HOUSES[0], HELDOUT_HOUSES[-1]],
            "per_house": per_house,
            "seeds": list(seeds),
            "holdout_seed": DEFAULTS["holdout_seed"],
            "cache": sources,
        },
        "samples": {
            "rendered": len(full["peak"]),
            "used": int(keep.sum()),
            "dropped_peak_below_7.5": int((~keep).sum()),
            "holdout": len(hold["peak"]),
        },
        "inputs": {
            "depth": f"(12, {config['render_size']}, {config['render_size']}) metres -> block mean+min "
            f"{size}x{size}, / 10 m",
            "rgb": f"(12, 224, 224, 3) -> {config['rgb_input_size']}px" if use_rgb else "unused",
        },
        "training": {
            "loss": "MSE(logits, CWP target)",
            "optimizer": f"AdamW lr {DEFAULTS['lr']} wd {DEFAULTS['weight_decay']}, one-cycle",
            "batch_size": DEFAULTS["batch_size"],
            "epochs": epochs,
            "best_epoch": best["epoch"],
            "augmentation": "random roll by k views + mirror (exact panorama symmetries)",
            "seed": DEFAULTS["seed"],
            "threads": threads,
            "history": [
                {k: v for k, v in row.items() if k in ("epoch", "loss", "seconds", "threshold", "activation")}
                | {"holdout_d_c": row.get("metrics", {}).get("d_c")}
                for row in info["history"]
            ],
        },
        "inference": {"activation": best["activation"], "threshold": best["threshold"], "nms_box": [7, 5]},
        "holdout_metrics": best["metrics"],
        "command": command or "tsnav train waypoints",
        "wall_time_s": timing,
        "torch": str(torch.__version__),
        "python": platform.python_version(),
    }
    return card


def evaluate(
    predictor,
    houses: Sequence[int] = VAL_HOUSES,
    per_house: int = 20,
    seed: int = 1,
    latency_calls: int = 50,
) -> dict[str, Any]:
    """CWP's metrics (data.is_open for %Open) of any WaypointPredictor, and its median latency per panorama."""
    rows, times = [], []
    for s in data.iter_samples(tuple(houses), per_house, seed):
        t0 = time.perf_counter()
        pred = predictor.predict(s.depth, s.rgb)
        times.append(time.perf_counter() - t0)
        rows.append(panorama_metrics(pred, s.gt, [data.is_open(s.world, s.xy, s.heading, w) for w in pred]))
        last = s
    extra = []
    while len(times) + len(extra) < latency_calls:
        t0 = time.perf_counter()
        predictor.predict(last.depth, last.rgb)
        extra.append(time.perf_counter() - t0)
    lat = times + extra
    return {
        "houses": [houses[0], houses[-1]],
        "per_house": per_house,
        "seed": seed,
        "panoramas": len(rows),
        "metrics": mean_metrics(rows),
        "latency_ms_median": 1000 * float(np.median(lat)),
        "latency_calls": len(lat),
    }


def main(argv: Sequence[str] | None = None) -> int:
    """Command line: train the learned predictor, or report weights on val_unseen; returns the exit code."""
    p = argparse.ArgumentParser(prog="tsnav train waypoints", description=__doc__.split("\n")[0])
    p.add_argument("--out-dir", type=Path, default=None, help="default: the package's weights/ folder")
    p.add_argument("--epochs", type=int, default=None)
    p.add_argument("--per-house", type=int, default=None)
    p.add_argument("--threads", type=int, default=2)
    p.add_argument("--seeds", type=int, nargs="+", default=None, help="rendering passes over the fit houses")
    p.add_argument("--rgb", action="store_true", help="add the RGB encoder")
    p.add_argument("--cache-dir", type=Path, default=None)
    p.add_argument("--evaluate", action="store_true", help="report a weights file on val_unseen instead")
    p.add_argument("--weights", type=Path, default=None, help="with --evaluate (default: the shipped file)")
    p.add_argument("--record", action="store_true", help="with --evaluate: add the report to card.json")
    args = p.parse_args(list(sys.argv[1:] if argv is None else argv))

    def progress(stage: str, done: int, total: int) -> None:
        print(f"[{stage}] {done}/{total}", file=sys.stderr, flush=True)

    if args.evaluate:
        predictor = LearnedPredictor(args.weights, threads=args.threads)
        report = evaluate(predictor)
        print(json.dumps(report, indent=2))
        if args.record:
            card_path = predictor.weights.parent / "card.json"
            card = json.loads(card_path.read_text()) if card_path.is_file() else {}
            card["val_unseen_report"] = report | {"note": "reported only; never used for any choice"}
            card_path.write_text(json.dumps(card, indent=2) + "\n")
        return 0
    command = "tsnav train waypoints"
    raw = list(sys.argv[1:] if argv is None else argv)
    if raw:
        command += " " + shlex.join(raw)
    card = train_waypoints(
        args.out_dir,
        args.epochs,
        args.per_house,
        args.threads,
        progress,
        seeds=args.seeds,
        use_rgb=args.rgb,
        cache=args.cache_dir,
        command=command,
    )
    print(
        json.dumps({k: card[k] for k in ("holdout_metrics", "inference", "samples", "wall_time_s")}, indent=2)
    )
    return 0


__all__ = [
    "build_dataset",
    "cached_dataset",
    "cwp_binary",
    "cwp_target",
    "evaluate",
    "fit",
    "load_checkpoint",
    "main",
    "obstacle_mask",
    "train_waypoints",
]

if __name__ == "__main__":
    raise SystemExit(main())

"""`tsnav bench waypoints`: CWP's metrics and CPU latency for each predictor on the same panoramas.

Panoramas are rendered at nav-graph nodes of a split's houses (data.iter_samples); every predictor
sees the same ones, so the figures compare directly. Latency is the median of `predict` alone.
"""

from __future__ import annotations

import statistics
import time
from collections.abc import Callable

from tsnav.dataset.build import SPLIT_SPECS
from tsnav.kernel.errors import UserError
from tsnav.services.perception.waypoints.base import WaypointPredictor
from tsnav.training.waypoints.data import is_open, iter_samples
from tsnav.training.waypoints.metrics import mean_metrics, panorama_metrics


def evaluate(
    predictors: dict[str, WaypointPredictor],
    split: str = "val_unseen",
    per_house: int = 20,
    seed: int = 1,
    progress: Callable[[int, int], None] = lambda done, total: None,
) -> dict:
    """CWP's mean metrics and median latency of each predictor, on the same panoramas of a split's houses."""
    if split not in SPLIT_SPECS:
        raise UserError(f"unknown split {split!r}; the splits are {', '.join(SPLIT_SPECS)}")
    houses = SPLIT_SPECS[split].houses
    rows: dict[str, list[dict]] = {name: [] for name in predictors}
    latency: dict[str, list[float]] = {name: [] for name in predictors}
    panoramas = 0
    for sample in iter_samples(houses, per_house, seed, progress=progress):
        panoramas += 1
        for name, predictor in predictors.items():
            t = time.perf_counter()
            waypoints = predictor.predict(sample.depth, sample.rgb)
            latency[name].append((time.perf_counter() - t) * 1000)
            flags = [is_open(sample.world, sample.xy, sample.heading, w) for w in waypoints]
            rows[name].append(
                panorama_metrics(waypoints, sample.gt, flags) | {"count": float(len(waypoints))}
            )
    out = {"split": split, "houses": len(houses), "panoramas": panoramas, "seed": seed, "predictors": {}}
    for name in predictors:
        m = mean_metrics(rows[name])
        m["latency_ms"] = statistics.median(latency[name])
        out["predictors"][name] = {k: round(v, 4) for k, v in m.items()}
    return out

"""CWP's waypoint metrics per panorama: Δ, |Δ|, %Open, Chamfer d_C and Hausdorff d_H (metres).

Points are placed at (cos θ · r, sin θ · r). A panorama with no prediction (or no ground truth) has no
defined distance; it is scored with MAX_PENALTY for d_C and d_H, so an empty answer never looks good.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from tsnav.services.perception.waypoints.base import Waypoint

MAX_PENALTY = 3.0


def _points(heading_distance: np.ndarray) -> np.ndarray:
    hd = np.asarray(heading_distance, dtype=np.float64).reshape(-1, 2)
    return np.stack([np.cos(hd[:, 0]) * hd[:, 1], np.sin(hd[:, 0]) * hd[:, 1]], axis=1)


def panorama_metrics(
    pred: Sequence[Waypoint], gt: np.ndarray, open_flags: Sequence[bool]
) -> dict[str, float]:
    """Δ, |Δ|, %Open, d_C and d_H of one panorama's predictions against its (K, 2) ground truth."""
    p = _points(np.array([[w.heading, w.distance] for w in pred])) if pred else np.zeros((0, 2))
    g = _points(gt)
    delta = float(len(p) - len(g))
    if len(p) and len(g):
        d = np.linalg.norm(p[:, None] - g[None], axis=2)
        pg, gp = d.min(axis=1), d.min(axis=0)
        chamfer = 0.5 * (pg.mean() + gp.mean())
        hausdorff = max(pg.max(), gp.max())
    else:
        chamfer = hausdorff = MAX_PENALTY
    return {
        "delta": delta,
        "abs_delta": abs(delta),
        "open": float(np.mean(open_flags)) if len(open_flags) else 0.0,
        "d_c": float(chamfer),
        "d_h": float(hausdorff),
    }


def mean_metrics(rows: Sequence[dict[str, float]]) -> dict[str, float]:
    """Each metric averaged over panoramas; ValueError when there are none."""
    if not rows:
        raise ValueError("no panoramas to average")
    return {k: float(np.mean([r[k] for r in rows])) for k in rows[0]}

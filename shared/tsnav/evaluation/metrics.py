"""VLN-CE episode metrics (TL, NE, nDTW, OSR, SR, SPL, SDTW), matching VLN-CE's definitions exactly.

The definitions follow VLN-CE / habitat-lab (docs/ARCHITECTURE.md, "Metrics"), and avoid the bugs of
peer implementations: the executed path keeps every low-level position up to and including the final one (so TL and
nDTW count the last segment, and backtracking is counted as driven), OSR looks at every executed position,
not only waypoints, and `aggregate` refuses missing episodes instead of silently skewing the means.

DTW is exact (not VLN-CE's approximate fastdtw), vectorised over anti-diagonals with numpy.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import asdict, dataclass

import numpy as np
from numpy.typing import ArrayLike

GeodesicFn = Callable[[np.ndarray], np.ndarray]
"""positions (N, 2) -> geodesic distance to the goal (N,) in metres."""

DEFAULT_SUCCESS_DISTANCE = 3.0
"""VLN-CE's success threshold d_th in metres (habitat compares with strict <)."""

DUPLICATE_TOLERANCE = 1e-9
"""Consecutive positions closer than this (metres) are the same position: the agent did not move."""

METRIC_NAMES: tuple[str, ...] = ("TL", "NE", "nDTW", "OSR", "SR", "SPL", "SDTW")


@dataclass(frozen=True)
class EpisodeMetrics:
    """One episode's metrics. Rates (nDTW, OSR, SR, SPL, SDTW) are fractions in [0, 1]; TL and NE metres."""

    TL: float
    NE: float
    nDTW: float
    OSR: float
    SR: float
    SPL: float
    SDTW: float

    def as_dict(self) -> dict[str, float]:
        """Plain dict keyed by metric name, the shape VLN-CE writes per episode."""
        return asdict(self)


def _as_xy(positions: ArrayLike, name: str) -> np.ndarray:
    """Validate positions and return their x, y columns as a float (N, 2) array.

    Bad input is rejected loudly here, because a NaN or a mis-shaped array would otherwise propagate into
    averages that look plausible.
    """
    arr = np.asarray(positions, dtype=float)
    if arr.size == 0:
        raise ValueError(f"{name} is empty: at least one position is needed")
    if arr.ndim != 2 or arr.shape[1] not in (2, 3):
        raise ValueError(f"{name} must have shape (N, 2) or (N, 3), got {arr.shape}")
    xy = arr[:, :2]
    finite = np.isfinite(xy).all(axis=1)
    if not finite.all():
        first = int(np.flatnonzero(~finite)[0])
        raise ValueError(f"{name} contains NaN or infinite positions (first at index {first}: {xy[first]})")
    return xy


def dedupe_path(positions: ArrayLike) -> np.ndarray:
    """Executed path: x, y of every recorded position, consecutive duplicates (within 1e-9 m) dropped.

    Only *consecutive* repeats are dropped (the agent turning on the spot); returning to an earlier place is
    kept, since backtracking was really driven.
    """
    xy = _as_xy(positions, "path")
    step = np.linalg.norm(np.diff(xy, axis=0), axis=1)
    keep = np.concatenate(([True], step > DUPLICATE_TOLERANCE))
    return xy[keep].copy()


def trajectory_length(path: ArrayLike) -> float:
    """TL: sum of Euclidean distances between consecutive positions, the final segment included."""
    xy = _as_xy(path, "path")
    return float(np.linalg.norm(np.diff(xy, axis=0), axis=1).sum())


def dtw(path: ArrayLike, reference: ArrayLike) -> float:
    """Exact dynamic-time-warping distance with Euclidean point cost.

    Table D of shape (|P|+1, |R|+1), inf except D[0, 0] = 0, D[i, j] = cost(p_i, r_j) + min(D[i-1, j-1],
    D[i-1, j], D[i, j-1]); the result is D[|P|, |R|]. Each anti-diagonal i + j = k depends only on the two
    before it, so it is computed in one vectorised step; every cell performs the same single addition as
    the naive recursion, so the result is exact (not an approximation like fastdtw).
    """
    p = _as_xy(path, "path")
    r = _as_xy(reference, "reference path")
    n, m = len(p), len(r)
    diff = p[:, None, :] - r[None, :, :]
    cost = np.sqrt(diff[..., 0] * diff[..., 0] + diff[..., 1] * diff[..., 1])

    width = m + 1
    table = np.full((n + 1) * width, np.inf)  # flat (n+1, m+1) table, row-major
    table[0] = 0.0
    flat_cost = cost.ravel()
    for k in range(2, n + m + 1):
        i = np.arange(max(1, k - m), min(n, k - 1) + 1)
        cell = i * width + (k - i)
        best = np.minimum(np.minimum(table[cell - width - 1], table[cell - width]), table[cell - 1])
        table[cell] = flat_cost[cell - width - i] + best  # cost index (i-1)*m + (j-1) == cell - width - i
    return float(table[-1])


def ndtw(path: ArrayLike, reference: ArrayLike, success_distance: float = DEFAULT_SUCCESS_DISTANCE) -> float:
    """nDTW = exp(-DTW(P, R) / (|R| · d_th)): 1 for a path on the reference, decaying with deviation."""
    _check_success_distance(success_distance)
    n_ref = len(_as_xy(reference, "reference path"))
    return math.exp(-dtw(path, reference) / (n_ref * success_distance))


def _check_success_distance(success_distance: float) -> None:
    if not (math.isfinite(success_distance) and success_distance > 0):
        raise ValueError(
            f"success_distance must be a positive finite number of metres, got {success_distance}"
        )


def _joined_back(geo: np.ndarray, executed: np.ndarray) -> np.ndarray:
    """Where the floor grid cannot join a position to the goal (inf: a pocket the agent's own
    collision-checked steps squeezed into, which the grid's cells close off), the distance is the way
    back along the executed path to a position it joins, plus that position's geodesic: the shortest
    such way over every earlier joined position. Other positions keep their geodesic."""
    out = geo.copy()
    if np.isfinite(out).all():
        return out
    arc = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(executed, axis=0), axis=1))])
    best = np.inf  # min over earlier joined positions j of geo[j] - arc[j]
    for i in range(len(out)):
        if np.isfinite(geo[i]):
            best = min(best, geo[i] - arc[i])
        elif np.isfinite(best):
            out[i] = best + arc[i]
    return out


def score_episode(
    path: ArrayLike,
    reference: ArrayLike,
    geodesic_to_goal: GeodesicFn,
    stopped: bool,
    shortest_distance: float,
    success_distance: float = DEFAULT_SUCCESS_DISTANCE,
) -> EpisodeMetrics:
    """All VLN-CE metrics for one episode.

    path: every position recorded at each low-level step, start through final, (N, 2) or (N, 3); it is
    deduplicated here. reference: the dense reference path R, used as given. geodesic_to_goal: floor
    geodesic distance to the goal for each position (inf where the grid cannot join it to the goal;
    such a position is measured back along the path, `_joined_back`).
    stopped: whether the agent called STOP (required for SR). shortest_distance: L = d_geo(start, goal).
    """
    _check_success_distance(success_distance)
    executed = dedupe_path(path)
    ref = _as_xy(reference, "reference path")
    shortest = float(shortest_distance)
    if not (math.isfinite(shortest) and shortest >= 0):
        raise ValueError(f"shortest_distance must be a finite number >= 0, got {shortest_distance}")

    geo = np.asarray(geodesic_to_goal(executed), dtype=float)
    if geo.shape != (len(executed),):
        raise ValueError(f"geodesic_to_goal must return shape ({len(executed)},), got {geo.shape}")
    if np.isnan(geo).any():
        raise ValueError("geodesic_to_goal returned NaN distances")

    geo = _joined_back(geo, executed)
    tl = trajectory_length(executed)
    ne = float(geo[-1])
    sr = float(bool(stopped) and ne < success_distance)
    osr = float((geo < success_distance).any())
    longest = max(shortest, tl)
    # Both zero means the episode started at the goal and the agent never moved: a perfect SPL if it stopped.
    spl = sr * shortest / longest if longest > 0 else sr
    n_dtw = ndtw(executed, ref, success_distance)
    return EpisodeMetrics(TL=tl, NE=ne, nDTW=n_dtw, OSR=osr, SR=sr, SPL=spl, SDTW=sr * n_dtw)


def aggregate(episodes: Sequence[EpisodeMetrics | Mapping[str, float]]) -> dict[str, float]:
    """Plain mean of each metric over episodes, plus "episodes": the count (rates stay fractions 0-1).

    Refuses None, missing or NaN metrics instead of skipping them: a resumed run that left holes would
    otherwise report means over a different episode set than it claims.
    """
    if len(episodes) == 0:
        raise ValueError("cannot aggregate an empty list of episodes")
    columns: dict[str, list[float]] = {name: [] for name in METRIC_NAMES}
    for index, episode in enumerate(episodes):
        if episode is None:
            raise ValueError(f"episode {index} is None (not scored, e.g. skipped by a resumed run)")
        record = episode.as_dict() if isinstance(episode, EpisodeMetrics) else episode
        if not isinstance(record, Mapping):
            raise ValueError(f"episode {index} is a {type(record).__name__}, not EpisodeMetrics or a mapping")
        missing = [name for name in METRIC_NAMES if name not in record or record[name] is None]
        if missing:
            raise ValueError(f"episode {index} lacks metric(s) {', '.join(missing)}")
        for name in METRIC_NAMES:
            try:
                value = float(record[name])
            except (TypeError, ValueError) as err:
                raise ValueError(f"episode {index} metric {name} is not a number: {record[name]!r}") from err
            if math.isnan(value):
                raise ValueError(f"episode {index} metric {name} is NaN")
            columns[name].append(value)
    result: dict[str, float] = {name: float(np.mean(values)) for name, values in columns.items()}
    result["episodes"] = len(episodes)
    return result

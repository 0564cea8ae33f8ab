"""Tests for tsnav.evaluation.metrics against hand-worked numbers and a naive DTW reference."""

from __future__ import annotations

import math

import numpy as np
import pytest

from tsnav.evaluation.metrics import (
    METRIC_NAMES,
    EpisodeMetrics,
    aggregate,
    dedupe_path,
    dtw,
    ndtw,
    score_episode,
    trajectory_length,
)


def euclid_to(goal: tuple[float, float], scale: float = 1.0):
    """Fake geodesic: scale x Euclidean distance to goal, so tests can tell geodesic from Euclidean use."""
    g = np.asarray(goal, dtype=float)

    def fn(positions: np.ndarray) -> np.ndarray:
        assert positions.shape[1] == 2
        return scale * np.linalg.norm(positions - g, axis=1)

    return fn


def naive_dtw(p: np.ndarray, r: np.ndarray) -> float:
    """Textbook O(n*m) DTW, written independently of the vectorised implementation."""
    n, m = len(p), len(r)
    table = [[math.inf] * (m + 1) for _ in range(n + 1)]
    table[0][0] = 0.0
    for i in range(1, n + 1):
        for j in range(1, m + 1):
            c = math.dist(p[i - 1][:2], r[j - 1][:2])
            table[i][j] = c + min(table[i - 1][j - 1], table[i - 1][j], table[i][j - 1])
    return table[n][m]


# --- path and TL ---------------------------------------------------------------------------------------


def test_trajectory_length_counts_every_segment_including_the_last():
    # 3-4-5 triangle leg, then 2 m, then the final 1 m segment that the peer code dropped.
    path = [(0, 0), (3, 4), (3, 6), (4, 6)]
    assert trajectory_length(path) == pytest.approx(5 + 2 + 1)


def test_trajectory_length_single_point_is_zero():
    assert trajectory_length([(1.0, 2.0)]) == 0.0


def test_dedupe_drops_consecutive_duplicates_only():
    path = np.array([(0, 0, 0.5), (0, 0, 0.5), (1, 0, 0.5), (1, 1e-10, 0.5), (1, 1, 0.5), (0, 0, 0.5)])
    out = dedupe_path(path)
    # z dropped; exact and near (1e-10) repeats removed; the return to the origin is kept.
    np.testing.assert_array_equal(out, [(0, 0), (1, 0), (1, 1), (0, 0)])


def test_backtracking_is_counted_in_tl():
    path = [(0, 0), (1, 0), (2, 0), (1, 0), (0, 0)]
    assert trajectory_length(path) == pytest.approx(4.0)
    m = score_episode(path, [(0, 0), (1, 0), (2, 0)], euclid_to((2, 0)), stopped=True, shortest_distance=2)
    assert pytest.approx(4.0) == m.TL


def test_score_episode_rejects_empty_nan_and_bad_shapes():
    geo = euclid_to((0, 0))
    with pytest.raises(ValueError, match="path is empty"):
        score_episode([], [(0, 0)], geo, stopped=True, shortest_distance=1)
    with pytest.raises(ValueError, match="reference path is empty"):
        score_episode([(0, 0)], np.zeros((0, 2)), geo, stopped=True, shortest_distance=1)
    with pytest.raises(ValueError, match=r"path contains NaN.*index 1"):
        score_episode([(0, 0), (np.nan, 1)], [(0, 0)], geo, stopped=True, shortest_distance=1)
    with pytest.raises(ValueError, match="reference path contains NaN"):
        score_episode([(0, 0)], [(0, 0), (1, np.nan)], geo, stopped=True, shortest_distance=1)
    with pytest.raises(ValueError, match=r"shape \(N, 2\) or \(N, 3\)"):
        score_episode(np.zeros((3, 4)), [(0, 0)], geo, stopped=True, shortest_distance=1)


# --- DTW / nDTW ----------------------------------------------------------------------------------------


def test_dtw_backtracking_against_straight_reference_hand_table():
    # P = x 0,1,2,1,0 (out 2 m and back), R = x 0,1,2. Cost |p_i - r_j| and table D (1-indexed):
    #          r=0 r=1 r=2                 j=1 j=2 j=3
    #   p=0     0   1   2        i=1        0   1   3
    #   p=1     1   0   1        i=2        1   0   1
    #   p=2     2   1   0        i=3        3   1   0
    #   p=1     1   0   1        i=4        4   1   1
    #   p=0     0   1   2        i=5        4   2   3
    # DTW = D[5][3] = 3, nDTW = exp(-3 / (3 * 3)) = exp(-1/3).
    p = [(0, 0), (1, 0), (2, 0), (1, 0), (0, 0)]
    r = [(0, 0), (1, 0), (2, 0)]
    assert dtw(p, r) == pytest.approx(3.0)
    assert ndtw(p, r) == pytest.approx(math.exp(-1 / 3))


def test_dtw_tiny_2d_hand_table():
    # P = (0,0),(3,4); R = (0,0),(0,4),(3,4). Costs: row1 0 4 5, row2 5 3 0.
    # D row1: 0 4 9; row2: 5, 3+min(0,4,5)=3, 0+min(4,9,3)=3 -> DTW 3.
    assert dtw([(0, 0), (3, 4)], [(0, 0), (0, 4), (3, 4)]) == pytest.approx(3.0)


def test_dtw_identical_paths_is_zero_and_ndtw_one():
    r = np.column_stack([np.linspace(0, 5, 21), np.zeros(21)])
    assert dtw(r, r) == 0.0
    assert ndtw(r, r) == 1.0


def test_dtw_shifted_parallel_equals_sum_of_offsets():
    r = np.column_stack([np.arange(5.0), np.zeros(5)])
    p = r + np.array([0.0, 0.7])
    assert dtw(p, r) == pytest.approx(5 * 0.7)
    assert ndtw(p, r) == pytest.approx(math.exp(-3.5 / (5 * 3.0)))


def test_ndtw_threshold_is_configurable():
    r = np.column_stack([np.arange(5.0), np.zeros(5)])
    p = r + np.array([0.0, 1.0])
    assert ndtw(p, r, success_distance=1.0) == pytest.approx(math.exp(-5 / 5))


@pytest.mark.parametrize(("n", "m"), [(1, 1), (1, 7), (9, 1), (5, 5), (17, 40), (63, 12), (120, 90)])
def test_vectorised_dtw_matches_naive(n, m):
    rng = np.random.default_rng(1000 * n + m)
    p = rng.normal(scale=3.0, size=(n, 3))
    r = rng.normal(scale=3.0, size=(m, 2))
    assert dtw(p, r) == pytest.approx(naive_dtw(p, r), rel=1e-12, abs=1e-12)
    assert dtw(r, p) == pytest.approx(naive_dtw(r, p), rel=1e-12, abs=1e-12)


# --- success metrics -----------------------------------------------------------------------------------


def test_osr_counts_middle_positions_even_when_final_is_far():
    goal = (10.0, 0.0)
    path = [(0, 0), (4, 0), (8, 0), (4, 0), (0, 0)]  # passes 2 m from the goal, ends 10 m away
    m = score_episode(path, [(0, 0), (10, 0)], euclid_to(goal), stopped=True, shortest_distance=10)
    assert pytest.approx(10.0) == m.NE
    assert (m.SR, m.OSR, m.SPL, m.SDTW) == (0.0, 1.0, 0.0, 0.0)


def test_sr_requires_stop():
    path = [(0, 0), (1, 0), (2, 0)]
    kwargs = dict(reference=path, geodesic_to_goal=euclid_to((2, 0)), shortest_distance=2.0)
    not_stopped = score_episode(path, stopped=False, **kwargs)
    assert not_stopped.NE == 0.0
    assert (not_stopped.SR, not_stopped.OSR, not_stopped.SPL, not_stopped.SDTW) == (0.0, 1.0, 0.0, 0.0)
    stopped = score_episode(path, stopped=True, **kwargs)
    assert (stopped.SR, stopped.SPL, stopped.nDTW, stopped.SDTW) == (1.0, 1.0, 1.0, 1.0)


def test_success_threshold_is_strict_and_configurable():
    path = [(-1.0, 0.0), (0.0, 0.0)]  # ends exactly 3.0 m from the goal, never nearer
    kwargs = dict(reference=path, geodesic_to_goal=euclid_to((3, 0)), stopped=True, shortest_distance=4.0)
    at_threshold = score_episode(path, **kwargs)
    assert at_threshold.NE == 3.0
    assert (at_threshold.SR, at_threshold.OSR) == (0.0, 0.0)
    looser = score_episode(path, success_distance=3.5, **kwargs)
    assert (looser.SR, looser.OSR) == (1.0, 1.0)


def test_ne_and_osr_use_the_geodesic_not_euclidean():
    # Final position 2 m (Euclidean) from the goal, but the fake geodesic says 4 m: NE 4, no success.
    path = [(0, 0), (3, 0)]
    m = score_episode(path, path, euclid_to((5, 0), scale=2.0), stopped=True, shortest_distance=10.0)
    assert pytest.approx(4.0) == m.NE
    assert (m.SR, m.OSR) == (0.0, 0.0)
    # TL stays Euclidean.
    assert pytest.approx(3.0) == m.TL


def test_spl_when_path_longer_than_shortest():
    path = [(0, 0), (0, 3), (4, 3)]  # TL = 7, straight line L = 5
    m = score_episode(path, path, euclid_to((4, 3)), stopped=True, shortest_distance=5.0)
    assert pytest.approx(7.0) == m.TL
    assert pytest.approx(5 / 7) == m.SPL


def test_spl_capped_at_one_when_path_shorter_than_shortest():
    path = [(0, 0), (0, 3), (4, 3)]  # TL = 7 < L = 10
    m = score_episode(path, path, euclid_to((4, 3)), stopped=True, shortest_distance=10.0)
    assert m.SPL == 1.0


def test_spl_start_at_goal_without_moving():
    m = score_episode([(1, 1), (1, 1)], [(1, 1)], euclid_to((1, 1)), stopped=True, shortest_distance=0.0)
    assert (m.TL, m.SR, m.SPL) == (0.0, 1.0, 1.0)


def test_sdtw_is_sr_times_ndtw():
    reference = [(0, 0), (1, 0), (2, 0)]
    path = [(0, 0), (1, 1), (2, 0)]  # DTW = 1, nDTW = exp(-1/9)
    ok = score_episode(path, reference, euclid_to((2, 0)), stopped=True, shortest_distance=2.0)
    assert ok.nDTW == pytest.approx(math.exp(-1 / 9))
    assert ok.SR == 1.0
    assert pytest.approx(math.exp(-1 / 9)) == ok.SDTW
    failed = score_episode(path, reference, euclid_to((2, 0)), stopped=False, shortest_distance=2.0)
    assert failed.nDTW == pytest.approx(math.exp(-1 / 9))
    assert failed.SDTW == 0.0


def test_as_dict_has_every_metric():
    m = EpisodeMetrics(TL=1, NE=2, nDTW=0.5, OSR=1, SR=0, SPL=0, SDTW=0)
    assert tuple(m.as_dict()) == METRIC_NAMES
    assert m.as_dict()["NE"] == 2


# --- aggregate -----------------------------------------------------------------------------------------


def test_aggregate_is_plain_mean_with_count():
    a = EpisodeMetrics(TL=10.0, NE=2.0, nDTW=0.8, OSR=1.0, SR=1.0, SPL=0.5, SDTW=0.8)
    b = {"TL": 6.0, "NE": 6.0, "nDTW": 0.4, "OSR": 1.0, "SR": 0.0, "SPL": 0.0, "SDTW": 0.0, "id": "ep2"}
    out = aggregate([a, b])
    assert out == pytest.approx(
        {"TL": 8.0, "NE": 4.0, "nDTW": 0.6, "OSR": 1.0, "SR": 0.5, "SPL": 0.25, "SDTW": 0.4, "episodes": 2}
    )
    assert out["episodes"] == 2


def test_aggregate_rejects_none_episode():
    a = EpisodeMetrics(TL=1, NE=1, nDTW=1, OSR=1, SR=1, SPL=1, SDTW=1)
    with pytest.raises(ValueError, match="episode 1 is None"):
        aggregate([a, None, a])


def test_aggregate_rejects_missing_metric():
    record = {"TL": 1.0, "NE": 1.0, "nDTW": 1.0, "OSR": 1.0, "SR": 1.0, "SPL": 1.0}
    with pytest.raises(ValueError, match=r"episode 0 lacks metric.*SDTW"):
        aggregate([record])


def test_aggregate_rejects_nan_metric():
    record = {"TL": 1.0, "NE": float("nan"), "nDTW": 1.0, "OSR": 1.0, "SR": 1.0, "SPL": 1.0, "SDTW": 1.0}
    with pytest.raises(ValueError, match="episode 0 metric NE is NaN"):
        aggregate([record])


def test_aggregate_rejects_empty():
    with pytest.raises(ValueError, match="empty"):
        aggregate([])


def test_a_stop_the_grid_cannot_join_to_the_goal_is_measured_back_along_the_path():
    # the agent walks (0,0) -> (4,0) -> (4,1): the grid joins (0,0)..(4,0) to a goal at (6,0), and the
    # last point, a pocket it squeezed into, to nothing (inf)
    def geo(points):
        pts = np.asarray(points, dtype=float)
        d = np.abs(6.0 - pts[:, 0])
        return np.where(pts[:, 1] > 0.5, np.inf, d)

    path = [(0, 0), (2, 0), (4, 0), (4, 1)]
    m = score_episode(path, [(0, 0), (6, 0)], geo, stopped=True, shortest_distance=6)
    assert pytest.approx(2.0 + 1.0) == m.NE  # 1 m back to (4, 0), then its 2 m geodesic
    assert math.isfinite(m.NE) and m.SR == 0.0 and m.OSR == 1.0  # (4, 0) itself was within 3 m
    # nothing joined before the pocket: it stays unreachable
    m = score_episode([(4, 1), (4, 2)], [(4, 1), (6, 0)], geo, stopped=True, shortest_distance=3)
    assert math.inf == m.NE and m.SR == 0.0

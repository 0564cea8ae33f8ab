"""The waypoint predictor's training targets: CWP heatmaps, obstacles, one waypoint per angle bin."""

from __future__ import annotations

import math

import numpy as np
import pytest

from tsnav.kernel.protocol import wrap
from tsnav.services.perception.waypoints.base import ANGLE_BINS, angle_bin
from tsnav.services.perception.waypoints.learned import activate, decode
from tsnav.training.waypoints import train as T


@pytest.mark.parametrize("b", [0, 7, 40, 63, 100, 117])
def test_synthetic_target_comes_back_at_its_clockwise_heading(b):
    heading = wrap(b * 2 * math.pi / ANGLE_BINS)
    target, peak = T.cwp_target(np.array([[heading, 1.6]]), np.full(ANGLE_BINS, 12))
    assert peak == pytest.approx(10.0)
    wps = decode(activate(target, "softmax"), threshold=1e-3)
    assert abs(wrap(wps[0].heading - math.radians(b * 3))) < 1e-9
    assert -math.pi <= wps[0].heading < math.pi
    assert wps[0].distance == pytest.approx(1.5)  # int(1.6 / 0.25) - 1 = 5 -> 6 * 0.25


def test_target_one_neighbour_peaks_at_ten_in_the_right_cell():
    target, peak = T.cwp_target(np.array([[0.3, 1.3]]), np.full(ANGLE_BINS, 12))
    a, k = angle_bin(0.3), int(1.3 / 0.25) - 1
    assert (a, k) == (6, 4)
    assert peak == pytest.approx(10.0)
    assert np.unravel_index(np.argmax(target), target.shape) == (a, k)
    assert target[a, k] == pytest.approx(10.0)
    assert target[(a + 1) % ANGLE_BINS, k] < 10.0 and target[(a + 1) % ANGLE_BINS, k] > 0
    # the Gaussian wraps in angle
    wrapped, _ = T.cwp_target(np.array([[0.0, 1.3]]), np.full(ANGLE_BINS, 12))
    assert wrapped[119, 4] == pytest.approx(wrapped[1, 4]) and wrapped[119, 4] > 1.0


def test_obstacle_mask_zeroes_cells_past_a_blocked_step():
    free = np.full(ANGLE_BINS, 12)
    free[6] = 3  # three free 0.25 m steps along bin 6: cells 0, 1, 2 open
    target, peak = T.cwp_target(np.array([[0.3, 1.3]]), free)
    assert np.all(target[6, 3:] == 0) and target[6, 2] > 0
    assert peak < T.MIN_PEAK  # the waypoint itself is behind the obstacle: dropped from training
    mask = T.obstacle_mask(free)
    assert mask[6].tolist() == [False] * 3 + [True] * 9
    assert not mask[7].any()


def test_at_most_one_waypoint_per_angle_bin_keeps_the_farther():
    binary = T.cwp_binary(np.array([[0.3, 1.3], [0.31, 2.6], [-1.0, 0.8]]))
    assert binary.sum() == 2
    assert binary[6].tolist().index(1.0) == int(2.6 / 0.25) - 1
    assert binary[angle_bin(-1.0), int(0.8 / 0.25) - 1] == 1.0

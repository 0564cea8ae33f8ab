"""The learned (CWP-style) waypoint predictor: conventions, NMS, targets, a tiny training run, the weights."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from tsnav.kernel.protocol import wrap
from tsnav.services.perception.waypoints.base import (
    ANGLE_BINS,
    DISTANCE_BINS,
    MAX_DISTANCE,
    MAX_WAYPOINTS,
    MIN_DISTANCE,
    PanoramaMismatch,
)
from tsnav.services.perception.waypoints.learned import (
    CWPSmall,
    LearnedPredictor,
    WeightsError,
    activate,
    decode,
    default_weights_path,
    heatmap_to_views,
    neighbour_mask,
    nms,
    preprocess_depth,
    save_checkpoint,
    views_to_heatmap,
)
from tsnav.training.waypoints import data
from tsnav.training.waypoints import train as T

TINY = {"channels": (4, 4, 4, 4), "d_model": 16, "heads": 2, "ff": 32, "layers": 2}


def _angle_diff(a: float, b: float) -> float:
    return abs(wrap(a - b))


@pytest.mark.parametrize("b", [0, 1, 4, 5, 6, 30, 59, 60, 90, 115, 119])
def test_roll_puts_each_view_slot_on_its_angle_bin(b):
    """Slot j of view v is angle bin v*10 + j - 5 (view 0 covers bins -5..+4, view 3 is 90 deg right)."""
    v, j = divmod((b + 5) % ANGLE_BINS, 10)
    per_view = torch.zeros(1, 12, 10, DISTANCE_BINS)
    per_view[0, v, j, 3] = 1.0
    heat = views_to_heatmap(per_view)[0]
    assert heat.shape == (ANGLE_BINS, DISTANCE_BINS)
    assert torch.nonzero(heat).tolist() == [[b, 3]]
    assert torch.equal(heatmap_to_views(heat[None]), per_view)


def test_view_centres_are_multiples_of_30_degrees_clockwise():
    per_view = torch.zeros(1, 12, 10, DISTANCE_BINS)
    per_view[0, 3, 5, 7] = 5.0  # the centre slot of view 3, which looks 90 deg clockwise
    wps = decode(activate(views_to_heatmap(per_view)[0], "softmax"), threshold=1e-3)
    assert _angle_diff(wps[0].heading, math.radians(90)) < 1e-9
    assert wps[0].distance == pytest.approx(2.0)


def _peaks(cells: list[tuple[int, int, float]]) -> np.ndarray:
    s = np.zeros((ANGLE_BINS, DISTANCE_BINS))
    for a, d, v in cells:
        s[a, d] = v
    return s


def test_nms_keeps_separated_peaks_and_suppresses_neighbours_in_the_box():
    s = _peaks([(10, 4, 1.0), (17, 9, 0.9), (30, 4, 0.8), (10, 10, 0.7)])
    kept = nms(s, threshold=0.1)
    # (17, 9) is within +-7 angle and +-5 distance of (10, 4); (10, 10) is 6 distance bins away.
    assert [(a, d) for a, d, _ in kept] == [(10, 4), (30, 4), (10, 10)]


def test_nms_wraps_around_zero_degrees():
    s = _peaks([(118, 5, 1.0), (3, 5, 0.9), (60, 5, 0.5)])
    assert [(a, d) for a, d, _ in nms(s, threshold=0.1)] == [(118, 5), (60, 5)]
    s = _peaks([(2, 5, 1.0), (114, 5, 0.9)])  # 8 bins apart across 0: both kept
    assert len(nms(s, threshold=0.1)) == 2


def test_nms_keeps_at_most_five_above_the_threshold():
    s = _peaks([(a, 6, 1.0 - a / 200) for a in range(0, 120, 15)])  # 8 well separated peaks
    kept = nms(s, threshold=0.1)
    assert len(kept) == MAX_WAYPOINTS
    assert [a for a, _, _ in kept] == [0, 15, 30, 45, 60]
    assert len(nms(s, threshold=0.9)) == 2


def test_neighbour_mask_is_circular():
    allowed = ~neighbour_mask()
    assert allowed.shape == (12, 12)
    assert set(torch.nonzero(allowed[0]).flatten().tolist()) == {11, 0, 1}
    assert set(torch.nonzero(allowed[11]).flatten().tolist()) == {10, 11, 0}
    assert set(torch.nonzero(allowed[5]).flatten().tolist()) == {4, 5, 6}
    assert int(allowed.sum()) == 36


def test_attention_reaches_only_neighbours_per_layer():
    """With one layer, perturbing view 6 changes only the outputs of views 5, 6 and 7."""
    torch.manual_seed(0)
    model = CWPSmall({**TINY, "layers": 1, "dropout": 0.0}).eval()
    x = torch.rand(1, 12, 2, 64, 64)
    y = x.clone()
    y[0, 6] = torch.rand(2, 64, 64)
    with torch.inference_mode():
        a, b = heatmap_to_views(model(x)), heatmap_to_views(model(y))
    changed = {v for v in range(12) if not torch.allclose(a[0, v], b[0, v])}
    assert changed == {5, 6, 7}


def test_depth_preprocessing_keeps_metric_scale():
    depth = np.full((12, 256, 256), 2.0, dtype=np.float32)
    depth[0, :4, :4] = 1.0
    x = preprocess_depth(depth, 64)
    assert x.shape == (12, 2, 64, 64)
    assert x[1, 0].max() == pytest.approx(0.2) and x[1, 0].min() == pytest.approx(0.2)  # not min-maxed
    assert x[0, 1, 0, 0] == pytest.approx(0.1) and x[0, 0, 0, 0] == pytest.approx(0.1)


def test_depth_preprocessing_pools_block_means_and_exact_minima():
    depth = np.random.default_rng(0).random((12, 256, 256), dtype=np.float32) * 10
    blocks = depth.reshape(12, 64, 4, 64, 4)
    x = preprocess_depth(depth, 64)
    np.testing.assert_array_equal(x[:, 1], (blocks.min(axis=(2, 4)) / 10).astype(np.float32))
    np.testing.assert_array_equal(x[:, 0], (blocks.mean(axis=(2, 4)) / 10).astype(np.float32))
    with pytest.raises(ValueError, match="cannot be block-pooled"):
        preprocess_depth(depth[:, :250, :250], 64)


@pytest.mark.parametrize("block", [1, 2, 3, 4, 5, 8])
def test_block_means_are_numpy_s_to_the_bit(block):
    from tsnav.services.perception.waypoints.learned import _block_mean

    depth = np.random.default_rng(block).random((3, 12 * block, 12 * block), dtype=np.float32) * 10
    expected = depth.reshape(3, 12, block, 12, block).mean(axis=(2, 4))
    got = _block_mean(depth, 12)
    assert got.dtype == np.float32
    np.testing.assert_array_equal(got, expected)


@pytest.fixture(scope="module")
def house_2000_sample():
    return next(data.iter_samples((2000,), 1, seed=0))


def test_tiny_training_run_saves_and_loads_round_trip(tmp_path, house_2000_sample):
    ds = T.build_dataset((1036,), 2, seed=0)
    assert ds["depth"].shape == (2, 12, 2, 64, 64) and ds["target"].shape == (2, 120, 12)
    model, info = T.fit(ds, ds, TINY, epochs=1, batch_size=2)
    assert len(info["history"]) == 1 and np.isfinite(info["history"][0]["loss"])
    path = tmp_path / "tiny.pt"
    save_checkpoint(path, model, info["best"]["threshold"], info["best"]["activation"])
    a = LearnedPredictor(path, threads=1, threshold=0.0)
    depth = house_2000_sample.depth
    s = a.scores(depth)
    with torch.inference_mode():
        x = torch.from_numpy(preprocess_depth(depth, 64))[None]
        ref = activate(model(x)[0], a.activation)
    np.testing.assert_allclose(s, ref, rtol=0.05, atol=1e-4)  # float16 storage
    save_checkpoint(tmp_path / "again.pt", a.model, a.threshold, a.activation)
    b = LearnedPredictor(tmp_path / "again.pt", threads=1)
    assert np.array_equal(b.scores(depth), s)
    assert a.predict(depth) == b.predict(depth)
    assert len(a.predict(depth)) == MAX_WAYPOINTS  # threshold 0 keeps the top 5


def test_shipped_weights_predict_on_a_real_panorama(house_2000_sample):
    assert default_weights_path().is_file(), "train them: python -m tsnav.training.waypoints.train"
    p = LearnedPredictor()
    assert p.name == "learned"
    wps = p.predict(house_2000_sample.depth, house_2000_sample.rgb)
    assert 1 <= len(wps) <= MAX_WAYPOINTS
    for w in wps:
        assert -math.pi <= w.heading < math.pi
        assert MIN_DISTANCE <= w.distance <= MAX_DISTANCE


def test_missing_weights_give_a_clear_error(tmp_path):
    with pytest.raises(WeightsError, match="not found"):
        LearnedPredictor(tmp_path / "nope.pt")


def test_weights_for_another_input_size_give_a_clear_error(tmp_path):
    path = tmp_path / "tiny.pt"
    save_checkpoint(path, CWPSmall(TINY).eval(), 0.01, "softmax")
    with pytest.raises(WeightsError, match="64px"):
        LearnedPredictor(path, input_size=96)
    p = LearnedPredictor(path)
    with pytest.raises(PanoramaMismatch, match="256"):  # the sender's panorama, not the weights
        p.predict(np.zeros((12, 128, 128), np.float32))
    (tmp_path / "junk.pt").write_bytes(b"not a checkpoint")
    with pytest.raises(WeightsError):
        LearnedPredictor(tmp_path / "junk.pt")

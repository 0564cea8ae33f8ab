"""Fitting the tagger: labels, vocabulary, a tiny fit saved and loaded."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from tsnav.services.perception import tagger as T
from tsnav.training import tagger as TF
from tsnav.world.house import ROOM_TYPES

TINY = (4, 4, 4)


def test_view_labels_from_a_synthetic_segmentation_view():
    objects = np.full((128, 128), -1, np.int16)
    rooms = np.full((128, 128), -1, np.int16)
    objects[:20, :20] = 0  # 400 px = 2.4 %: present
    objects[100:110, 100:110] = 1  # 100 px = 0.6 %: below 1 %
    objects[50:60, :20] = 2  # same category as id 0: fractions add up
    rooms[:, :80] = 1
    rooms[:, 80:] = 0
    cats = ["sofa", "floor_lamp", "sofa"]
    fractions, room = TF.view_labels(objects, rooms, cats, ["kitchen", "bedroom"])
    assert fractions.shape == (len(T.CATEGORIES),)
    assert fractions[T.CATEGORIES.index("sofa")] == pytest.approx(600 / 128**2)
    assert fractions[T.CATEGORIES.index("floor_lamp")] == pytest.approx(100 / 128**2)
    assert room == ROOM_TYPES.index("bedroom")
    y = TF.targets(fractions[None], ["floor_lamp", "sofa"])
    assert y.tolist() == [[0.0, 1.0]]
    assert TF.view_labels(objects, np.full_like(rooms, -1), cats, ["kitchen", "bedroom"])[1] == -1


def test_vocabulary_keeps_categories_with_enough_views():
    f = np.zeros((40, len(T.CATEGORIES)), np.float32)
    f[:30, 0] = 0.05
    f[:29, 1] = 0.05
    f[:, 2] = 0.005  # never covers 1 %
    assert TF.vocabulary_of(f, 30) == [T.CATEGORIES[0]]


def test_tiny_training_run_saves_and_loads_identically(tmp_path):
    rng = np.random.default_rng(0)
    rgb = rng.integers(0, 256, (12, 32, 32, 3), dtype=np.uint8)
    tags = (rng.random((12, 3)) < 0.5).astype(np.float32)
    room = rng.integers(-1, len(ROOM_TYPES), 12)
    model = TF.fit(rgb, tags, room, 3, TINY, epochs=1, batch=4)
    vocab = ["sofa", "tv_stand", "bed"]
    path = tmp_path / "tagger.pt"
    TF.save_weights(path, model, vocab, 0.5, {"input_size": 32, "channels": TINY})
    tagger = T.Tagger(path)
    assert tagger.vocabulary == vocab and tagger.threshold == 0.5 and tagger.input_size == 32
    saved = model.state_dict()
    assert saved and tagger.model.state_dict().keys() == saved.keys()  # every tensor, none missing
    for k, v in tagger.model.state_dict().items():
        assert torch.equal(v, saved[k]), k  # fit() already rounded the weights to float16
    for k in range(3):
        probs, room_probs = T.predict(model, rgb[k : k + 1])
        tp, rp = tagger.probabilities(rgb[k])
        np.testing.assert_array_equal(tp, probs[0])
        np.testing.assert_array_equal(rp, room_probs[0])
    found, room_type, p = tagger.tags(rgb[0])
    assert all(c in vocab and 0.5 <= q <= 1 for c, q in found)
    assert room_type in ROOM_TYPES and 0 < p <= 1
    # larger views are downsampled to the model's input size
    big = np.repeat(np.repeat(rgb[0], 3, 0), 3, 1)
    assert len(tagger.probabilities(big)[0]) == 3

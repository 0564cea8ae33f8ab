"""Fitting the group reader: the groups and their labels, a fit that learns, the files it writes."""

from __future__ import annotations

import json
import shutil

import numpy as np
import torch

from tsnav.services.perception import group_reader as G
from tsnav.services.perception import segmenter as S
from tsnav.training import group_reader as GF


def test_each_group_is_labelled_with_what_its_pixels_show():
    seg = S.Segmenter(threads=1, groups=False)
    data = GF.group_examples((5240,), 1, seg, cache=False)
    n = len(data["y"])
    assert n > 0 and data["X"].shape == (n, G.feature_count(len(S.CLASSES), len(S.ROOM_TYPES), 15))
    assert ((data["y"] >= 0) & (data["y"] < len(S.CLASSES))).all()
    assert (data["pixels_said"] >= 2).all() and (data["house"] == 5240).all()
    assert (data["distance"] > 0).all()
    # most groups are what their pixels say; the ones that are not are what the reader is for
    assert 0.2 < np.mean(data["y"] == data["pixels_said"]) < 1


def test_a_fit_learns_the_labels():
    rng = np.random.default_rng(0)
    features = G.feature_count(len(S.CLASSES), len(S.ROOM_TYPES), len(S.COLOUR_WORDS))
    y = rng.integers(0, 2, 400) * 3 + 2  # two categories
    x = rng.normal(size=(400, features)).astype(np.float32)
    x[:, 7] += 8 * (y == 5)  # told apart by one feature, far off the others' scale
    x[:, 7] *= 100
    model = GF.fit_reader({"X": x, "y": y.astype(np.int16)}, epochs=100)  # two batches an epoch
    said = model(torch.from_numpy(x)).argmax(1).numpy()
    assert np.mean(said == y) > 0.95
    assert model.scale[7] > 100  # the features are standardised inside the model


def test_training_writes_a_reader_the_segmenter_reads(tmp_path):
    shutil.copy(S.default_weights_path(), tmp_path / S.WEIGHTS_FILE)
    card = GF.train_group_reader(
        tmp_path, tmp_path / S.WEIGHTS_FILE, (5240,), 1, epochs=1, heldout_per_house=1, cache=False
    )
    assert json.loads((tmp_path / G.READER_CARD_FILE).read_text()) == card
    assert (tmp_path / G.READER_README_FILE).read_text() == GF.reader_readme(card)
    held = card["heldout_train_houses"]
    assert held["groups"] > 0 and 0 <= held["accuracy_reader"] <= 1 and 0 <= held["accuracy_pixels"] <= 1
    assert card["command"] == "tsnav train groups --houses 5240-5240 --per-house 1 --epochs 1 --threads 1"
    seg = S.Segmenter(tmp_path / S.WEIGHTS_FILE, threads=1)
    assert seg.reader is not None and seg.reader.classes == S.CLASSES


def test_the_reader_fits_on_houses_no_split_and_no_segmenter_fit_uses():
    from tsnav.dataset.build import SPLIT_SPECS
    from tsnav.training import segmenter as SF

    houses = set(GF.HOUSES)
    assert not houses & (set(SF.EXTRA_HOUSES) | set(SF.FIT_HOUSES) | set(SF.HELDOUT_HOUSES))
    for split, spec in SPLIT_SPECS.items():
        assert not houses & set(spec.houses), split

"""Fitting the segmenter: labels, tiny fits, the houses it may see, the card."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from tsnav.services.perception import segmenter as S
from tsnav.training import segmenter as SF
from tsnav.world.house import ROOM_TYPES

TINY = {"input_size": 16, "channels": (4, 4, 4, 4, 4), "decoder": (4, 4, 4)}


def test_pixel_labels_from_a_synthetic_segmentation():
    objects = np.full((1, 4, 4), -1, np.int16)
    rooms = np.full((1, 4, 4), -1, np.int16)
    rooms[0, :, :2] = 0  # the agent's room
    rooms[0, :, 2:] = 1  # another, seen through a doorway
    objects[0, 0, 0] = 1  # a sofa in room 0
    rooms[0, 3, 3] = -1  # a door frame: nothing
    y = SF.pixel_labels(objects, rooms, 0, ["bed", "sofa"], ["red", "blue"], ["kitchen", "bedroom"])
    assert y.shape == (1, 4, 4, 4) and y.dtype == np.int8
    cls, rtype, same, colour = y[0]
    assert cls[0, 0] == 2 + S.CATEGORIES.index("sofa") and colour[0, 0] == S.COLOUR_WORDS.index("blue")
    assert cls[1, 0] == S.STRUCTURE and colour[1, 0] == -1
    assert cls[3, 3] == S.NOTHING and rtype[3, 3] == -1 and same[3, 3] == -1
    assert rtype[0, 0] == ROOM_TYPES.index("kitchen") and rtype[0, 3] == ROOM_TYPES.index("bedroom")
    assert same[0, 0] == 1 and same[0, 3] == 0
    unknown = SF.pixel_labels(objects, rooms, None, ["bed", "sofa"], ["red", "blue"], ["kitchen", "bedroom"])
    assert (unknown[0, 2] == -1).all()  # no agent's room: "same room" is not labelled


def test_tiny_training_run_saves_and_loads_identically(tmp_path):
    rng = np.random.default_rng(0)
    x = rng.random((6, S.INPUT_CHANNELS, 16, 16)).astype(np.float16)
    labels = np.stack(
        [
            rng.integers(0, len(S.CLASSES), (6, 16, 16)),
            rng.integers(-1, len(ROOM_TYPES), (6, 16, 16)),
            rng.integers(-1, 2, (6, 16, 16)),
            rng.integers(-1, len(S.COLOUR_WORDS), (6, 16, 16)),
        ],
        axis=1,
    ).astype(np.int8)
    model = SF.fit(x, labels, TINY, epochs=1, batch=3)
    path = tmp_path / "segmenter.pt"
    SF.save_weights(path, model, TINY)
    seg = S.Segmenter(path)
    assert seg.input_size == 16
    saved = model.state_dict()
    assert saved and seg.model.state_dict().keys() == saved.keys()  # every tensor, none missing
    for k, v in seg.model.state_dict().items():
        assert torch.equal(v, saved[k]), k  # fit() already rounded the weights to float16
    a, b = S.predict_maps(model, x), S.predict_maps(seg.model, x)
    for k in a:
        np.testing.assert_array_equal(a[k], b[k])
    # the model fits channels-last; the file holds every tensor in the usual layout all the same
    stored = torch.load(path, weights_only=True)["state_dict"]
    assert all(t.is_contiguous() for t in stored.values())
    metrics = SF.evaluate_maps(a, labels)
    assert 0 <= metrics["mean_iou"] <= 1 and set(metrics["per_class_iou"]) <= set(S.CLASSES)


def test_fitting_goes_on_from_saved_weights(tmp_path):
    rng = np.random.default_rng(1)
    x = rng.random((6, S.INPUT_CHANNELS, 16, 16)).astype(np.float16)
    labels = np.zeros((6, 4, 16, 16), np.int8)
    labels[:, 0] = S.STRUCTURE  # one class everywhere: more fitting can only make it surer
    labels[:, 1:] = -1
    first = SF.fit(x, labels, TINY, epochs=1, batch=3, lr=1e-2)
    path = tmp_path / "segmenter.pt"
    SF.save_weights(path, first, TINY)
    before = S.predict_maps(first, x)["cls_p"].astype(np.float32).mean()
    start, _ = S.load_weights(path)
    again = SF.fit(x, labels, TINY, epochs=3, batch=3, lr=1e-2, init=start)
    assert again is start  # the loaded model was fitted further, not a fresh one
    assert S.predict_maps(again, x)["cls_p"].astype(np.float32).mean() > before


def test_no_house_the_segmenter_is_fitted_on_is_an_evaluation_house():
    from tsnav.dataset.build import SPLIT_SPECS

    fitted = set(SF.FIT_HOUSES) | set(SF.EXTRA_HOUSES)
    assert not fitted & set(SF.HELDOUT_HOUSES)
    for split, spec in SPLIT_SPECS.items():
        if split not in ("train", "val_seen", "rxr_val_seen"):  # those reuse the train houses
            assert not fitted & set(spec.houses), split
        assert not set(SF.EXTRA_HOUSES) & set(spec.houses), split


def test_extra_houses_are_a_seed_range_and_never_an_evaluation_house():
    assert SF.parse_houses("5000-5239") == tuple(range(5000, 5240)) and SF.parse_houses("5001") == (5001,)
    for bad in ("5239-5000", "five", "5000-"):
        with pytest.raises(ValueError, match="range"):
            SF.parse_houses(bad)
    SF.check_extra_houses(range(5000, 5240))
    with pytest.raises(ValueError, match="train"):
        SF.check_extra_houses([1036])  # a held-out train house stays held out
    with pytest.raises(ValueError, match="val_unseen"):
        SF.check_extra_houses([5000, 2003])
    with pytest.raises(ValueError, match="test"):
        SF.train_segmenter(extra_houses=(3001,), cache=False)  # refused before anything renders


def test_rendering_skips_a_node_the_agent_does_not_fit_at(monkeypatch):
    from tsnav.services.sim.world import PoseError, World

    real, calls = World.reset, []

    def reset(self, x, y, heading):
        calls.append((x, y))
        if len(calls) == 1:
            raise PoseError(f"pose ({x:.2f}, {y:.2f}) collides with the brown console table")
        return real(self, x, y, heading)

    monkeypatch.setattr(World, "reset", reset)
    data = SF.render_dataset([4], 2, 16, cache=False)
    assert len(calls) == 3 and len(set(calls)) == 3  # the refused node, then two others
    assert len(data["x"]) == 2 * SF.VIEWS_KEPT and (data["house"] == 4).all()


def test_iou_table_on_a_hand_worked_case():
    truth = np.array([0, 0, 1, 1, 2])
    pred = np.array([0, 1, 1, 1, 0])
    iou, support = SF.iou_table(pred, truth, 4)
    assert iou[0] == pytest.approx(1 / 3) and iou[1] == pytest.approx(2 / 3) and iou[2] == 0
    assert math.isnan(iou[3]) and support.tolist() == [2, 2, 1, 0]


def test_a_card_records_each_earlier_fit_it_went_on_from():
    first = {"command": "tsnav train segmenter", "data": {"extra_houses": [5000, 5119]},
             "training": {"epochs": 5, "wall_s": 600.0, "init": None}}  # fmt: skip
    second = {"command": "tsnav train segmenter --init a.pt", "data": {"extra_houses": [5000, 5239]},
              "training": {"epochs": 3, "wall_s": 1200.0, "init": SF.init_record("a.pt", first)}}  # fmt: skip
    chain = SF.init_record("b.pt", second)
    assert chain["init"]["command"] == "tsnav train segmenter" and chain["init"]["extra_houses"] == [
        5000,
        5119,
    ]
    text = SF._chain(chain)
    assert text.index("--init a.pt") < text.index("`tsnav train segmenter` (5 epochs; 10 minutes")
    assert "extra houses 5000-5239" in text and SF.init_record("c.pt", None) == {
        "weights": "c.pt",
        "command": None,
    }

"""The `tagger` describer: labels from segmentation, the model, a tiny training run, the shipped weights."""

from __future__ import annotations

import math
import time

import numpy as np
import pytest
import torch

from tsnav.services.perception import tagger as T
from tsnav.world.catalogue import CATALOGUE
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
    fractions, room = T.view_labels(objects, rooms, cats, ["kitchen", "bedroom"])
    assert fractions.shape == (len(T.CATEGORIES),)
    assert fractions[T.CATEGORIES.index("sofa")] == pytest.approx(600 / 128**2)
    assert fractions[T.CATEGORIES.index("floor_lamp")] == pytest.approx(100 / 128**2)
    assert room == ROOM_TYPES.index("bedroom")
    y = T.targets(fractions[None], ["floor_lamp", "sofa"])
    assert y.tolist() == [[0.0, 1.0]]
    assert T.view_labels(objects, np.full_like(rooms, -1), cats, ["kitchen", "bedroom"])[1] == -1


def test_vocabulary_keeps_categories_with_enough_views():
    f = np.zeros((40, len(T.CATEGORIES)), np.float32)
    f[:30, 0] = 0.05
    f[:29, 1] = 0.05
    f[:, 2] = 0.005  # never covers 1 %
    assert T.vocabulary_of(f, 30) == [T.CATEGORIES[0]]


def test_model_output_shapes():
    m = T.TaggerNet(7, len(ROOM_TYPES), TINY)
    tags, room = m(torch.rand(5, 3, 32, 32))
    assert tags.shape == (5, 7) and room.shape == (5, len(ROOM_TYPES))


def test_tiny_training_run_saves_and_loads_identically(tmp_path):
    rng = np.random.default_rng(0)
    rgb = rng.integers(0, 256, (12, 32, 32, 3), dtype=np.uint8)
    tags = (rng.random((12, 3)) < 0.5).astype(np.float32)
    room = rng.integers(-1, len(ROOM_TYPES), 12)
    model = T.fit(rgb, tags, room, 3, TINY, epochs=1, batch=4)
    vocab = ["sofa", "tv_stand", "bed"]
    path = tmp_path / "tagger.pt"
    T.save_weights(path, model, vocab, 0.5, {"input_size": 32, "channels": TINY})
    tagger = T.Tagger(path)
    assert tagger.vocabulary == vocab and tagger.threshold == 0.5 and tagger.input_size == 32
    saved = model.state_dict()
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


@pytest.fixture(scope="module")
def shipped():
    if not T.default_weights_path().is_file():
        pytest.fail(f"shipped tagger weights missing at {T.default_weights_path()}")
    return T.Tagger(threads=1)


@pytest.fixture(scope="module")
def house_2000_panorama():
    from tsnav.services.sim.world import World
    from tsnav.world.generator import generate_house

    world = World(generate_house(2000))
    grid = world.grid
    cell = np.argwhere(grid.clearance == grid.clearance.max())[0]
    xy = grid.spec.centre_of(cell[None])[0]
    assert grid.is_navigable(xy)
    world.reset(float(xy[0]), float(xy[1]), 0.0)
    pano = world.panorama()
    world.close()
    return pano


def test_shipped_weights_are_small_and_documented(shipped):
    import json

    path = T.default_weights_path()
    assert path.stat().st_size < 3_000_000
    card = json.loads((path.parent / T.CARD_FILE).read_text())
    assert card["vocabulary"] == shipped.vocabulary
    assert set(shipped.vocabulary) <= set(CATALOGUE)
    assert card["threshold"] == pytest.approx(shipped.threshold)
    assert "val_unseen" in card and 0 < card["val_unseen"]["precision"] <= 1


def test_shipped_weights_tag_a_real_view(shipped, house_2000_panorama):
    from tsnav.services.perception.views import candidate_view

    rgb = house_2000_panorama.rgb
    found_any = []
    for heading in np.linspace(0, 2 * math.pi, 6, endpoint=False):
        view = candidate_view(rgb, float(heading))
        found, room, p = shipped.tags(view)
        assert room in ROOM_TYPES and 0 < p <= 1
        assert all(c in shipped.vocabulary and shipped.threshold <= q <= 1 for c, q in found)
        assert [q for _, q in found] == sorted((q for _, q in found), reverse=True)
        found_any += found
    assert found_any, "no tag in any of six views of house 2000"
    view = candidate_view(rgb, 0.0)
    shipped.tags(view)
    t0 = time.perf_counter()
    for _ in range(10):
        shipped.tags(view)
    assert (time.perf_counter() - t0) / 10 < 0.05  # a few ms on one core; generous for a loaded CI box


def test_describe_with_tags_text(shipped, house_2000_panorama):
    from tsnav.services.perception.views import candidate_view

    view = candidate_view(house_2000_panorama.rgb, -0.5)
    text, found, room, leads = T.describe_with_tags(shipped, -0.5, 1.84, view)
    assert text.startswith("1.8 m slightly left towards ")
    assert "_" not in text and leads is None and room in ROOM_TYPES
    assert room.replace("_", " ") in text.split(";")[0]
    names = {c.replace("_", " ") for c in shipped.vocabulary}
    if ";" in text:
        listed = text.split("; ", 1)[1].split(", ")
        assert 1 <= len(listed) <= T.MAX_TAGS
        for item in listed:
            article, name = item.split(" ", 1)
            assert article in ("a", "an") and name in names
        assert [c.replace("_", " ") for c, _ in found[: len(listed)]] == [i.split(" ", 1)[1] for i in listed]
    else:
        assert found == []

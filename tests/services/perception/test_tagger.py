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


def test_model_output_shapes():
    m = T.TaggerNet(7, len(ROOM_TYPES), TINY)
    tags, room = m(torch.rand(5, 3, 32, 32))
    assert tags.shape == (5, 7) and room.shape == (5, len(ROOM_TYPES))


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

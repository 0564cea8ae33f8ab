"""The segmenter's group reader: its features, how it names groups again (or drops them), the weights it
is bound to, and the shipped one."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
import torch

from tsnav.services.perception import group_reader as G
from tsnav.services.perception import segmenter as S
from tsnav.services.perception.checkpoints import save_half
from tsnav.services.perception.core import read_panorama
from tsnav.training.group_reader import reader_readme
from tsnav.world.house import ROOM_TYPES


def _maps(cls: np.ndarray, dist: float = 2.0, height: float = 0.5) -> S.PanoramaMaps:
    """Hand-made maps over a 12-view panorama, every pixel `dist` m away and `height` m up, the class
    probabilities one-hot at 0.9 on `cls`."""
    views, size = cls.shape[:2]
    azimuth, _, _ = S.pixel_geometry(size, views)
    room = np.zeros((views, len(ROOM_TYPES), size, size), np.float16)
    room[:, ROOM_TYPES.index("kitchen")] = 1
    colour = np.zeros((views, len(S.COLOUR_WORDS), size, size), np.float16)
    colour[:, S.COLOUR_WORDS.index("white")] = 1
    probs = np.full((*cls.shape, len(S.CLASSES)), 0.1 / (len(S.CLASSES) - 1), np.float16)
    np.put_along_axis(probs, cls[..., None].astype(np.int64), 0.9, -1)
    return S.PanoramaMaps(
        cls.astype(np.int16),
        np.full(cls.shape, 0.9, np.float16),
        room,
        np.ones(cls.shape, np.float16),
        colour,
        azimuth,
        np.full(cls.shape, dist, np.float32),
        np.full(cls.shape, height, np.float32),
        probs=probs,
    )


def _class(name: str) -> int:
    return 2 + S.CATEGORIES.index(name)


def _reader(tmp_path, says: str | dict[str, float]) -> G.GroupReader:
    """A reader whose network names every group `says` (a category, "structure" or "nothing"), or
    gives every group these logits (the other classes' are -5)."""
    logits = {says: 5.0} if isinstance(says, str) else says
    features = G.feature_count(len(S.CLASSES), len(ROOM_TYPES), len(S.COLOUR_WORDS))
    net = G.GroupNet(features, len(S.CLASSES))
    with torch.no_grad():
        last = net.net[-1]
        last.weight.zero_()
        last.bias.fill_(-5.0)
        for name, logit in logits.items():
            last.bias[S.CLASSES.index(name)] = logit
    weights = tmp_path / "segmenter.pt"
    weights.write_bytes(b"the segmenter weights the reader was fitted on")
    path = tmp_path / G.READER_FILE
    save_half(
        path,
        net,
        G.FORMAT_VERSION,
        classes=list(S.CLASSES),
        features=features,
        segmenter_sha256=G.file_digest(weights),
    )
    return G.GroupReader(path, weights)


def test_a_groups_features_are_its_probabilities_size_and_extent():
    cls = np.full((12, 16, 16), S.STRUCTURE)
    cls[0, 4:12, 6:10] = _class("sofa")
    maps = _maps(cls, dist=2.5, height=0.4)
    ((c, pixels, sure),) = S._pixel_groups(maps, S._near(maps, 0.0), S._min_pixels(maps))
    x = G.group_features(maps, pixels)
    n = len(S.CLASSES)
    assert c == _class("sofa") and len(pixels) == 32 and sure == pytest.approx(0.9, abs=1e-3)
    assert x.shape == (G.feature_count(n, len(ROOM_TYPES), len(S.COLOUR_WORDS)),) and x.dtype == np.float32
    assert x[:n].argmax() == _class("sofa") and x[_class("sofa")] == pytest.approx(0.9, abs=1e-3)
    geometry = x[2 * n : 2 * n + G.GEOMETRY]
    assert geometry[0] == pytest.approx(math.log(32)) and geometry[1] == pytest.approx(2.5)
    assert geometry[2:5] == pytest.approx([0.4] * 3)  # its heights' percentiles
    assert geometry[5] < 0 < geometry[7]  # across its bearing it spans both sides


def test_features_need_the_class_probabilities():
    cls = np.full((12, 16, 16), _class("sofa"))
    maps = _maps(cls)
    maps.probs = None
    with pytest.raises(ValueError, match="probabilities"):
        G.group_features(maps, np.arange(10))


def test_the_reader_names_a_group_again(tmp_path):
    cls = np.full((12, 16, 16), S.STRUCTURE)
    cls[0, 4:12, 6:10] = _class("sofa")
    maps = _maps(cls)
    assert [g.name for g in S.object_groups(maps, 0.0)] == ["white sofa"]
    groups = S.object_groups(maps, 0.0, _reader(tmp_path, "sideboard"))
    assert [(g.name, g.pixels) for g in groups] == [("white sideboard", 32)]
    assert groups[0].confidence > 0.99  # the reader's probability, not the pixels'


def test_the_reader_drops_what_it_reads_as_wall_or_nothing(tmp_path):
    cls = np.full((12, 16, 16), S.STRUCTURE)
    cls[0, 4:12, 6:10] = _class("wardrobe")
    for says in ("structure", "nothing"):
        text, seen, _, _ = S.describe_pixels(_maps(cls), 0.0, 2.0, _reader(tmp_path, says))
        assert seen == [] and "wardrobe" not in text


def test_an_unsure_reader_leaves_the_pixels_name(tmp_path):
    cls = np.full((12, 16, 16), S.STRUCTURE)
    cls[0, 4:12, 6:10] = _class("sofa")
    maps = _maps(cls)
    unsure = _reader(tmp_path, {"sideboard": 1.0, "sofa": 0.6})  # sideboard at 0.56
    assert S.READER_RENAME_P > 0.56 and [g.name for g in S.object_groups(maps, 0.0, unsure)] == ["white sofa"]
    wall = _reader(tmp_path, {"structure": 0.0, "nothing": 0.0, "sofa": 0.2})  # 0.56 wall or nothing
    assert S.READER_DROP_P > 0.56 and [g.name for g in S.object_groups(maps, 0.0, wall)] == ["white sofa"]


def test_one_thing_read_as_two_look_alikes_is_one_thing_again(tmp_path):
    cls = np.full((12, 16, 16), S.STRUCTURE)
    cls[0, 4:12, 6:8] = _class("sofa")  # the same place on the floor, two classes
    cls[0, 4:12, 8:10] = _class("dresser")
    maps = _maps(cls)
    assert sorted(g.name for g in S.object_groups(maps, 0.0)) == ["white dresser", "white sofa"]
    groups = S.object_groups(maps, 0.0, _reader(tmp_path, "sideboard"))
    assert [(g.name, g.pixels) for g in groups] == [("white sideboard", 32)]


def test_two_things_of_one_class_apart_stay_two(tmp_path):
    cls = np.full((12, 16, 16), S.STRUCTURE)
    cls[0, 4:12, 6:10] = _class("sofa")
    cls[6, 4:12, 6:10] = _class("armchair")  # behind, at 2 m: 4 m off
    maps = _maps(cls)
    near = np.ones_like(maps.cls, bool)
    groups = S._groups(maps, near, S._min_pixels(maps), _reader(tmp_path, "armchair"))
    assert [g.name for g in groups] == ["white armchair", "white armchair"]


def test_a_reader_fitted_on_other_segmenter_weights_is_refused(tmp_path):
    reader = _reader(tmp_path, "sofa")
    other = tmp_path / "other.pt"
    other.write_bytes(b"other weights")
    with pytest.raises(G.ReaderWeightsError, match="other segmenter weights"):
        G.GroupReader(reader.path, other)
    with pytest.raises(G.ReaderWeightsError, match="tsnav train groups"):
        G.GroupReader(tmp_path / "nope.pt", other)


def test_the_segmenter_reads_its_groups_again_unless_told_not_to(tmp_path):
    assert S.Segmenter(threads=1).reader is not None  # the shipped weights have their reader
    assert S.Segmenter(threads=1, groups=False).reader is None
    alone = tmp_path / S.WEIGHTS_FILE  # weights with no reader beside them
    alone.write_bytes(S.default_weights_path().read_bytes())
    assert S.Segmenter(alone, threads=1).reader is None
    with pytest.raises(G.ReaderWeightsError, match="not found"):
        S.Segmenter(alone, threads=1, groups=True)


def test_the_shipped_reader_names_groups_better_than_their_pixels():
    card = json.loads((S.default_weights_path().parent / G.READER_CARD_FILE).read_text())
    held = card["heldout_train_houses"]
    assert card["segmenter_sha256"] == G.file_digest(S.default_weights_path())
    assert held["accuracy_reader"] > held["accuracy_pixels"] and held["groups"] > 1000
    assert held["near_accuracy_reader"] > held["near_accuracy_pixels"]
    assert card["command"].startswith("tsnav train groups")
    assert (S.default_weights_path().parent / G.READER_FILE).stat().st_size < 200_000
    assert (S.default_weights_path().parent / G.READER_README_FILE).read_text() == reader_readme(card)


def test_the_segmenters_maps_carry_the_probabilities_the_reader_reads(observation):
    pano = read_panorama(observation)
    seg = S.Segmenter(threads=1)
    maps = seg.segment(pano["rgb"], pano["depth"])
    assert maps.probs is not None and maps.probs.shape == (*maps.cls.shape, len(S.CLASSES))
    assert (maps.probs.argmax(-1) == maps.cls).mean() > 0.999  # float16 rounding may tie a few
    assert S.Segmenter(threads=1, groups=False).segment(pano["rgb"], pano["depth"]).probs is None

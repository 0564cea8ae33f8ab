"""The `segmenter` describer: labels from segmentation, the model, a tiny training run, the shipped weights,
and a describer that reads only RGB-D and writes what the reasoner parses."""

from __future__ import annotations

import json
import math
import re

import numpy as np
import pytest
import torch

from tsnav.llm.wire import candidate_from
from tsnav.services.perception import segmenter as S
from tsnav.services.perception.core import Perception
from tsnav.services.planner.backends.rules_now import described_bearings, described_names
from tsnav.training import segmenter as SF
from tsnav.world.catalogue import CATALOGUE
from tsnav.world.house import ROOM_TYPES

TINY = {"input_size": 16, "channels": (4, 4, 4, 4, 4), "decoder": (4, 4, 4)}


def test_model_input_is_rgb_and_geometry_from_depth():
    rgb = np.full((12, 32, 32, 3), 255, np.uint8)
    depth = np.full((12, 40, 40), 2.0, np.float32)
    x = S.model_input(rgb, depth, 8)
    assert x.shape == (12, S.INPUT_CHANNELS, 8, 8) and x.dtype == np.float32
    assert np.allclose(x[:, :3], 0.5) and np.allclose(x[:, 3], 0.2)
    # a pixel below the horizon at 2 m depth is lower than the camera, one above it higher
    assert (x[:, 5, -1] < 1.25 / 3).all() and (x[:, 5, 0] > 1.25 / 3).all()


def test_model_output_shapes():
    m = S.SegmenterNet(TINY["channels"], TINY["decoder"])
    cls, room, same, colour = m(torch.rand(3, S.INPUT_CHANNELS, 16, 16))
    assert cls.shape == (3, len(S.CLASSES), 16, 16) and room.shape == (3, len(ROOM_TYPES), 16, 16)
    assert same.shape == (3, 16, 16) and colour.shape == (3, len(S.COLOUR_WORDS), 16, 16)


def _maps(cls: np.ndarray, same: float = 1.0, room: str = "kitchen", dist: float = 2.0) -> S.PanoramaMaps:
    """Hand-made maps over a 12-view panorama of 16 x 16 pixels, every pixel `dist` m away."""
    views, size = cls.shape[:2]
    azimuth, _, _ = S.pixel_geometry(size, views)
    one_hot = np.zeros((views, len(ROOM_TYPES), size, size), np.float16)
    one_hot[:, ROOM_TYPES.index(room)] = 1
    colour = np.zeros((views, len(S.COLOUR_WORDS), size, size), np.float16)
    colour[:, S.COLOUR_WORDS.index("white")] = 1
    return S.PanoramaMaps(
        cls.astype(np.int16),
        np.full(cls.shape, 0.9, np.float16),
        one_hot,
        np.full(cls.shape, same, np.float16),
        colour,
        azimuth,
        np.full(cls.shape, dist, np.float32),
        np.full(cls.shape, 0.5, np.float32),
        here=ROOM_TYPES.index("bedroom"),
    )


def test_describe_pixels_names_objects_in_the_window_only():
    cls = np.full((12, 16, 16), S.STRUCTURE)
    fridge = 2 + S.CATEGORIES.index("refrigerator")
    cls[0, 4:12, 6:10] = fridge  # view 0's centre: ahead
    cls[6, 4:12, 6:10] = 2 + S.CATEGORIES.index("bed")  # behind
    text, seen, here, leads = S.describe_pixels(_maps(cls), 0.0, 1.84)
    assert [o.name for o in seen] == ["white refrigerator"] and here == "bedroom" and leads is None
    assert text == "1.8 m ahead in the bedroom; a white refrigerator 2.0 m ahead"
    assert abs(seen[0].heading) < math.radians(5)


def test_a_window_found_on_one_row_per_view_is_the_window_of_every_pixel():
    maps = _maps(np.full((12, 16, 16), S.STRUCTURE))
    assert maps.azimuth_row is not None and maps.azimuth_row.shape == (12, 1, 16)
    tilted = _maps(np.full((12, 16, 16), S.STRUCTURE))
    tilted.azimuth = tilted.azimuth + np.linspace(0, 0.3, 16)[None, :, None]  # rows that differ
    assert tilted.azimuth_row is None
    for m in (maps, tilted):
        for heading in np.linspace(-math.pi, math.pi, 37):
            every = np.abs((m.azimuth - heading + math.pi) % (2 * math.pi) - math.pi) <= S.WINDOW
            assert np.array_equal(S._near(m, heading), every)


def test_object_groups_carry_their_size_and_confidence_largest_first():
    cls = np.full((12, 16, 16), S.STRUCTURE)
    cls[0, 4:12, 6:10] = 2 + S.CATEGORIES.index("refrigerator")  # 32 pixels ahead
    cls[0, 12:14, 4:8] = 2 + S.CATEGORIES.index("bed")  # 8, below it
    groups = S.object_groups(_maps(cls), 0.0)
    assert [(g.name, g.pixels) for g in groups] == [("white refrigerator", 32), ("white bed", 8)]
    assert all(g.confidence == pytest.approx(0.9, abs=1e-3) and g.distance == 2.0 for g in groups)


def test_describe_pixels_names_a_doorway_into_another_room():
    cls = np.full((12, 16, 16), S.STRUCTURE)
    text, seen, here, leads = S.describe_pixels(_maps(cls, same=0.0, room="kitchen"), 0.5, 2.0)
    assert leads == "kitchen" and here == "bedroom" and seen == []
    assert text == "a doorway into a kitchen 2.0 m slightly right"


@pytest.fixture(scope="module")
def shipped():
    if not S.default_weights_path().is_file():
        pytest.fail(f"shipped segmenter weights missing at {S.default_weights_path()}")
    return S.Segmenter(threads=1)


def test_shipped_weights_are_small_and_documented(shipped):
    path = S.default_weights_path()
    assert path.stat().st_size < 3_000_000
    card = json.loads((path.parent / S.CARD_FILE).read_text())
    assert card["classes"] == list(S.CLASSES) and set(S.CATEGORIES) == set(CATALOGUE)
    assert card["config"]["input_size"] == shipped.input_size
    for key in ("heldout_train_houses", "val_seen_houses"):
        assert 0 < card[key]["mean_iou"] <= 1 and card[key]["per_class_iou"]["structure"]["iou"] > 0.5
    assert (path.parent / "README.md").read_text() == SF.card_readme(card)  # the card, as markdown
    assert card["data"]["extra_houses"] == [min(SF.EXTRA_HOUSES), max(SF.EXTRA_HOUSES)]
    step, steps = card["training"]["init"], 0  # every fit that made the weights, with its command
    while step:
        assert step["command"].startswith("tsnav train segmenter") and step["epochs"] and step["extra_houses"]
        assert step["command"] in card_text(path)
        step, steps = step.get("init"), steps + 1
    assert steps >= 1


def card_text(path):
    return (path.parent / "README.md").read_text()


def _strip_segmentation(pano: dict) -> dict:
    return {k: v for k, v in pano.items() if k not in ("objects", "rooms", "labels")}


def _garbage_segmentation(pano: dict) -> dict:
    rng = np.random.default_rng(1)
    out = dict(pano)
    out["objects"] = rng.integers(-1, 50, pano["objects"].shape).astype(np.int16)
    out["rooms"] = rng.integers(-1, 8, pano["rooms"].shape).astype(np.int16)
    out["labels"] = {
        "objects": {str(i): ["pink", "piano"] for i in range(50)},
        "rooms": {str(i): "laundry" for i in range(8)},
    }
    return out


def test_the_segmenter_reads_no_segmentation(shipped, observation):
    perception = Perception()
    perception._segmenter = shipped
    replies = [
        perception.candidates({"panorama": p, "describer": "segmenter"})
        for p in (
            observation["panorama"],
            _strip_segmentation(observation["panorama"]),
            _garbage_segmentation(observation["panorama"]),
        )
    ]
    fields = ("description", "room", "leads_to", "objects")
    first = [{k: c.get(k) for k in fields} for c in replies[0]["candidates"]]
    assert first and all(c["description"] for c in first)
    for r in replies[1:]:
        assert r["describer"] == "segmenter"
        assert [{k: c.get(k) for k in fields} for c in r["candidates"]] == first


_PART = re.compile(
    r"^(an?) ([a-z ]+) (\d+\.\d) m (ahead|slightly left|slightly right|left|right|behind left|behind right|behind)$"
)


def test_the_text_is_what_the_reasoner_parses(shipped, observation):
    perception = Perception()
    perception._segmenter = shipped
    out = perception.candidates(
        {"panorama": _strip_segmentation(observation["panorama"]), "describer": "segmenter"}
    )
    names = {c.replace("_", " ") for c in S.CATEGORIES}
    colours = set(S.COLOUR_WORDS)
    assert out["candidates"] and any(c["objects"] for c in out["candidates"])  # parts to parse
    for k, c in enumerate(out["candidates"]):
        cand = candidate_from(c, k)  # the planner's wire decoding accepts it
        text = cand.description
        assert "_" not in text
        parts = text.split("; ")
        head = parts[0]
        if cand.leads_to is not None:
            assert head.startswith(
                f"a doorway into a{'n' if cand.leads_to[0] in 'aeiou' else ''} {cand.leads_to} "
            )
            assert cand.leads_to in [r.replace("_", " ") for r in ROOM_TYPES]
        else:
            assert head.startswith(f"{c['distance']:.1f} m {c['heading_word']}")
        assert len(parts) - 1 == len(cand.objects) <= 5
        parsed = [n for n, _ in described_names(text)]
        assert parsed == ([cand.leads_to] if cand.leads_to else []) + [o.name for o in cand.objects]
        for part, o in zip(parts[1:], cand.objects, strict=True):
            m = _PART.match(part)
            assert m, part
            words = o.name.split(" ")
            assert (" ".join(words[1:]) in names and words[0] in colours) or o.name in names
            assert m.group(2) == o.name and float(m.group(3)) == pytest.approx(o.distance, abs=0.051)
            assert abs((o.heading - cand.heading + math.pi) % (2 * math.pi) - math.pi) <= math.radians(26)
        assert len(described_bearings(text)) >= len(cand.objects)


def _facing(house_seed: int, categories: tuple[str, ...], metres: float = 2.0):
    """A navigable pose `metres` in front of an object of one of `categories`, facing it."""
    from tsnav.services.sim.world import World
    from tsnav.world.generator import generate_house

    house = generate_house(house_seed)
    world = World(house)
    for o in house.objects:
        if o.category not in categories or o.z > 0:
            continue
        front = np.array([-math.sin(o.yaw), math.cos(o.yaw)])
        xy = np.array([o.x, o.y]) + front * (o.depth / 2 + metres)
        face = np.array([o.x, o.y]) + front * (o.depth / 2 + 0.3)
        if not (world.grid.is_navigable(xy) and world.grid.line_of_sight(xy, face)):
            continue
        heading = math.atan2(-front[1], -front[0])
        world.reset(float(xy[0]), float(xy[1]), heading)
        return world, o
    world.close()
    raise AssertionError(f"no pose in front of a {categories} in house {house_seed}")


@pytest.mark.slow
def test_a_train_house_object_in_front_is_named(shipped):
    # house 1000 is a train house (it is also in val_seen); the model never saw this exact pose
    world, obj = _facing(1000, ("bed", "sofa", "refrigerator", "wardrobe"))
    pano = world.panorama(segmentation=False)
    world.close()
    maps = shipped.segment(pano.rgb, pano.depth)
    text, seen, _, _ = S.describe_pixels(maps, 0.0, 2.0)
    name = obj.category.replace("_", " ")
    found = [o for o in seen if o.name.endswith(name)]
    assert found, f"no {name} in {text!r}"
    assert abs(found[0].heading) < math.radians(20)
    assert abs(found[0].distance - 2.0) < 1.0


def test_the_maps_are_the_models_probabilities_in_the_usual_layout():
    """predict_maps runs the model channels-last; its maps are still (N, C, S, S) softmaxes of the logits."""
    model = S.SegmenterNet(TINY["channels"], TINY["decoder"]).eval()
    x = np.random.default_rng(3).random((3, S.INPUT_CHANNELS, 16, 16)).astype(np.float32) - 0.5
    with torch.no_grad():
        cls, room, same, colour = model(torch.from_numpy(x))
    p = torch.softmax(cls, 1)
    maps = S.predict_maps(model, x, flip=False)
    np.testing.assert_array_equal(maps["cls"], p.argmax(1).numpy())
    np.testing.assert_allclose(maps["cls_p"].astype(np.float32), p.max(1).values.numpy(), atol=1e-3)
    np.testing.assert_allclose(maps["room"].astype(np.float32), torch.softmax(room, 1).numpy(), atol=1e-3)
    np.testing.assert_allclose(maps["same"].astype(np.float32), torch.sigmoid(same).numpy(), atol=1e-3)
    np.testing.assert_allclose(maps["colour"].astype(np.float32), torch.softmax(colour, 1).numpy(), atol=1e-3)
    assert maps["room"].shape == (3, len(ROOM_TYPES), 16, 16)
    # mirrored too: each map the average of the plain reading and the mirrored input's, mirrored back
    both = S.predict_maps(model, x, flip=True)
    back = S.predict_maps(model, x[..., ::-1].copy(), flip=False)
    for k in ("room", "same", "colour"):
        expected = (maps[k].astype(np.float32) + back[k][..., ::-1].astype(np.float32)) / 2
        np.testing.assert_allclose(both[k].astype(np.float32), expected, atol=2e-3)
    with torch.no_grad():
        q = torch.softmax(model(torch.from_numpy(x[..., ::-1].copy()))[0], 1).flip(-1)
    np.testing.assert_allclose(
        both["cls_p"].astype(np.float32), ((p + q) / 2).max(1).values.numpy(), atol=2e-3
    )


def test_the_mirrored_reading_flips_its_logits_and_gives_the_probabilities_flipped_bit_for_bit():
    """predict_maps flips the mirrored reading's logits back before its softmaxes and averages in place;
    its maps equal the plain formula's (each reading's probabilities, the mirror's flipped back, (a + b)
    / 2), bit for bit, so the descriptions do not move."""
    seg = S.Segmenter(groups=False)
    x = np.random.default_rng(5).random((4, S.INPUT_CHANNELS, 64, 64)).astype(np.float32) - 0.5
    t = torch.from_numpy(x).contiguous(memory_format=torch.channels_last)
    with torch.no_grad():
        readings = []
        for inp in (t, torch.flip(t, [3])):
            cls, room, same, colour = seg.model(inp)
            readings.append(
                (
                    torch.softmax(cls.permute(0, 2, 3, 1), -1),
                    torch.softmax(room.contiguous(), 1),
                    torch.sigmoid(same),
                    torch.softmax(colour.contiguous(), 1),
                )
            )
    (p, room, same, colour), q = readings
    p = (p + torch.flip(q[0], [2])) / 2
    room, same, colour = (
        (a + torch.flip(b, [-1])) / 2 for a, b in zip((room, same, colour), q[1:], strict=True)
    )
    maps = S.predict_maps(seg.model, x, probs=True)
    np.testing.assert_array_equal(maps["probs"], p.half().float().numpy())
    np.testing.assert_array_equal(maps["cls"], p.max(-1).indices.numpy())
    for k, v in (("room", room), ("same", same), ("colour", colour)):
        np.testing.assert_array_equal(maps[k], v.half().numpy())


def test_the_mirrored_reading_is_the_average_of_a_view_and_its_mirror_image():
    seg = S.Segmenter()  # the shipped weights: an untrained net reads nearly the same everywhere
    model, size = seg.model, seg.input_size
    x = np.random.default_rng(2).random((2, S.INPUT_CHANNELS, size, size)).astype(np.float32) - 0.5
    both = S.predict_maps(model, x, flip=True)
    plain = S.predict_maps(model, x, flip=False)
    mirrored = S.predict_maps(model, x[..., ::-1].copy(), flip=False)
    # a mirror-symmetric reading: the mirrored input gives the mirrored maps
    again = S.predict_maps(model, x[..., ::-1].copy(), flip=True)
    np.testing.assert_allclose(again["same"][..., ::-1], both["same"], atol=2e-3)
    expected = (plain["same"].astype(np.float32) + mirrored["same"][..., ::-1].astype(np.float32)) / 2
    np.testing.assert_allclose(both["same"].astype(np.float32), expected, atol=2e-3)
    assert (
        np.abs(plain["same"].astype(np.float32) - both["same"]).max() > 0.05
    )  # the mirror reading changed something

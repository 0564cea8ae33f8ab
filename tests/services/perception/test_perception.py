"""Perception's core: predictors, metrics, candidate views, descriptions and bad panoramas."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

from tsnav.kernel import protocol
from tsnav.kernel.descriptions import heading_word
from tsnav.kernel.protocol import wrap
from tsnav.services.perception.core import OTHER_WAY, OTHER_WAY_MIN_M, Perception, read_panorama
from tsnav.services.perception.describe import describe
from tsnav.services.perception.views import candidate_view, candidate_views
from tsnav.services.perception.waypoints.base import (
    Waypoint,
    angle_bin,
    bin_heading,
    relative,
    to_world,
)
from tsnav.services.perception.waypoints.geometric import GeometricPredictor
from tsnav.training.waypoints.data import free_steps, ground_truth, is_open
from tsnav.training.waypoints.metrics import MAX_PENALTY, panorama_metrics


def test_heading_conventions_round_trip():
    agent, heading = np.array([1.0, 1.0]), math.pi / 2  # facing +y
    rel, dist = relative(agent, heading, np.array([[2.0, 1.0], [1.0, 3.0], [0.0, 1.0]]))
    assert rel == pytest.approx([math.pi / 2, 0.0, -math.pi / 2])  # +x is to the right: clockwise-positive
    assert dist == pytest.approx([1.0, 2.0, 1.0])
    assert to_world(agent, heading, math.pi / 2, 1.0) == pytest.approx([2.0, 1.0])
    assert angle_bin(math.radians(3)) == 1 and angle_bin(math.radians(-3)) == 119
    assert bin_heading(60) == pytest.approx(-math.pi)


def test_heading_words():
    cases = {
        0: "ahead",
        20: "slightly right",
        -30: "slightly left",
        90: "right",
        -100: "left",
        150: "behind right",
        180: "behind",
    }
    for deg, word in cases.items():
        assert heading_word(math.radians(deg)) == word


def test_metrics_on_hand_worked_sets():
    gt = np.array([[0.0, 2.0], [math.pi / 2, 1.0]])
    same = [Waypoint(0.0, 2.0, 1.0), Waypoint(math.pi / 2, 1.0, 1.0)]
    m = panorama_metrics(same, gt, [True, True])
    assert m == {"delta": 0.0, "abs_delta": 0.0, "open": 1.0, "d_c": 0.0, "d_h": 0.0}
    # one prediction, 1 m short of the first truth: pred->gt 1.0; gt->pred (1.0, sqrt(1+1))
    m = panorama_metrics([Waypoint(0.0, 1.0, 1.0)], gt, [False])
    assert m["delta"] == -1 and m["open"] == 0.0
    assert m["d_c"] == pytest.approx(0.5 * (1.0 + (1.0 + math.sqrt(2)) / 2))
    assert m["d_h"] == pytest.approx(math.sqrt(2))
    assert panorama_metrics([], gt, [])["d_c"] == MAX_PENALTY


def test_geometric_finds_the_door_and_not_the_walls(two_rooms):
    w = two_rooms
    w.reset(2.0, 1.5, 0.0)  # facing east, the door 2 m ahead
    pano = w.panorama(segmentation=False)
    wps = GeometricPredictor().predict(pano.depth)
    assert 1 <= len(wps) <= 5
    ahead = [p for p in wps if abs(p.heading) < math.radians(10)]
    assert ahead and ahead[0].distance == pytest.approx(3.0)  # through the doorway, capped at 3 m
    for p in wps:
        assert 0.25 <= p.distance <= 3.0
        assert is_open(w, np.array([2.0, 1.5]), 0.0, p), p
    # headings within ±21° of each other are suppressed
    hs = sorted(p.heading for p in wps)
    assert len(hs) >= 2  # a pair to compare: the door ahead is not the only way
    assert all(b - a > math.radians(21) for a, b in itertools.pairwise(hs))


def test_ground_truth_and_free_steps(two_rooms):
    w = two_rooms
    assert free_steps(w, np.array([2.0, 1.5]), 0.0) == 12  # through the door
    assert free_steps(w, np.array([2.0, 1.5]), -math.pi / 2) == 5  # the south wall: 1.3 m of free floor
    from tsnav.services.sim.navgraph import build_navgraph

    graph = build_navgraph(w.house, w.grid, np.random.default_rng(0))
    node = int(np.flatnonzero(graph.doorway >= 0)[0])
    gt = ground_truth(graph, node, 0.0)
    assert len(gt) >= 1 and (gt[:, 1] >= 0.25).all() and (gt[:, 1] < 3.25).all()


def test_candidate_view_is_centred_on_its_heading(observation):
    rgb = observation["panorama"]["rgb"].astype(np.int16)
    v0 = candidate_view(rgb.astype(np.uint8), 0.0).astype(np.int16)
    v30 = candidate_view(rgb.astype(np.uint8), math.radians(30)).astype(np.int16)
    v15 = candidate_view(rgb.astype(np.uint8), math.radians(15)).astype(np.int16)
    assert np.abs(v0 - rgb[0]).mean() < 3 and np.abs(v30 - rgb[1]).mean() < 3
    assert np.abs(v15 - rgb[0]).mean() > 5 and np.abs(v15 - rgb[1]).mean() > 5  # really in between
    # the new view's centre column is the ray 15° right of view 0's axis: column (tan 15° + 1) * 112
    col = round((math.tan(math.radians(15)) + 1) * 112 - 0.5)
    assert np.abs(v15[:, 111:113].mean(axis=1) - v0[:, col]).mean() < 10


def test_views_of_several_headings_are_each_candidates_own(observation):
    rgb = observation["panorama"]["rgb"]
    headings = [0.0, math.radians(15), -2.5]
    together = candidate_views(rgb, headings, 90.0, 96)
    for heading, view in zip(headings, together, strict=True):
        np.testing.assert_array_equal(view, candidate_view(rgb, heading, 90.0, 96))
    assert candidate_views(rgb, [], 90.0) == []


def test_description_names_the_next_room_through_the_door(two_rooms):
    w = two_rooms
    w.reset(2.0, 1.5, 0.0)
    p = w.panorama()
    labels = {"objects": {}, "rooms": {"0": "bedroom", "1": "kitchen"}}
    text, seen, here, leads = describe(0.0, 2.5, p.depth, p.objects, p.rooms, labels)
    assert here == "bedroom" and leads == "kitchen" and seen == []
    assert text.startswith("a doorway into a kitchen 1.9 m ahead") or text.startswith(
        "a doorway into a kitchen 2.0 m ahead"
    )
    text, _, here, leads = describe(math.pi, 1.5, p.depth, p.objects, p.rooms, labels)
    assert leads is None and text == "1.5 m behind in the bedroom"


def test_a_doorway_is_named_once_the_other_room_fills_a_tenth_of_the_window():
    def towards_kitchen(rows: int) -> str | None:
        depth = np.full((4, 32, 32), 1.3, np.float32)  # the floor close around: the agent is in the hallway
        rooms = np.zeros((4, 32, 32), np.int32)
        rooms[0, :rows] = 1  # the kitchen's wall seen over the top rows of the view ahead
        labels = {"objects": {}, "rooms": {"0": "hallway", "1": "kitchen"}}
        _, _, here, leads = describe(0.0, 2.0, depth, np.full_like(rooms, -1), rooms, labels)
        assert here == "hallway"
        return leads

    assert towards_kitchen(4) == "kitchen"  # 4 of 32 rows: 12 %
    assert towards_kitchen(3) is None  # 9 %: a glimpse, not a way into it


def test_candidates_only_mention_what_is_in_view(observation):
    out = Perception().candidates({"panorama": observation["panorama"], "describer": "semantic"})
    labels = observation["panorama"]["labels"]["objects"]
    assert 1 <= len(out["candidates"]) <= 5 and out["predictor"] == "learned"  # the default
    assert any(c["objects"] for c in out["candidates"])  # something in view to check
    for c in out["candidates"]:
        assert c["view"].shape == (224, 224, 3) and c["description"]
        for o in c["objects"]:
            assert str(o["id"]) in labels  # only ids the segmentation view contained
            assert " ".join(labels[str(o["id"])]).replace("_", " ") in c["description"]
            assert abs((o["heading"] - c["heading"] + math.pi) % (2 * math.pi) - math.pi) <= math.radians(26)
        assert "_" not in c["description"]


def _broken(observation, **changes):
    pano = dict(observation["panorama"])
    for k, v in changes.items():
        if v is None:
            pano.pop(k, None)
        else:
            pano[k] = v
    return {"panorama": pano}


@pytest.mark.parametrize(
    ("change", "message"),
    [
        (lambda p: {"rgb": p["rgb"][:8]}, "8 views"),
        (lambda p: {"rgb": p["rgb"].astype(np.float32)}, "must be uint8"),
        (lambda p: {"depth_mm": p["depth_mm"][:, :, :, None]}, "3 dims"),
        (lambda p: {"depth_mm": None, "depth": np.full((12, 8, 8), np.nan, np.float32)}, "NaN"),
        (lambda p: {"rgb": None}, "neither 'rgb' nor 'rgb_jpeg'"),
        (lambda p: {"objects": None}, "objects"),
        (lambda p: {"rgb": p["rgb"][:, :100]}, "must be square"),
        (lambda p: {"hfov": float("nan")}, "hfov"),
        (lambda p: {"hfov": 0.0}, "hfov"),
        (lambda p: {"hfov": -1.0}, "hfov"),
        (lambda p: {"hfov": 1e308}, "hfov"),
        (lambda p: {"hfov": float("inf")}, "hfov"),
        (lambda p: {"headings": [0.0] * 11}, "headings"),
        (lambda p: {"headings": [float("inf")] * 12}, "headings"),
        (lambda p: {"labels": {"objects": {"3": [7, None]}}}, "labels.objects"),
        (lambda p: {"labels": {"rooms": {"x": "kitchen"}}}, "labels.rooms"),
        (lambda p: {"labels": {"rooms": ["kitchen"]}}, "labels.rooms"),
    ],
)
def test_bad_panoramas_are_refused_by_name(observation, change, message):
    msg = _broken(observation, **change(observation["panorama"]))
    with pytest.raises(protocol.ProtocolError, match=message) as err:
        Perception().candidates(msg)
    assert err.value.code == protocol.MALFORMED


def test_no_panorama_at_all():
    with pytest.raises(protocol.ProtocolError, match="missing field 'panorama'"):
        read_panorama({})


def test_without_descriptions(observation):
    pano = {k: v for k, v in observation["panorama"].items() if k not in ("objects", "rooms", "labels")}
    out = Perception().candidates({"panorama": pano, "describer": "none"})
    assert out["candidates"] and all(c["description"] == "" for c in out["candidates"])


class FindsNoWay(GeometricPredictor):
    """A test double for the learned predictor wedged in a corner, where it finds no waypoint at all."""

    name = "learned"

    def predict(self, depth, rgb=None):
        return []


def test_a_predictor_that_finds_no_way_is_backed_by_the_geometric_one(observation):
    perception = Perception()
    perception.predictor = FindsNoWay()
    out = perception.candidates({"panorama": observation["panorama"], "describer": "semantic"})
    pano = read_panorama({"panorama": observation["panorama"]})
    expected = Perception().geometric.predict(pano["depth"], pano["rgb"])
    assert out["predictor"] == "geometric" and expected
    assert [c["heading"] for c in out["candidates"]] == [w.heading for w in expected]
    assert all(c["description"] for c in out["candidates"])
    assert Perception().candidates({"panorama": observation["panorama"]})["predictor"] == "learned"


class FindsOnlyTheWayBack(GeometricPredictor):
    """A test double for the learned predictor in a bedroom corner, where it offers only the way back."""

    name = "learned"

    def predict(self, depth, rgb=None):
        return [Waypoint(heading=math.pi - 0.1, distance=1.5, score=0.9)]


def test_a_predictor_that_finds_one_way_only_gets_the_geometric_ways_beside_it(observation):
    perception = Perception()
    perception.predictor = FindsOnlyTheWayBack()
    out = perception.candidates({"panorama": observation["panorama"], "describer": "semantic"})
    headings = [c["heading"] for c in out["candidates"]]
    assert out["predictor"] == "learned+geometric" and len(headings) >= 2
    assert headings[0] == pytest.approx(math.pi - 0.1)  # the learned way stays first
    # each added way is another way, not the learned one again
    assert all(abs(wrap(h - headings[0])) > OTHER_WAY for h in headings[1:])
    assert all(c["distance"] >= OTHER_WAY_MIN_M for c in out["candidates"][1:])


def test_an_unknown_describer_is_a_bad_request(observation):
    with pytest.raises(protocol.ProtocolError, match="unknown describer") as err:
        Perception().candidates({"panorama": observation["panorama"], "describer": "poetry"})
    assert err.value.code == protocol.BAD_REQUEST


def test_the_tagger_describer_uses_only_the_view(observation):
    pano = {k: v for k, v in observation["panorama"].items() if k not in ("objects", "rooms", "labels")}
    out = Perception().candidates({"panorama": pano, "describer": "tagger"})
    assert out["describer"] == "tagger" and out["candidates"]
    assert any(c["tags"] for c in out["candidates"])  # some view tagged: the p checks are not vacuous
    for c in out["candidates"]:
        assert c["description"].startswith(f"{c['distance']:.1f} m")
        assert "_" not in c["description"]
        assert all(0.0 <= t["p"] <= 1.0 for t in c["tags"])


def test_a_panorama_of_another_size_than_the_learned_weights_is_a_bad_request(observation):
    small = observation["panorama"]["depth_mm"][:, ::8, ::8]  # 32 x 32: the weights want 256 x 256
    with pytest.raises(protocol.ProtocolError, match="depth_size") as err:
        Perception().candidates(_broken(observation, depth_mm=np.ascontiguousarray(small)))
    assert err.value.code == protocol.BAD_REQUEST


def test_a_named_sim_frame_is_fetched_and_described_as_if_it_were_sent(observation):
    asked: list[tuple] = []

    def fetch(worker, frame, deadline):  # the service's wiring: here the frame is at hand
        asked.append((worker, frame, deadline))
        return observation["panorama"]

    p = Perception(fetch=fetch)
    sent = p.candidates({"panorama": observation["panorama"], "describer": "semantic"})
    named = p.candidates({"frame": {"worker": 3, "frame": 41}, "describer": "semantic"}, deadline=9.0)
    assert asked == [(3, 41, 9.0)]
    strip = ("view",)
    assert [{k: v for k, v in c.items() if k not in strip} for c in named["candidates"]] == [
        {k: v for k, v in c.items() if k not in strip} for c in sent["candidates"]
    ]
    assert named["timing_ms"]["fetch"] >= 0


def test_a_frame_without_a_way_to_fetch_it_or_with_a_bad_reference_is_refused(observation):
    with pytest.raises(protocol.ProtocolError, match="cannot fetch") as err:
        Perception().candidates({"frame": {"worker": 0, "frame": 1}, "describer": "semantic"})
    assert err.value.code == protocol.BAD_REQUEST
    p = Perception(fetch=lambda *_: observation["panorama"])
    for ref in ({"worker": -1, "frame": 1}, {"worker": 0}, {"worker": "0", "frame": 1}, [0, 1]):
        with pytest.raises(protocol.ProtocolError) as err:
            p.candidates({"frame": ref, "describer": "semantic"})
        assert err.value.code == protocol.MALFORMED


def test_candidate_views_come_raw_as_jpeg_or_not_at_all(observation):
    p = Perception()
    msg = {"panorama": observation["panorama"], "describer": "semantic"}
    raw, jpeg, none = (p.candidates({**msg, "views": v})["candidates"] for v in ("raw", "jpeg", "none"))
    assert raw[0]["view"].shape == (224, 224, 3) and "view_jpeg" not in raw[0]
    assert protocol.unjpeg_views([jpeg[0]["view_jpeg"]])[0].shape == (224, 224, 3)
    assert not any("view" in c or "view_jpeg" in c for c in none)
    assert [c["description"] for c in none] == [c["description"] for c in raw]
    # the pixels-only describer reads the panorama, not the views: without them its texts are the same
    seg = {**msg, "describer": "segmenter"}
    seg_raw, seg_none = (p.candidates({**seg, "views": v})["candidates"] for v in ("raw", "none"))
    assert [c["description"] for c in seg_none] == [c["description"] for c in seg_raw]
    with pytest.raises(protocol.ProtocolError, match="unknown views") as err:
        p.candidates({**msg, "views": "png"})
    assert err.value.code == protocol.BAD_REQUEST


def test_a_sensors_pixel_geometry_is_made_once_and_a_larger_requests_is_not_kept():
    from tsnav.services.perception import describe as D

    first, again = D._pixel_geometry(12, 128, 90.0), D._pixel_geometry(12, 128, 90.0)
    assert all(a is b and not a.flags.writeable for a, b in zip(first, again, strict=True))
    large = D.CACHED_SIZE + 1
    one, other = D._pixel_geometry(12, large, 90.0), D._pixel_geometry(12, large, 90.0)
    assert one[0] is not other[0] and np.array_equal(one[0], other[0])
    assert one[0].shape == (12, large, large) and not one[0].flags.writeable

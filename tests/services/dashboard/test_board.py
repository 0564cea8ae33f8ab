"""The dashboard's Board: what Zenoh callbacks write (decoded tsnav messages, or anyone's bytes) and
what a page reads (`changes(since)`), with real protocol frames and real pictures."""

from __future__ import annotations

import cv2
import numpy as np

from tsnav.kernel import protocol
from tsnav.services.dashboard.core import Board
from tsnav.world.topdown import STRIP_GAP, STRIP_VIEW_PX


def event(eid: str, kind: str, **fields) -> bytes:
    return protocol.encode({"type": kind, "episode_id": eid, "t": 1.0, **fields})


def start(eid: str, scene=1000, x: float = 1.0, y: float = 1.0) -> bytes:
    return event(eid, "start", scene=scene, instruction="go", pose={"x": x, "y": y, "heading": 0.0}, worker=0)


def result(eid: str) -> bytes:
    return event(eid, "result", stopped=True, end="stopped", decisions=1)


def panorama(eid: str, seed: int = 0) -> bytes:
    rgb = np.random.default_rng(seed).integers(0, 256, (12, 64, 64, 3), dtype=np.uint8)
    return protocol.encode({"episode_id": eid, "pose": {"x": 1.0, "y": 1.0, "heading": 0.0}, "rgb": rgb})


def test_bytes_that_are_no_tsnav_message_are_counted_as_bad_and_never_raise():
    board = Board("ns")
    v0 = board.version
    for payload in (b"", b"garbage", b"\x00\x00\x00\x05hello", b"\xff" * 64, protocol.encode({"v": 1})[:3]):
        board.on_event("tsnav/ns/episode/x/events", payload)
    assert board.bad["episode events"] == 5
    good = protocol.encode({"type": "start", "episode_id": "x"})
    wrong_version = good.replace(b"\xa1v\x01", b"\xa1v\x07")  # {"v": 7}: another schema's
    assert wrong_version != good
    board.on_event("k", wrong_version)
    board.on_progress(b"garbage")
    board.on_pose("k", b"garbage")
    board.draw(b"garbage")
    _, state = board.changes(-1)
    assert state["bad"]["episode events"] == 6
    assert state["bad"]["eval progress"] == 1 and state["bad"]["sim pose"] == 1
    assert state["bad"]["sim panorama"] == 1
    assert state["episodes"] == {} and state["listing"] == [] and board.version == v0


def test_a_message_without_an_episode_id_is_ignored():
    board = Board("ns")
    board.on_event("k", protocol.encode({"type": "start", "episode_id": 7}))
    assert board.changes(-1)[1]["listing"] == []


def test_events_fold_per_episode():
    board = Board("ns")
    board.on_event("k", start("a", x=1.0))
    board.on_event("k", start("b", x=5.0))
    board.on_event("k", event("a", "move", pose={"x": 2.0, "y": 1.0, "heading": 0.0}))
    board.on_event("k", result("b"))
    _, state = board.changes(-1)
    a, b = state["episodes"]["a"], state["episodes"]["b"]
    assert a["path"] == [[1.0, 1.0, 0], [2.0, 1.0, 0]] and a["status"] == "running"
    assert b["path"] == [[5.0, 1.0, 0]] and b["status"] == "ended"
    assert a["picture"] == 0  # no panorama drawn yet
    assert [(e["episode_id"], e["status"]) for e in state["listing"]] == [("a", "running"), ("b", "ended")]


def test_changes_since_hold_only_the_episodes_changed_after_it_and_the_listing_has_all():
    board = Board("ns")
    board.on_event("k", start("a"))
    board.on_event("k", start("b"))
    seen, first = board.changes(-1)
    assert set(first["episodes"]) == {"a", "b"}
    board.on_event("k", event("b", "move", pose={"x": 3.0, "y": 3.0, "heading": 0.0}))
    now, state = board.changes(seen)
    assert now > seen
    assert set(state["episodes"]) == {"b"} and state["episodes"]["b"]["path"][-1][:2] == [3.0, 3.0]
    assert [e["episode_id"] for e in state["listing"]] == ["a", "b"]
    again, nothing = board.changes(now)
    assert again == now and nothing["episodes"] == {} and len(nothing["listing"]) == 2


def test_a_sim_pose_moves_a_running_episode_only():
    board = Board("ns")
    board.on_event("k", start("a"))
    board.on_pose("k", protocol.encode({"episode_id": "a", "pose": {"x": 1.5, "y": 1.25, "heading": 0.5}}))
    assert board.changes(-1)[1]["episodes"]["a"]["pose"] == {"x": 1.5, "y": 1.25, "heading": 0.5}
    board.on_pose("k", protocol.encode({"episode_id": "a", "pose": {"x": "left"}}))
    assert board.bad["sim pose"] == 1
    board.on_event("k", result("a"))
    board.on_pose("k", protocol.encode({"episode_id": "a", "pose": {"x": 9.0, "y": 9.0, "heading": 0.0}}))
    assert board.changes(-1)[1]["episodes"]["a"]["pose"]["x"] == 1.5  # ended: stays where it ended
    board.on_pose(
        "k", protocol.encode({"episode_id": "nobody", "pose": {"x": 9.0, "y": 9.0, "heading": 0.0}})
    )
    assert [e["episode_id"] for e in board.changes(-1)[1]["listing"]] == ["a"]


def test_only_the_newest_panorama_of_each_key_is_kept_and_the_others_are_counted_dropped():
    board = Board("ns")
    for n in range(3):
        board.on_panorama("tsnav/ns/sim/0/panorama", b"worker 0, number %d" % n)
    board.on_panorama("tsnav/ns/sim/1/panorama", b"worker 1, number 0")
    assert board.dropped == 2
    assert sorted(board.take_panoramas()) == [b"worker 0, number 2", b"worker 1, number 0"]
    assert board.take_panoramas() == []
    board.on_panorama("tsnav/ns/sim/0/panorama", b"worker 0, number 3")
    assert board.dropped == 2  # the one before was taken, not dropped
    assert board.changes(-1)[1]["frames"] == {"drawn": 0, "dropped": 2}


def test_a_drawn_panorama_is_a_jpeg_strip_of_the_episode():
    board = Board("ns")
    board.on_event("k", start("a"))
    assert board.frame("a") is None
    seen, _ = board.changes(-1)
    board.draw(panorama("a"))
    jpeg = board.frame("a")
    assert jpeg[:2] == b"\xff\xd8"
    img = cv2.imdecode(np.frombuffer(jpeg, np.uint8), cv2.IMREAD_COLOR)
    assert img.shape == (STRIP_VIEW_PX, 12 * STRIP_VIEW_PX + 11 * STRIP_GAP, 3)
    _, state = board.changes(seen)
    assert state["episodes"]["a"]["picture"] == 1 and state["frames"]["drawn"] == 1
    board.draw(panorama("a", seed=1))
    assert board.changes(-1)[1]["episodes"]["a"]["picture"] == 2 and board.frame("a") != jpeg


def test_a_panorama_that_cannot_be_drawn_is_counted_bad():
    board = Board("ns")
    board.draw(protocol.encode({"episode_id": "a", "pose": {"x": 1.0, "y": 1.0, "heading": 0.0}}))
    board.draw(protocol.encode({"episode_id": "a", "rgb_jpeg": [b"not a jpeg"] * 12}))
    assert board.bad["sim panorama"] == 2 and board.frame("a") is None and board.drawn == 0


def test_maps_are_drawn_for_seeds_and_not_for_a_scene_unknown_here(tmp_path):
    board = Board("ns")
    board.on_event("k", start("a", scene=1000))
    board.on_event("k", start("b", scene=str(tmp_path / "no-such-house.json")))
    board.on_event("k", start("c", scene=1000))
    assert board.map_png("1000") is None
    board.draw_maps()
    png = board.map_png("1000")
    img = cv2.imdecode(np.frombuffer(png, np.uint8), cv2.IMREAD_COLOR)
    _, state = board.changes(-1)
    frame = state["maps"]["1000"]
    assert img.shape[:2] == (frame["height"], frame["width"]) and frame["ppm"] > 0
    assert board.map_png(str(tmp_path / "no-such-house.json")) is None
    assert set(state["maps"]) == {"1000"}
    version = board.version
    board.draw_maps()  # each house once
    assert board.version == version


def test_progress_is_kept_and_its_episode_gets_its_outcome():
    board = Board("ns")
    board.on_event("k", start("a"))
    board.on_event("k", result("a"))
    episode = {
        "episode_id": "a",
        "status": "ok",
        "metrics": {"SR": 1.0, "SPL": 0.9},
        "goal": [4.0, 2.0],
        "reference_path": [[1.0, 1.0], [4.0, 2.0]],
    }
    seen, _ = board.changes(-1)
    board.on_progress(
        protocol.encode({"total": 3, "done": 1, "errors": 0, "SR": 1.0, "SPL": 0.9, "episode": episode})
    )
    _, state = board.changes(seen)
    assert state["progress"] == {"total": 3, "done": 1, "errors": 0, "SR": 1.0, "SPL": 0.9}
    snap = state["episodes"]["a"]
    assert snap["outcome"] == episode and snap["status"] == "success"
    # the outcome of an episode this board never saw start still shows it
    board.on_progress(
        protocol.encode({"total": 3, "done": 2, "episode": {**episode, "episode_id": "z", "status": "error"}})
    )
    assert board.changes(-1)[1]["episodes"]["z"]["status"] == "error"
    assert board.progress == {"total": 3, "done": 2}


def test_the_oldest_ended_episode_goes_first_and_a_running_one_never():
    board = Board("ns", max_episodes=2)
    board.on_event("k", start("a"))
    board.on_event("k", result("a"))
    board.draw(panorama("a"))
    board.on_event("k", start("b"))
    board.on_event("k", start("c"))
    assert [e["episode_id"] for e in board.changes(-1)[1]["listing"]] == ["b", "c"]
    assert board.frame("a") is None
    board.on_event("k", start("d"))  # all running: kept, over the limit
    assert [e["episode_id"] for e in board.changes(-1)[1]["listing"]] == ["b", "c", "d"]
    board.on_event("k", result("c"))
    board.on_event("k", start("e"))
    assert [e["episode_id"] for e in board.changes(-1)[1]["listing"]] == ["b", "d", "e"]


def test_a_running_episode_with_an_unreadable_event_is_not_dropped():
    board = Board("ns", max_episodes=2)
    board.on_event("k", start("a"))
    board.on_event("k", event("a", "move"))  # no pose: noted; the episode goes on
    board.on_event("k", start("b"))
    board.on_event("k", result("b"))
    board.on_event("k", start("c"))
    assert [e["episode_id"] for e in board.changes(-1)[1]["listing"]] == ["a", "c"]


def test_liveliness_tokens_come_and_go():
    board = Board("ns")
    sim = protocol.LiveInfo("ns", "sim", "box-1", "box", 41, "0.1.0", 1700000000)
    planner = protocol.LiveInfo("ns", "planner", "box-2", "box", 42, "0.1.0", 1700000001)
    board.on_live(sim.key, deleted=False)
    board.on_live(planner.key, deleted=False)
    assert board.live == {sim.key: sim, planner.key: planner}
    health = board.changes(-1)[1]["health"]
    assert health == [
        {"service": "planner", "instance": "box-2", "host": "box", "since": 1700000001},
        {"service": "sim", "instance": "box-1", "host": "box", "since": 1700000000},
    ]
    board.on_live(sim.key, deleted=True)
    assert list(board.live) == [planner.key]
    board.on_live(sim.key, deleted=True)  # gone twice: still gone, no error
    board.on_live("tsnav/@live/ns/not/a/token", deleted=False)
    assert board.bad["liveliness"] == 1 and list(board.live) == [planner.key]

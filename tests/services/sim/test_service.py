"""The sim service: its core without Zenoh, then the real process over a real router."""

from __future__ import annotations

import contextlib
import json
import math
import os
import signal
import threading
import time

import numpy as np
import pytest

from tsnav.dataset.episodes import find_episode
from tsnav.kernel import protocol, shm
from tsnav.kernel.bus import NoReply, RemoteError, request
from tsnav.services.sim.config import SimConfig
from tsnav.services.sim.core import SimWorker
from tsnav.services.sim.world import World
from tsnav.world.generator import generate_house


def episode_map(ref: str) -> dict:
    e = find_episode(ref)
    return {
        "episode_id": e.episode_id,
        "scene": e.scene,
        "start_position": list(e.start_position),
        "start_heading": e.start_heading,
    }


# ----------------------------------------------------------------------------------- the core
@pytest.fixture(scope="module")
def worker():
    w = SimWorker(0, SimConfig())
    yield w
    w.close()


def test_core_reset_act_observe(worker):
    obs = worker.handle("reset", {"episode": episode_map("val_unseen:0")})
    assert obs["episode_id"] == "val_unseen_0000" and obs["step"] == 0
    pano = obs["panorama"]
    assert pano["rgb"].shape == (12, 224, 224, 3) and pano["depth_mm"].dtype == np.uint16
    moved = worker.handle("act", {"action": "TURN_LEFT", "panorama": False})
    assert "panorama" not in moved and moved["steps"] == 1 and moved["step"] == 1
    assert moved["pose"]["heading"] == pytest.approx(
        (obs["pose"]["heading"] + math.radians(15)) % (2 * math.pi)
    )
    moved = worker.handle("act", {"move_to": {"heading": 0.0, "distance": 0.5}, "panorama": False})
    assert moved["steps"] == 2


@pytest.mark.parametrize(
    ("op", "msg", "code"),
    [
        ("act", {"action": "FLY"}, protocol.BAD_REQUEST),
        ("act", {"move_to": {"heading": "left", "distance": 1.0}}, protocol.MALFORMED),
        ("act", {"move_to": {"heading": 0.0, "distance": 50.0}}, protocol.BAD_REQUEST),
        (
            "reset",
            {"episode": {"scene": 2000, "start_position": [0.01, 0.01], "start_heading": 0.0}},
            protocol.BAD_REQUEST,
        ),
        (
            "reset",
            {"episode": {"scene": 2000, "start_position": [1.0], "start_heading": 0.0}},
            protocol.MALFORMED,
        ),
        ("reset", {}, protocol.MALFORMED),
        ("teleport", {}, protocol.BAD_REQUEST),
    ],
)
def test_core_refuses_bad_requests(worker, op, msg, code):
    worker.handle("reset", {"episode": episode_map("val_unseen:0")})
    with pytest.raises(protocol.ProtocolError) as err:
        worker.handle(op, msg)
    assert err.value.code == code


def test_core_sends_jpeg_when_configured():
    w = SimWorker(0, SimConfig(jpeg=True, jpeg_quality=80))
    obs = w.handle("reset", {"episode": episode_map("val_unseen:0"), "segmentation": False})
    pano = obs["panorama"]
    assert "rgb" not in pano and "objects" not in pano and len(pano["rgb_jpeg"]) == 12
    assert protocol.unjpeg_views(pano["rgb_jpeg"]).shape == (12, 224, 224, 3)
    assert sum(map(len, pano["rgb_jpeg"])) < 12 * 224 * 224 * 3 / 5
    w.close()


def test_core_keeps_a_panorama_for_perception_to_fetch_by_its_frame_number(worker):
    full = worker.handle("reset", {"episode": episode_map("val_unseen:0")})["panorama"]
    lean = worker.handle("observe", {"pixels": False})
    ref = lean["panorama"]
    assert set(ref) == {"frame", "worker", "views", "hfov", "headings"}  # no pixels, no labels
    assert ref["frame"] == full["frame"] + 1 and ref["worker"] == 0
    fetched = worker.handle("frame", {"frame": ref["frame"]})
    assert fetched["episode_id"] == "val_unseen_0000" and fetched["pose"] == lean["pose"]
    pano = fetched["panorama"]
    assert np.array_equal(pano["rgb"], full["rgb"]) and np.array_equal(pano["depth_mm"], full["depth_mm"])
    assert pano["labels"] == full["labels"] and pano["headings"] == ref["headings"]
    worker.handle("observe", {"pixels": False})
    worker.handle("observe", {"pixels": False})
    with pytest.raises(protocol.ProtocolError, match=f"no longer holds panorama frame {ref['frame']}") as err:
        worker.handle("frame", {"frame": ref["frame"]})  # two newer ones since: it keeps its last two
    assert err.value.code == protocol.NO_FRAME


@pytest.mark.parametrize("segmentation", [True, False])
def test_core_renders_a_panorama_into_the_frame_it_travels_in(worker, segmentation):
    full = worker.handle("reset", {"episode": episode_map("val_unseen:0"), "segmentation": segmentation})
    fetched = worker.handle("frame", {"frame": full["panorama"]["frame"]})
    for reply in (full, fetched):  # the observation with its pixels, and perception's fetch of them
        payload = protocol.reply("r", **reply)
        assert isinstance(payload, protocol.FrameBuffer)  # encoded where it was rendered: no new frame
        pano = protocol.decode(bytes(payload))["panorama"]
        assert ("objects" in pano) is segmentation
        for name in ("rgb", "depth_mm", "objects", "rooms"):
            if name in pano:
                assert np.array_equal(pano[name], full["panorama"][name]), name
    assert pano["rgb"].std() > 10 and pano["depth_mm"].max() > 500  # a real render came through


@pytest.mark.skipif(shm.HOST is None, reason="no usable /dev/shm on this host")
def test_core_renders_into_its_ring_and_into_private_memory_when_the_ring_cannot_be_made(worker):
    ring = shm.SharedFrames()
    worker.ring = ring
    try:
        obs = worker.handle("reset", {"episode": episode_map("val_unseen:0")})
        full = {"v": protocol.SCHEMA_VERSION, "ok": True, **obs}
        frame = ring.encode(full, {"shm_host": shm.HOST})  # its pixels lie in the ring
        assert frame is not None and len(frame) < 4_000
        back = protocol.decode(frame, shm.read_tail)["panorama"]
        assert np.array_equal(back["rgb"], obs["panorama"]["rgb"]) and back["rgb"].std() > 10
        ring.failed = "no room (a test)"
        again = worker.handle("observe", {})
        assert isinstance(protocol.reply("r", **again), protocol.FrameBuffer)  # private memory, in place
        assert np.array_equal(again["panorama"]["rgb"], obs["panorama"]["rgb"])  # the world is still
    finally:
        worker.ring = None
        ring.close()


def test_core_packs_depth_segmentation_and_rgb_losslessly_when_configured():
    plain, packed = SimWorker(0, SimConfig()), SimWorker(0, SimConfig(compress=True))
    try:
        a = plain.handle("reset", {"episode": episode_map("val_unseen:0")})["panorama"]
        reply = packed.handle("reset", {"episode": episode_map("val_unseen:0")})
        frame = protocol.encode(reply)
        b = protocol.decode(frame)["panorama"]
        for name in ("rgb", "depth_mm", "objects", "rooms"):
            assert isinstance(reply["panorama"][name], protocol.Packed)
            assert np.array_equal(a[name], b[name]), name
        assert len(frame) < len(protocol.encode({"panorama": a})) / 4  # 4.2 MB raw: under a quarter
    finally:
        plain.close()
        packed.close()


@pytest.mark.skipif(shm.HOST is None, reason="no usable /dev/shm on this host")
def test_core_packs_and_jpegs_only_what_leaves_the_host_when_it_renders_into_a_ring():
    packed, jpeg = SimWorker(0, SimConfig(compress=True)), SimWorker(0, SimConfig(jpeg=True))
    rings = [shm.SharedFrames(), shm.SharedFrames()]
    packed.ring, jpeg.ring = rings
    try:
        obs = packed.handle("reset", {"episode": episode_map("val_unseen:0")})
        full = {"v": protocol.SCHEMA_VERSION, "ok": True, **obs}
        near = rings[0].encode(full, {"shm_host": shm.HOST})
        assert near is not None and len(near) < 4_000
        assert "data" not in vars(obs["panorama"]["rgb"])  # a client on this host waits for no packing
        far = protocol.encode(full)  # to another host: packed
        assert len(far) < len(protocol.encode(protocol.unpacked(full))) / 4
        a, b = protocol.decode(near, shm.read_tail)["panorama"], protocol.decode(far)["panorama"]
        for name in ("rgb", "depth_mm", "objects", "rooms"):
            assert np.array_equal(a[name], b[name]), name
        assert a["rgb"].std() > 10
        seen = jpeg.handle("reset", {"episode": episode_map("val_unseen:0"), "segmentation": False})
        views = seen["panorama"]["rgb_jpeg"]
        near = rings[1].encode({"v": protocol.SCHEMA_VERSION, "ok": True, **seen}, {"shm_host": shm.HOST})
        assert near is not None and len(near) < sum(map(len, views)) + 4_000  # JPEG to every client
        c = protocol.decode(near, shm.read_tail)["panorama"]
        assert c["rgb_jpeg"] == views and np.array_equal(c["depth_mm"], b["depth_mm"])
    finally:
        for w, ring in zip((packed, jpeg), rings, strict=True):
            w.ring = None
            w.close()
            ring.close()


def test_core_trajectory_and_geodesics_score_the_executed_path(worker):
    ep = find_episode("val_unseen:1")
    worker.handle("reset", {"episode": episode_map("val_unseen:1"), "panorama": False})
    worker.handle("act", {"move_to": {"heading": 0.6, "distance": 1.0}, "panorama": False})
    traj = worker.handle("trajectory", {})
    assert traj["positions"].shape == (len(worker.world.trajectory), 2)
    assert np.allclose(traj["positions"][0], ep.start_position) and not traj["stopped"]
    own = worker.handle("geodesic", {"goal": list(ep.goal_position)})["distances"]
    given = worker.handle("geodesic", {"goal": list(ep.goal_position), "positions": traj["positions"][:1]})
    assert own.shape == (len(traj["positions"]),)
    assert given["distances"][0] == pytest.approx(ep.geodesic_distance, abs=0.15)
    with pytest.raises(protocol.ProtocolError, match="goal must be"):
        worker.handle("geodesic", {"goal": [1.0]})
    for positions in (np.zeros((0, 2)), np.full((1, 2), np.nan), np.zeros((2, 2), dtype=np.complex64)):
        with pytest.raises(protocol.ProtocolError, match="positions must be") as err:
            worker.handle("geodesic", {"goal": list(ep.goal_position), "positions": positions})
        assert err.value.code == protocol.MALFORMED
    with pytest.raises(protocol.ProtocolError) as err:
        worker.handle("geodesic", {"goal": [-50.0, -50.0]})
    assert err.value.code == protocol.BAD_REQUEST


def test_core_reset_without_a_start_uses_the_house_default(worker):
    out = worker.handle("reset", {"episode": {"scene": 2003}, "panorama": False})
    from tsnav.services.sim.scenes import default_pose

    x, y, _ = default_pose(worker.world)
    assert (out["pose"]["x"], out["pose"]["y"]) == pytest.approx((x, y))


@pytest.mark.parametrize(
    "scene",
    ["/dev/zero", "/proc/self/fd/1", "../../etc/passwd", "house.json", "x" * 5000, "9" * 5000, "no such"],
)
def test_core_never_opens_a_path_named_by_a_request(worker, scene, monkeypatch):
    opened: list[str] = []
    real_open = open
    monkeypatch.setattr("builtins.open", lambda f, *a, **k: opened.append(str(f)) or real_open(f, *a, **k))
    with pytest.raises(protocol.ProtocolError) as err:
        worker.handle("reset", {"episode": {"scene": scene}, "panorama": False})
    assert err.value.code == protocol.BAD_REQUEST and "not a seed or a scene name" in err.value.message
    assert len(err.value.message) < 300 and not opened


def test_core_builds_a_house_sent_inline_and_keeps_it_between_resets(worker):
    house = generate_house(2003).to_dict()
    house["seed"] = 424242  # not the seed's own house any more: the map is what counts
    first = worker.handle("reset", {"episode": {"scene": "mine", "house": house}, "panorama": False})
    world = worker.world
    again = worker.handle("reset", {"episode": {"scene": "mine", "house": house}, "panorama": False})
    assert worker.world is world and first["pose"] == again["pose"]
    assert len(worker.world.house.rooms) == len(house["rooms"])


@pytest.mark.parametrize(
    ("change", "message"),
    [
        (lambda h: h.update(outline={"x0": 0, "y0": 0, "x1": 1e7, "y1": 10}), "not a finite number"),
        (lambda h: h.update(outline={"x0": 0, "y0": 0, "x1": 500, "y1": 10}), "outline"),
        (lambda h: h["rooms"][0].update(type="ballroom"), "unknown type"),
        (lambda h: h["objects"][0].update(category="spaceship"), "unknown category"),
        (lambda h: h["objects"][0].update(x=float("nan")), "not a finite number"),
        (lambda h: h.update(objects=h["objects"] * 100), "at most"),
        (lambda h: h.pop("walls"), "'walls' must be a list"),
        (lambda h: h["rooms"][0].pop("rect"), "bad or missing field"),
    ],
)
def test_core_refuses_a_bad_inline_house_with_what_is_wrong(worker, change, message):
    house = generate_house(2003).to_dict()
    change(house)
    with pytest.raises(protocol.ProtocolError) as err:
        worker.handle("reset", {"episode": {"scene": "x", "house": house}, "panorama": False})
    assert err.value.code == protocol.BAD_REQUEST and message in err.value.message


def test_core_finds_a_named_scene_only_in_its_scenes_folder(tmp_path):
    (tmp_path / "flat.json").write_text(json.dumps(generate_house(2003).to_dict()))
    w = SimWorker(0, SimConfig(scenes_dir=str(tmp_path)))
    try:
        out = w.handle("reset", {"episode": {"scene": "flat"}, "panorama": False})
        assert out["step"] == 0 and len(w.world.house.rooms) == len(generate_house(2003).rooms)
        with pytest.raises(protocol.ProtocolError, match="no scene named"):
            w.handle("reset", {"episode": {"scene": "other"}, "panorama": False})
    finally:
        w.close()
    with pytest.raises(protocol.ProtocolError, match="no scenes folder"):
        SimWorker(1, SimConfig()).handle("reset", {"episode": {"scene": "flat"}})


@pytest.mark.parametrize("heading", [math.inf, -math.inf, math.nan])
def test_core_refuses_a_start_heading_that_is_not_finite(worker, heading):
    with pytest.raises(protocol.ProtocolError) as err:
        worker.handle("reset", {"episode": {"scene": 2003, "start_heading": heading}})
    assert err.value.code == protocol.MALFORMED


def test_core_needs_a_reset_first():
    w = SimWorker(3, SimConfig())
    with pytest.raises(protocol.ProtocolError) as err:
        w.handle("observe", {})
    assert err.value.code == protocol.NO_EPISODE


# ----------------------------------------------------------------------------------- the process
@pytest.fixture(scope="module")
def system(bus_system):
    """A router and a 2-worker sim service, each its own process, meeting only at the router."""
    started = bus_system([("sim", ["--workers", "2"])], "t")
    return {
        "session": started.session,
        "ns": started.namespace,
        "sim": started.procs["sim0"],
        "endpoint": started.endpoint,
    }


def test_status_sees_the_service(system, live_tokens):
    keys = live_tokens(system["session"], protocol.live_selector(system["ns"]))
    tokens = [protocol.LiveInfo.parse(k) for k in keys]
    assert [t.service for t in tokens] == ["sim"]
    assert tokens[0].pid == system["sim"].pid and tokens[0].version


def test_round_trip_returns_the_right_observation(system):
    s, ns = system["session"], system["ns"]
    ep = episode_map("val_unseen:3")
    obs = request(s, protocol.sim_key(ns, 0, "reset"), 60, episode=ep)
    assert obs["episode_id"] == "val_unseen_0003" and obs["worker"] == 0
    # the same panorama rendered in this process
    world = World(generate_house(ep["scene"]))
    world.reset(*ep["start_position"], ep["start_heading"])
    local = world.panorama()
    remote = obs["panorama"]
    assert np.abs(protocol.mm_to_depth(remote["depth_mm"]) - local.depth).max() <= 0.0006
    assert np.abs(remote["rgb"].astype(int) - local.rgb.astype(int)).mean() < 1.0
    assert (remote["objects"] == local.objects).mean() > 0.99
    moved = request(s, protocol.sim_key(ns, 0, "act"), 30, move_to={"heading": 0.0, "distance": 0.5})
    world.move_to(0.0, 0.5)
    assert moved["pose"]["x"] == pytest.approx(world.pose.x) and moved["pose"]["y"] == pytest.approx(
        world.pose.y
    )
    world.close()


@pytest.mark.skipif(shm.HOST is None, reason="no usable /dev/shm on this host")
def test_a_frame_fetched_from_this_host_stays_in_shared_memory(system):
    s, ns = system["session"], system["ns"]
    request(s, protocol.sim_key(ns, 1, "reset"), 60, episode=episode_map("val_unseen:4"))
    got: list[int] = []
    meter = lambda _sent, received: got.append(received)  # noqa: E731
    moved = request(s, protocol.sim_key(ns, 1, "act"), 30, meter, action="TURN_LEFT")
    frame = moved["panorama"]["frame"]
    near = request(s, protocol.sim_key(ns, 1, "frame"), 30, meter, frame=frame)["panorama"]
    far = request(s, protocol.sim_key(ns, 1, "frame"), 30, meter, frame=frame, shm_host="another-host")
    assert got[0] > 4_000_000 and got[1] < 4_000 and got[2] > 4_000_000  # an act never points
    for name in ("rgb", "depth_mm", "objects", "rooms"):
        assert np.array_equal(near[name], moved["panorama"][name]), name
        assert np.array_equal(far["panorama"][name], near[name]), name
    assert near["labels"] == moved["panorama"]["labels"] and near["rgb"].std() > 10
    seen = request(s, protocol.sim_key(ns, 1, "observe"), 30, meter)["panorama"]  # the same still world
    assert got[3] < 4_000 and np.array_equal(seen["rgb"], near["rgb"]) and seen["frame"] > frame


def test_two_workers_serve_two_episodes_without_cross_talk(system):
    s, ns = system["session"], system["ns"]
    results: dict[int, list] = {0: [], 1: []}
    refs = {0: "val_unseen:10", 1: "val_unseen:55"}

    def drive(w: int) -> None:
        obs = request(s, protocol.sim_key(ns, w, "reset"), 60, episode=episode_map(refs[w]))
        results[w].append(obs)
        for _ in range(4):
            results[w].append(
                request(s, protocol.sim_key(ns, w, "act"), 30, action="TURN_LEFT", panorama=False)
            )

    threads = [threading.Thread(target=drive, args=(w,)) for w in (0, 1)]
    for t in threads:
        t.start()
    for t in threads:
        t.join(120)
    for w in (0, 1):
        ep = find_episode(refs[w])
        assert all(r["worker"] == w and r["episode_id"] == ep.episode_id for r in results[w])
        assert [r["step"] for r in results[w]] == [0, 1, 2, 3, 4]
        assert results[w][-1]["pose"]["x"] == pytest.approx(ep.start_position[0], abs=1e-3)


def test_bad_messages_get_errors_and_the_service_keeps_serving(system):
    s, ns = system["session"], system["ns"]
    replies = list(s.get(protocol.sim_key(ns, 0, "act"), payload=b"\xc1garbage", timeout=10))
    msg = protocol.decode(replies[0].ok.payload.to_bytes())
    assert msg["ok"] is False and msg["error"]["code"] == protocol.MALFORMED
    with pytest.raises(RemoteError, match="unknown action"):
        request(s, protocol.sim_key(ns, 0, "act"), 10, action="JUMP")
    with pytest.raises(NoReply):
        request(s, protocol.sim_key(ns, 9, "act"), 1.0, action="STOP")  # no such worker: silence, not a hang
    for path in ("/proc/self/fd/1", "/dev/zero"):  # once these blocked the worker or ate the host's memory
        with pytest.raises(RemoteError, match="not a seed or a scene name"):
            request(s, protocol.sim_key(ns, 1, "reset"), 10, episode={"scene": path}, panorama=False)
    assert request(s, protocol.sim_key(ns, 1, "observe"), 30, panorama=False)["worker"] == 1


@contextlib.contextmanager
def _collecting(session, key: str):
    """The payloads published on `key` while the block runs, as they arrive."""
    got: list[bytes] = []
    sub = session.declare_subscriber(key, lambda sample: got.append(sample.payload.to_bytes()))
    try:
        yield got
    finally:
        sub.undeclare()


def test_poses_are_published_at_every_low_level_step(system):
    s, ns = system["session"], system["ns"]
    request(s, protocol.sim_key(ns, 0, "reset"), 60, episode=episode_map("val_unseen:0"), panorama=False)
    with _collecting(s, protocol.sim_key(ns, 0, "pose")) as got:
        time.sleep(0.3)
        out = request(
            s, protocol.sim_key(ns, 0, "act"), 30, move_to={"heading": 0.5, "distance": 1.0}, panorama=False
        )
        deadline = time.time() + 5
        while len(got) < out["steps"] and time.time() < deadline:
            time.sleep(0.05)
    assert len(got) == out["steps"] == 2 + 4
    assert protocol.decode(got[-1])["pose"]["x"] == pytest.approx(out["pose"]["x"])


def test_a_panorama_is_published_to_a_subscriber(system):
    s, ns = system["session"], system["ns"]
    request(s, protocol.sim_key(ns, 0, "reset"), 60, episode=episode_map("val_unseen:0"), panorama=False)
    with _collecting(s, protocol.sim_key(ns, 0, "panorama")) as got:
        deadline = time.time() + 10
        while not got and time.time() < deadline:  # the sim publishes once it has seen the subscriber
            out = request(s, protocol.sim_key(ns, 0, "act"), 30, action="TURN_LEFT", pixels=False)
            time.sleep(0.2)
    pano = protocol.decode(got[-1])
    assert pano["frame"] <= out["panorama"]["frame"] and pano["rgb"].shape[0] == 12
    assert pano["rgb"].std() > 10 and pano["depth_mm"].max() > 500


def test_killing_the_service_is_seen_at_once(system):
    s, ns = system["session"], system["ns"]
    events = []
    sub = s.liveliness().declare_subscriber(
        protocol.live_selector(ns), lambda sample: events.append(sample.kind)
    )
    time.sleep(0.3)
    killed = time.time()
    os.kill(system["sim"].pid, signal.SIGKILL)
    while time.time() - killed < 5 and not any(str(k).endswith("DELETE") for k in events):
        time.sleep(0.02)
    sub.undeclare()
    assert any(str(k).endswith("DELETE") for k in events), events
    assert time.time() - killed < 5

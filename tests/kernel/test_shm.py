"""Shared-memory replies: the ring's round trip, every way a pointer can fail to be read (a slot written
again, a ring gone or replaced, a hostile pointer), the sweep of dead processes' rings, and the reply
path over a real Zenoh router: a pointer on this host, inline for another host or once a pointer is lost,
inline for good when /dev/shm has no room or for a client the rings refuse."""

from __future__ import annotations

import fcntl
import json
import os
import shutil
import subprocess
import sys
import time

import msgpack
import numpy as np
import pytest

from tsnav.kernel import protocol, shm
from tsnav.kernel.bus import handle_query, open_session, request
from tsnav.kernel.config import load
from tsnav.ops import local

pytestmark = pytest.mark.skipif(shm.HOST is None, reason="no usable /dev/shm on this host")


LAYOUT = {"depth_mm": ((12, 64, 64), np.uint16), "rgb": ((12, 128, 128, 3), np.uint8)}


@pytest.fixture
def ring():
    r = shm.SharedFrames()
    yield r
    r.close()


def _render(ring: shm.SharedFrames, value: int, layout=LAYOUT) -> dict:
    arrays = ring.arrays(layout)
    for a in arrays.values():
        a[...] = value
    return arrays


def _through(ring: shm.SharedFrames, panorama: dict, host=shm.HOST) -> dict:
    """A reply carrying `panorama` encoded by the ring for a request from `host`, decoded by a client."""
    frame = ring.encode({"v": protocol.SCHEMA_VERSION, "ok": True, "panorama": panorama}, {"shm_host": host})
    assert frame is not None and len(frame) < 2000  # the map and the pointer, no pixels
    return protocol.decode(frame, shm.read_tail)["panorama"]


def _pointer(frame: bytes) -> dict:
    n = int.from_bytes(frame[: protocol.HEADER], "little")
    return msgpack.unpackb(frame[protocol.HEADER : protocol.HEADER + n])["shm_tail"]


def test_a_frame_rendered_into_a_slot_comes_back_whole(ring):
    pano = {"frame": 7, **_render(ring, 3)}
    back = _through(ring, pano)
    assert back["frame"] == 7
    for name in LAYOUT:
        assert np.array_equal(back[name], pano[name]) and back[name].dtype == pano[name].dtype
    rgb = _through(ring, {"rgb": pano["rgb"], "empty": np.zeros((0, 3), np.float32)})
    assert np.array_equal(rgb["rgb"], pano["rgb"]) and rgb["empty"].shape == (0, 3)


def test_only_a_client_on_this_host_gets_a_pointer_and_only_to_one_slot(ring):
    full = {"v": protocol.SCHEMA_VERSION, "panorama": _render(ring, 1)}
    assert ring.encode(full, {"shm_host": "another-host"}) is None
    assert ring.encode(full, {}) is None
    other = _render(ring, 2)
    assert ring.encode({**full, "extra": other["rgb"]}, {"shm_host": shm.HOST}) is None  # two frames
    assert ring.encode({**full, "mine": np.ones(3)}, {"shm_host": shm.HOST}) is None  # private memory
    assert ring.encode({**full, "part": other["rgb"][:, ::2]}, {"shm_host": shm.HOST}) is None
    assert ring.encode({"v": 1, "n": 3}, {"shm_host": shm.HOST}) is None  # nothing to share
    assert protocol.decode(protocol.encode(full))["panorama"]["rgb"].max() == 1  # inline, as ever


def test_a_slot_rendered_into_again_is_lost_not_torn(ring):
    first = _render(ring, 1)
    frame = ring.encode({"v": 1, "ok": True, "p": first}, {"shm_host": shm.HOST})
    for k in range(ring.slots - 1):  # every other slot: the first is still intact
        _render(ring, 10 + k)
    assert protocol.decode(frame, shm.read_tail)["p"]["rgb"].max() == 1
    _render(ring, 99)  # the ring comes round to the first slot
    with pytest.raises(shm.SharedFrameLost, match="rendered into again"):
        protocol.decode(frame, shm.read_tail)


def test_a_larger_frame_makes_a_new_ring_and_a_closed_one_is_gone(ring):
    small = _render(ring, 5)
    frame = ring.encode({"v": 1, "p": small}, {"shm_host": shm.HOST})
    old = ring.name
    big = _render(ring, 6, {"rgb": ((ring.slot_size + 1,), np.uint8)})
    assert ring.name != old and not os.path.exists(os.path.join(shm.SHM_DIR, old))
    assert small["rgb"].max() == 5  # the old frame's arrays live on in their map
    with pytest.raises(shm.SharedFrameLost, match="cannot be opened"):
        protocol.decode(frame, shm.read_tail)
    assert _through(ring, {"rgb": big["rgb"]})["rgb"].max() == 6
    name = ring.name
    ring.close()
    assert not os.path.exists(os.path.join(shm.SHM_DIR, name))
    assert name in shm._maps  # the reader still maps it, until it opens another ring
    again = shm.SharedFrames()
    try:
        _through(again, {"rgb": _render(again, 7)["rgb"]})
        assert name not in shm._maps and again.name in shm._maps  # a ring that is gone is unmapped
    finally:
        again.close()


@pytest.mark.parametrize(
    "pointer",
    [
        None,
        [1, 2],
        {"name": "../../etc/passwd", "slot": 0, "seq": 2, "size": 10},
        {"name": "tsnav-frames-../x", "slot": 0, "seq": 2, "size": 10},
        {"name": "tsnav-frames-" + "a" * 32, "slot": 0, "seq": 2, "size": 10},  # no such ring
        {"slot": 0, "seq": 2, "size": 10},
    ],
)
def test_a_hostile_or_stale_pointer_is_lost_with_a_reason(pointer):
    with pytest.raises(shm.SharedFrameLost):
        shm.read_tail(pointer)


@pytest.mark.parametrize(
    "change",
    [{"slot": 99}, {"slot": -1}, {"size": 1 << 40}, {"size": 0}, {"seq": 3}, {"seq": "2"}, {"slot": True}],
)
def test_a_pointer_outside_its_ring_is_lost(ring, change):
    frame = ring.encode({"v": 1, "p": _render(ring, 1)}, {"shm_host": shm.HOST})
    pointer = _pointer(frame)
    assert shm.read_tail(pointer)
    with pytest.raises(shm.SharedFrameLost):
        shm.read_tail({**pointer, **change})


def test_a_file_that_is_no_ring_is_refused():
    name = "tsnav-frames-" + "b" * 32
    path = os.path.join(shm.SHM_DIR, name)
    try:
        with open(path, "wb") as f:
            f.write(b"not a ring" * 1000)
        with pytest.raises(shm.SharedFrameLost, match="not a tsnav ring"):
            shm.read_tail({"name": name, "slot": 0, "seq": 2, "size": 10})
    finally:
        os.unlink(path)


def test_the_sweep_deletes_only_old_unlocked_rings(ring):
    _render(ring, 0)
    dead, young = ("tsnav-frames-" + c * 32 for c in "cd")
    for name in (dead, young):
        open(os.path.join(shm.SHM_DIR, name), "wb").close()
    old = time.time() - 2 * shm.STALE_S
    for path in (os.path.join(shm.SHM_DIR, dead), os.path.join(shm.SHM_DIR, ring.name)):
        os.utime(path, (old, old))
    try:
        assert shm.sweep() >= 1
        assert not os.path.exists(os.path.join(shm.SHM_DIR, dead))  # its process is gone
        assert os.path.exists(os.path.join(shm.SHM_DIR, young))  # may be a ring being made
        assert os.path.exists(os.path.join(shm.SHM_DIR, ring.name))  # locked: its process lives
    finally:
        for name in (dead, young):
            if os.path.exists(os.path.join(shm.SHM_DIR, name)):
                os.unlink(os.path.join(shm.SHM_DIR, name))


def test_a_killed_process_leaves_an_unlocked_ring_the_sweep_removes():
    code = (
        "import sys, time; import numpy as np; from tsnav.kernel import shm; r = shm.SharedFrames();"
        "r.arrays({'x': ((8,), np.uint8)});"
        "print(r.name, flush=True); time.sleep(60)"
    )
    child = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, text=True)
    name = child.stdout.readline().strip()
    path = os.path.join(shm.SHM_DIR, name)
    fd = os.open(path, os.O_RDONLY)
    try:
        with pytest.raises(BlockingIOError):  # the living owner holds its lock
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    finally:
        os.close(fd)
    child.kill()
    child.wait()
    old = time.time() - 2 * shm.STALE_S
    os.utime(path, (old, old))
    shm.sweep()
    assert not os.path.exists(path)


def test_another_network_namespace_is_another_host():
    code = "from tsnav.kernel import shm; print(shm.HOST)"
    out = subprocess.run(["unshare", "--net", sys.executable, "-c", code], capture_output=True, text=True)
    if out.returncode != 0:
        pytest.skip(f"cannot make a network namespace here: {out.stderr.strip()[:200]}")
    other = out.stdout.strip()
    assert other != str(shm.HOST) and other.split(":")[0] == shm.HOST.split(":")[0]  # same boot


class RacedRing(shm.SharedFrames):
    """A test double of a race: each slot is rendered into again right after its pointer is made, as
    if the sim had rendered SLOTS more panoramas before the client read this one."""

    def encode(self, full, request):
        frame = super().encode(full, request)
        if frame is not None:
            pointer = _pointer(frame)
            shm.SEQ.pack_into(self._map, shm.HEAD.size + 8 * pointer["slot"], pointer["seq"] + 1)
        return frame


@pytest.fixture
def zenoh_pair():
    """A router and two sessions on it: (server session, client session, key)."""
    system = local.start([], "shm")
    cfg = load(flags={"bus.connect": (system.endpoint,), "bus.namespace": system.namespace}, env={})
    server, client = open_session(cfg.bus), open_session(cfg.bus)
    yield server, client, f"tsnav/{system.namespace}/test/frame"
    client.close()
    server.close()
    local.stop(system)


def _until_linked(client, key):
    for _ in range(50):  # a fresh session's routes arrive shortly after it opens
        if list(client.get(key, payload=protocol.encode({"id": "x"}), timeout=1.0)):
            return
        time.sleep(0.1)


@pytest.mark.parametrize("ring_kind", ["ring", "raced"])
def test_a_frame_crosses_as_a_pointer_and_a_lost_one_is_asked_again(zenoh_pair, ring_kind):
    server, client, key = zenoh_pair
    ring = shm.SharedFrames() if ring_kind == "ring" else RacedRing()
    pano = _render(ring, 0)
    pano["rgb"][...] = np.arange(pano["rgb"].size, dtype=np.uint64).reshape(pano["rgb"].shape) % 251
    asked: list = []

    def answer(query):
        handle_query(query, lambda msg: asked.append(msg.get("shm_host")) or {"panorama": pano}, ring)

    queryable = server.declare_queryable(key, answer)
    try:
        _until_linked(client, key)
        asked.clear()
        received: list[int] = []
        reply = request(client, key, 10.0, lambda _sent, got: received.append(got))
        assert np.array_equal(reply["panorama"]["rgb"], pano["rgb"])
        if ring_kind == "ring":
            assert asked == [shm.HOST] and received[0] < 2000  # only the map and pointer crossed
        else:  # the pointer could not be read: asked again without naming the host, inline
            assert asked == [shm.HOST, None]
            assert received[0] < 2000 and received[1] > pano["rgb"].nbytes
        received.clear()
        other = request(client, key, 10.0, lambda _sent, got: received.append(got), shm_host="another")
        assert np.array_equal(other["panorama"]["rgb"], pano["rgb"]) and received[0] > pano["rgb"].nbytes
    finally:
        queryable.undeclare()
        ring.close()


BARRED_CLIENT = """
import json, sys, time
from tsnav.kernel import protocol
from tsnav.kernel.bus import open_session, request
from tsnav.kernel.config import load
endpoint, namespace, key = sys.argv[1:4]
session = open_session(load(flags={"bus.connect": (endpoint,), "bus.namespace": namespace}, env={}).bus)
while not list(session.get(key, payload=protocol.encode({"id": "x"}), timeout=1.0)):
    time.sleep(0.1)
print(json.dumps([int(request(session, key, 10.0)["panorama"]["rgb"].sum()) for _ in range(3)]))
"""


def test_a_client_the_rings_refuse_asks_for_frames_inline_from_then_on():
    if not shutil.which("setpriv"):
        pytest.skip("setpriv (util-linux) is not installed")
    system = local.start([], "shm")
    cfg = load(flags={"bus.connect": (system.endpoint,), "bus.namespace": system.namespace}, env={})
    server = open_session(cfg.bus)
    key = f"tsnav/{system.namespace}/test/frame"
    ring = shm.SharedFrames()
    pano = _render(ring, 3)
    os.chown(os.path.join(shm.SHM_DIR, ring.name), 65534, 65534)  # another user's ring, mode 0600
    asked: list = []

    def answer(query):
        handle_query(query, lambda msg: asked.append(msg.get("shm_host")) or {"panorama": pano}, ring)

    queryable = server.declare_queryable(key, answer)
    try:
        # the client runs as root without the capabilities that let root open any user's files
        without = ["setpriv", "--bounding-set", "-dac_override,-dac_read_search"]
        out = subprocess.run(
            [*without, sys.executable, "-c", BARRED_CLIENT, system.endpoint, system.namespace, key],
            capture_output=True,
            text=True,
            timeout=120,
        )
        if "setpriv" in out.stderr and out.returncode != 0:
            pytest.skip(f"cannot drop capabilities here: {out.stderr.strip()[:200]}")
        assert out.returncode == 0, out.stderr
        assert json.loads(out.stdout) == [int(pano["rgb"].sum())] * 3
        named = [h for h in asked if h is not None]
        assert named == [shm.HOST] and len(asked) >= 4  # refused once, then inline at once
        assert out.stderr.count("asking for sim frames inline from now on") == 1
    finally:
        queryable.undeclare()
        ring.close()
        server.close()
        local.stop(system)


def test_a_ring_without_room_in_dev_shm_leaves_frames_in_private_memory(monkeypatch):
    def no_room(fd, offset, length):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(shm.os, "posix_fallocate", no_room)
    before = set(os.listdir(shm.SHM_DIR))
    ring = shm.SharedFrames()
    assert ring.arrays(LAYOUT) is None and ring.name is None and "no room" in ring.failed
    monkeypatch.undo()
    assert ring.arrays(LAYOUT) is None  # not tried again: the log says it once
    assert set(os.listdir(shm.SHM_DIR)) <= before  # no file was left behind


def test_a_server_that_points_nowhere_gets_a_protocol_error_after_one_more_ask(zenoh_pair):
    server, client, key = zenoh_pair
    bogus = {"name": "tsnav-frames-" + "e" * 32, "slot": 0, "seq": 2, "size": 100}
    ref = {"__nd__": 1, "dtype": "|u1", "shape": [100], "at": 0, "n": 100}
    head = msgpack.packb({"v": 1, "ok": True, "shm_tail": bogus, "rgb": ref})
    asked: list = []

    def answer(query):
        asked.append(protocol.decode(query.payload.to_bytes()).get("shm_host"))
        query.reply(query.key_expr, len(head).to_bytes(protocol.HEADER, "little") + head)

    queryable = server.declare_queryable(key, answer)
    try:
        _until_linked(client, key)
        asked.clear()
        with pytest.raises(protocol.ProtocolError, match="outside the frame"):
            request(client, key, 10.0)
        assert asked == [shm.HOST, None]  # the pointer of the second answer was not followed
    finally:
        queryable.undeclare()

"""tsnav tap / replay: meters and MCAP in-process, then the commands over a real router in real processes.

Every bus test starts its own router (`python -m tsnav.kernel.router`) on a free port, taps with
`python -m tsnav tap … --connect`, publishes from a separate process, and kills what it started.
"""

from __future__ import annotations

import base64
import contextlib
import json
import math
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader

from tsnav.kernel import protocol
from tsnav.kernel.errors import UserError
from tsnav.ops.local import free_port
from tsnav.ops.tap import (
    COMPRESSED_IMAGE_SCHEMA,
    POSE_IN_FRAME_SCHEMA,
    BandwidthMeter,
    McapRecorder,
    RateMeter,
    Tap,
    TapMessage,
    format_json,
    format_text,
    iter_raw,
    json_view,
    open_recording,
    run_tap,
    yaw_quaternion,
)
from tsnav.world.topdown import panorama_strip

POSE_KEY = "tsnav/test/sim/0/pose"
JUNK_KEY = "tsnav/test/sim/0/junk"
PANO_KEY = "tsnav/test/sim/0/panorama"
OBS_KEY = "tsnav/test/obs"  # any key: an observation reply relayed as a put
GARBAGE = b"\xc1 this is not msgpack"
PUBLISHER = r"""
import sys, time
import numpy as np
from tsnav.kernel import protocol
from tsnav.kernel.bus import open_session
from tsnav.kernel.config import load

ep, n, hz = sys.argv[1], int(sys.argv[2]), float(sys.argv[3])
with open_session(load(flags={"bus.connect": [ep]}, env={}).bus) as s:
    pose = s.declare_publisher(sys.argv[4])
    junk = s.declare_publisher(sys.argv[5])
    image = np.arange(4 * 8 * 3, dtype=np.uint8).reshape(4, 8, 3)
    t0 = time.monotonic()
    while not (pose.matching_status.matching and junk.matching_status.matching) and time.monotonic() < t0 + 5:
        time.sleep(0.01)  # puts made before the session knows the taps' subscribers would be lost
    t0 = time.monotonic()
    for i in range(n):
        depth = np.full((2, 3), i, dtype=np.uint16)
        pose.put(protocol.encode({"seq": i, "pose": {"x": i * 0.1, "y": 1.0, "heading": 0.5},
                                  "image": image, "depth_mm": depth}))
        time.sleep(max(0.0, t0 + (i + 1) / hz - time.monotonic()))
    junk.put(sys.argv[6].encode("latin-1"))
    time.sleep(0.3)  # let the last messages leave before the session closes
"""


# ------------------------------------------------------------------------------------------ helpers
def clean_env() -> dict[str, str]:
    return {k: v for k, v in os.environ.items() if not k.upper().startswith("TSNAV")}


class Proc:
    """A child process whose stdout/stderr lines are collected by threads, so it never blocks on a pipe."""

    def __init__(self, *args: str):
        self.p = subprocess.Popen(
            [sys.executable, *args],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
            env=clean_env(),
        )
        self.out: list[str] = []
        self.err: list[str] = []
        self._cond = threading.Condition()
        self._threads = [
            threading.Thread(target=self._pump, args=(self.p.stdout, self.out), daemon=True),
            threading.Thread(target=self._pump, args=(self.p.stderr, self.err), daemon=True),
        ]
        for t in self._threads:
            t.start()

    def _pump(self, stream, lines: list[str]) -> None:
        for line in stream:
            with self._cond:
                lines.append(line.rstrip("\n"))
                self._cond.notify_all()

    def wait_for(self, text: str, timeout: float = 10.0) -> None:
        """Blocks until a stderr line contains `text`."""
        end = time.monotonic() + timeout
        with self._cond:
            while not any(text in line for line in self.err):
                ended = self.p.poll() is not None and not any(t.is_alive() for t in self._threads)
                if ended or time.monotonic() > end:
                    raise AssertionError(f"no {text!r} on stderr; got {self.err} (rc {self.p.poll()})")
                self._cond.wait(0.1)

    def wait(self, timeout: float = 20.0) -> int:
        rc = self.p.wait(timeout=timeout)
        for t in self._threads:
            t.join(timeout=5)
        return rc

    @property
    def stdout(self) -> str:
        return "\n".join(self.out)

    @property
    def stderr(self) -> str:
        return "\n".join(self.err)

    def kill(self) -> None:
        if self.p.poll() is None:
            self.p.kill()
        with contextlib.suppress(subprocess.TimeoutExpired):
            self.wait(timeout=10)


@pytest.fixture
def procs():
    """Processes a test starts; all killed and reaped at the end, whatever happened."""
    started: list[Proc] = []
    yield started
    for p in reversed(started):
        p.kill()


@pytest.fixture
def router(procs) -> str:
    """A fresh router on a free port; its endpoint."""
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    r = Proc("-m", "tsnav.kernel.router", "--listen", endpoint)
    procs.append(r)
    r.wait_for("router listening")
    return endpoint


def start_tap(procs, endpoint: str, *args: str, key: str = "tsnav/test/**") -> Proc:
    tap = Proc("-m", "tsnav", "tap", key, "--connect", endpoint, *args)
    procs.append(tap)
    tap.wait_for("tapping")
    return tap


def publish(procs, endpoint: str, n: int = 50, hz: float = 100.0) -> Proc:
    pub = Proc("-c", PUBLISHER, endpoint, str(n), str(hz), POSE_KEY, JUNK_KEY, GARBAGE.decode("latin-1"))
    procs.append(pub)
    return pub


def tsnav(*args: str, timeout: float = 20) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "tsnav", *args],
        capture_output=True,
        text=True,
        timeout=timeout,
        env=clean_env(),
    )


def raw_messages(path: Path) -> dict[str, list[bytes]]:
    out: dict[str, list[bytes]] = {}
    for t_ns, key, data in iter_raw(open_recording(path)):
        assert t_ns > 1e18  # unix ns
        out.setdefault(key, []).append(data)
    return out


# ------------------------------------------------------------------------------------------ in-process
def test_rate_meter_over_synthetic_times():
    m = RateMeter(window=5)
    assert m.stats() is None
    m.add(0.0)
    assert m.stats() is None
    for t in (0.1, 0.3, 0.4, 0.5):  # intervals 0.1, 0.2, 0.1, 0.1
        m.add(t)
    s = m.stats()
    assert s.window == 5 and s.rate == pytest.approx(8.0)  # 4 intervals over 0.5 s
    assert (s.mean, s.min, s.max) == pytest.approx((0.125, 0.1, 0.2))
    assert s.std == pytest.approx(math.sqrt((3 * 0.025**2 + 0.075**2) / 4))
    for i in range(1, 11):  # the window keeps only the last 5: a steady 100 Hz
        m.add(1.0 + i / 100)
    s = m.stats()
    assert s.window == 5 and s.rate == pytest.approx(100.0) and s.std == pytest.approx(0, abs=1e-9)
    assert m.total == 15
    with pytest.raises(ValueError):
        RateMeter(window=1)


def test_bandwidth_meter_over_synthetic_sizes():
    m = BandwidthMeter(window=4)
    m.add(0.0, 5000)
    assert m.stats() is None
    for i, n in enumerate((1000, 2000, 3000, 4000), start=1):
        m.add(i * 0.5, n)
    s = m.stats()  # window: 1000..4000 at 0.5..2.0 s: 9000 bytes arrived over 1.5 s
    assert s.window == 4 and s.bytes_per_s == pytest.approx(6000.0)
    assert (s.mean, s.min, s.max) == (2500.0, 1000, 4000)
    assert m.total == 5 and m.total_bytes == 15000


def test_tap_counts_and_formats_without_a_bus():
    tap = Tap("tsnav/**", count=3)
    payload = protocol.encode({"pose": {"x": 1.25, "y": 2.0}, "rgb": np.zeros((12, 224, 224, 3), np.uint8)})
    for i in range(5):
        tap.on_payload(POSE_KEY, payload, t_ns=1_700_000_000_000_000_000 + i, mono=i * 0.01)
    assert tap.received == 3 and tap.done.is_set()
    msgs = tap.drain(0.1)
    assert len(msgs) == 3
    assert tap.report().hz.rate == pytest.approx(100.0)
    line = format_text(msgs[0])
    assert POSE_KEY in line and "<uint8 12x224x224x3>" in line and '"x": 1.25' in line
    junk = TapMessage(1_700_000_000_000_000_000, JUNK_KEY, GARBAGE)
    assert format_text(junk).endswith(f"<{len(GARBAGE)} bytes, not a tsnav message>")
    assert json.loads(format_json(junk))["message"] is None
    wrong_version = TapMessage(0, JUNK_KEY, protocol.encode({"v": 99}) + b"")
    assert "not a tsnav message" in format_text(wrong_version)
    assert json.loads(format_json(msgs[1]))["message"]["rgb"] == "<uint8 12x224x224x3>"


def test_run_tap_stops_on_count_and_on_duration():
    tap = Tap("k", count=2)
    seen = []
    threading.Timer(0.05, lambda: [tap.on_payload("k", b"x") for _ in range(3)]).start()
    summary = run_tap(tap, duration=5, echo=seen.append)
    assert summary.reason == "count" and len(seen) == 2
    t0 = time.monotonic()
    summary = run_tap(Tap("k"), duration=0.3, report=lambda r: None)
    assert summary.reason == "duration" and 0.25 < time.monotonic() - t0 < 2


def test_mcap_recorder_layout_and_lossless_raw(tmp_path):
    path = tmp_path / "r.mcap"
    big = np.zeros((300, 300), np.uint8)  # 90 KB: over the inline limit
    payloads = [
        protocol.encode(
            {"seq": i, "pose": {"x": float(i)}, "small": np.arange(6.0), "big": big, "nan": math.nan}
        )
        for i in range(3)
    ]
    with McapRecorder(path, "tsnav/**") as rec:
        for i, p in enumerate(payloads):
            rec.write(TapMessage(1_700_000_000_000_000_000 + i, POSE_KEY, p))
        rec.write(TapMessage(1_700_000_000_000_000_009, JUNK_KEY, GARBAGE))
    with open(path, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        by_topic = {ch.topic: ch for ch in summary.channels.values()}
        assert set(by_topic) == {POSE_KEY, POSE_KEY + "/@raw", JUNK_KEY, JUNK_KEY + "/@raw"}
        view, raw = by_topic[POSE_KEY], by_topic[POSE_KEY + "/@raw"]
        assert view.message_encoding == "json" and raw.message_encoding == "msgpack" and raw.schema_id == 0
        schema = summary.schemas[view.schema_id]
        assert schema.encoding == "jsonschema"
        props = json.loads(schema.data)["properties"]
        assert props["small"]["properties"]["data_base64"]["contentEncoding"] == "base64"
        assert summary.statistics.channel_message_counts[view.id] == 3
        views = [json.loads(m.data) for _, ch, m in reader.iter_messages(topics=[POSE_KEY])]
        assert views[0]["small"]["shape"] == [6] and "data_base64" in views[0]["small"]
        assert views[0]["big"] == {"dtype": "uint8", "shape": [300, 300], "nbytes": 90000}
        assert views[0]["nan"] is None
        junk = [json.loads(m.data) for _, _, m in reader.iter_messages(topics=[JUNK_KEY])]
        assert junk[0]["bytes"] == len(GARBAGE) and "tsnav_error" in junk[0]
    assert json_view(np.arange(3, dtype=np.float32))["data_base64"] == "AAAAAAAAgD8AAABA"
    assert raw_messages(path) == {POSE_KEY: payloads, JUNK_KEY: [GARBAGE]}


# ------------------------------------------------------------------------------------------ Foxglove channels
VIEWS, SIDE = 12, 32
# one flat colour per view, R, G and B all different, so a swapped channel order shows
COLOURS = np.array([[(40 + 17 * i) % 256, (230 - 13 * i) % 256, (90 + 61 * i) % 256] for i in range(VIEWS)])


def panorama_views() -> np.ndarray:
    rgb = np.zeros((VIEWS, SIDE, SIDE, 3), np.uint8)
    rgb[:] = COLOURS[:, None, None, :].astype(np.uint8)
    return rgb


def decoded_image(message: dict) -> np.ndarray:
    """The RGB pixels of a foxglove.CompressedImage JSON message."""
    import cv2

    assert message["format"] == "jpeg" and message["frame_id"] == "panorama"
    bgr = cv2.imdecode(np.frombuffer(base64.b64decode(message["data"]), np.uint8), cv2.IMREAD_COLOR)
    assert bgr is not None
    return cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)


def assert_strip_colours(image: np.ndarray) -> None:
    """Each view's patch in the strip (view 0 in the middle, as panorama_strip lays them) is its colour."""
    strip = panorama_strip(panorama_views())
    assert image.shape == strip.shape == (SIDE, VIEWS * SIDE + (VIEWS - 1) * 2, 3)
    for k in range(VIEWS):
        i = (k + VIEWS // 2 + 1) % VIEWS
        x0 = k * (SIDE + 2)
        patch = image[8:-8, x0 + 8 : x0 + SIDE - 8].reshape(-1, 3).astype(float)
        assert np.abs(patch.mean(axis=0) - COLOURS[i]).max() < 8, (k, i, patch.mean(axis=0), COLOURS[i])


def foxglove_messages(path: Path) -> tuple[dict, dict[str, list[tuple[int, dict]]]]:
    """(channels by topic, [(log time, JSON message)] by topic) of a recording's JSON channels."""
    with open(path, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        by_topic = {ch.topic: ch for ch in summary.channels.values()}
        out: dict[str, list[tuple[int, dict]]] = {}
        for _, ch, m in reader.iter_messages(log_time_order=True):
            if ch.message_encoding == "json":
                out.setdefault(ch.topic, []).append((m.log_time, json.loads(m.data)))
    return {"channels": by_topic, "schemas": summary.schemas}, out


def test_mcap_foxglove_image_and_pose_channels(tmp_path):
    path = tmp_path / "fox.mcap"
    rgb = panorama_views()
    headings = [math.pi / 2 - 2 * math.pi * i / VIEWS for i in range(VIEWS)]
    pano = {  # the sim's panorama publication: the panorama map plus episode_id and pose
        "episode_id": "e0",
        "pose": {"x": 1.5, "y": -2.0, "heading": math.pi / 2},
        "views": VIEWS,
        "hfov": 90.0,
        "headings": headings,
        "rgb": rgb,
        "depth_mm": np.full((VIEWS, 8, 8), 1500, np.uint16),
    }
    obs = {  # an observation with JPEG views (sim.jpeg)
        "id": "0123456789abcdef",
        "ok": True,
        "episode_id": "e0",
        "worker": 0,
        "pose": {"x": 0.0, "y": 0.0, "heading": math.pi},
        "step": 3,
        "stopped": False,
        "panorama": {
            "views": VIEWS,
            "hfov": 90.0,
            "headings": headings,
            "rgb_jpeg": protocol.jpeg_views(rgb, 95),
        },
    }
    payloads = {
        PANO_KEY: [protocol.encode(pano)],
        OBS_KEY: [
            protocol.encode(obs),
            protocol.encode({**obs, "panorama": {"views": 1, "rgb_jpeg": [b"not a jpeg"]}}),  # no image
        ],
        POSE_KEY: [
            protocol.encode({"episode_id": "e0", "pose": {"x": 0.25, "y": 0.5, "heading": h}})
            for h in (0.0, math.pi / 2, -math.pi / 4)
        ],
    }
    payloads[POSE_KEY].append(
        protocol.encode({"episode_id": "e0", "pose": {"x": 1.0, "y": 2.0}})
    )  # no heading
    t0 = 1_700_000_000_123_456_789
    order = [
        (PANO_KEY, 0),
        (POSE_KEY, 0),
        (OBS_KEY, 0),
        (POSE_KEY, 1),
        (OBS_KEY, 1),
        (POSE_KEY, 2),
        (POSE_KEY, 3),
    ]
    with McapRecorder(path, "tsnav/**") as rec:
        for n, (key, i) in enumerate(order):
            rec.write(TapMessage(t0 + n * 1000, key, payloads[key][i]))
    assert rec.images == 2 and rec.poses == 6 and rec.keys == 3

    meta, msgs = foxglove_messages(path)
    channels, schemas = meta["channels"], meta["schemas"]
    assert set(channels) == {
        *(k + s for k in (PANO_KEY, OBS_KEY) for s in ("", "/@raw", "/image", "/pose")),
        *(POSE_KEY + s for s in ("", "/@raw", "/pose")),
    }
    for key in (PANO_KEY, OBS_KEY, POSE_KEY):
        for suffix, role, name in (
            ("/image", "image", "foxglove.CompressedImage"),
            ("/pose", "pose", "foxglove.PoseInFrame"),
        ):
            ch = channels.get(key + suffix)
            if ch is None:
                continue
            assert ch.message_encoding == "json"
            assert ch.metadata == {"tsnav.role": role, "tsnav.key": key}
            schema = schemas[ch.schema_id]
            assert schema.name == name and schema.encoding == "jsonschema"
            assert json.loads(schema.data)["title"] == name
    image_schema = json.loads(schemas[channels[PANO_KEY + "/image"].schema_id].data)
    assert image_schema["properties"]["data"] == {"type": "string", "contentEncoding": "base64"}
    assert set(image_schema["properties"]) == {"timestamp", "frame_id", "data", "format"}
    assert set(image_schema["properties"]["timestamp"]["properties"]) == {"sec", "nsec"}

    # the images: one from rgb, one from rgb_jpeg; the undecodable JPEG gave none
    [(t_pano, pano_image)] = msgs[PANO_KEY + "/image"]
    [(t_obs, obs_image)] = msgs[OBS_KEY + "/image"]
    assert t_pano == t0 and pano_image["timestamp"] == {"sec": 1_700_000_000, "nsec": 123_456_789}
    assert t_obs == t0 + 2000 and obs_image["timestamp"]["nsec"] == 123_458_789
    assert_strip_colours(decoded_image(pano_image))
    assert_strip_colours(decoded_image(obs_image))

    # the poses: position in the house frame, heading as a yaw quaternion about +z
    poses = [m for _, m in msgs[POSE_KEY + "/pose"]]
    assert len(poses) == 3  # the pose without a heading has none
    assert all(p["frame_id"] == "house" for p in poses)
    assert poses[1]["pose"]["position"] == {"x": 0.25, "y": 0.5, "z": 0.0}
    q = poses[1]["pose"]["orientation"]
    assert (
        q["x"] == 0
        and q["y"] == 0
        and math.isclose(q["z"], math.sqrt(0.5))
        and math.isclose(q["w"], math.sqrt(0.5))
    )
    assert poses[0]["pose"]["orientation"] == {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0}
    for p, h in zip(poses, (0.0, math.pi / 2, -math.pi / 4), strict=True):
        # the pose's +x axis, rotated by the quaternion, is the sim's forward direction (cos h, sin h)
        o = p["pose"]["orientation"]
        forward = (1 - 2 * (o["y"] ** 2 + o["z"] ** 2), 2 * (o["x"] * o["y"] + o["w"] * o["z"]))
        assert np.allclose(forward, (math.cos(h), math.sin(h)))
    [(_, pano_pose)] = msgs[PANO_KEY + "/pose"]
    assert pano_pose["pose"]["position"] == {"x": 1.5, "y": -2.0, "z": 0.0}
    obs_q = [m["pose"]["orientation"] for _, m in msgs[OBS_KEY + "/pose"]]
    assert len(obs_q) == 2 and all(math.isclose(q["z"], 1.0) and abs(q["w"]) < 1e-12 for q in obs_q)

    # replay reads the raw channels only, and they are the payloads, byte for byte
    rec_read = open_recording(path)
    assert rec_read.messages == len(order)
    assert {channels[k + "/@raw"].id for k in payloads} == set(rec_read.keys)
    assert raw_messages(path) == payloads


def test_foxglove_messages_match_foxglove_schemas(tmp_path):
    jsonschema = pytest.importorskip("jsonschema")
    path = tmp_path / "fox.mcap"
    msg = {"episode_id": "e", "pose": {"x": 1.0, "y": 2.0, "heading": 3.0}, "rgb": panorama_views()}
    with McapRecorder(path) as rec:
        rec.write(TapMessage(1_700_000_000_000_000_000, PANO_KEY, protocol.encode(msg)))
    _, msgs = foxglove_messages(path)
    jsonschema.validate(msgs[PANO_KEY + "/image"][0][1], COMPRESSED_IMAGE_SCHEMA)
    jsonschema.validate(msgs[PANO_KEY + "/pose"][0][1], POSE_IN_FRAME_SCHEMA)
    assert yaw_quaternion(3.0) == {"x": 0.0, "y": 0.0, "z": math.sin(1.5), "w": math.cos(1.5)}


def test_recordings_that_cannot_be_replayed(tmp_path):
    with pytest.raises(UserError, match="cannot read"):
        open_recording(tmp_path / "missing.mcap")
    (tmp_path / "text.mcap").write_text("hello")
    with pytest.raises(UserError, match=r"text\.mcap is not an MCAP file"):
        open_recording(tmp_path / "text.mcap")
    # an unclosed recording (the tap was killed): the complete chunks before the cut still replay
    path = tmp_path / "cut.mcap"
    with McapRecorder(path, chunk_size=512) as rec:
        for i in range(40):
            rec.write(TapMessage(1_700_000_000_000_000_000 + i, POSE_KEY, protocol.encode({"seq": i})))
    whole = path.read_bytes()
    path.write_bytes(whole[: len(whole) // 2])
    cut = open_recording(path)
    assert not cut.complete and cut.messages == len(list(iter_raw(cut)))
    seqs = [protocol.decode(data)["seq"] for _, _, data in iter_raw(cut)]
    assert 5 < len(seqs) < 40 and seqs == list(range(len(seqs)))


# ------------------------------------------------------------------------------------------ over the bus
def test_help_and_user_errors_are_one_line(tmp_path):
    assert "Example" in tsnav("tap", "--help").stdout and "Example" in tsnav("replay", "--help").stdout
    (tmp_path / "junk.mcap").write_bytes(b"\x00" * 100)
    cases = [
        (("tap", "tsnav//x"), "not a valid Zenoh key expression"),
        (("tap", "tsnav/**/**"), "not a valid Zenoh key expression"),
        (("replay", str(tmp_path / "junk.mcap")), f"{tmp_path / 'junk.mcap'} is not an MCAP file"),
        (("replay", str(tmp_path / "none.mcap")), "none.mcap"),
        (
            ("tap", "tsnav/**", "--set", "bus.mode=client", "--connect", f"tcp/127.0.0.1:{free_port()}"),
            "no Zenoh router reachable at tcp/127.0.0.1:",
        ),
    ]
    for args, message in cases:
        out = tsnav(*args)
        assert out.returncode == 2, (args, out.stderr)
        assert message in out.stderr and "Traceback" not in out.stderr
        assert len(out.stderr.strip().splitlines()) == 1
    assert not (tmp_path / "never.mcap").exists()  # the failed client-mode tap below leaves no file
    out = tsnav(*cases[-1][0], "--record", str(tmp_path / "never.mcap"))
    assert out.returncode == 2 and not (tmp_path / "never.mcap").exists()
    with McapRecorder(tmp_path / "empty.mcap"):
        pass
    out = tsnav("replay", str(tmp_path / "empty.mcap"))
    assert out.returncode == 2 and "empty.mcap has no raw tsnav channels" in out.stderr
    with McapRecorder(tmp_path / "one.mcap") as rec:
        rec.write(TapMessage(1, POSE_KEY, protocol.encode({})))
    out = tsnav("replay", str(tmp_path / "one.mcap"), "--key-prefix", "a/*")
    assert out.returncode == 2 and "must be a plain key" in out.stderr


def test_peer_mode_without_a_router_warns_and_waits():
    dead = f"tcp/127.0.0.1:{free_port()}"
    out = tsnav("tap", "tsnav/**", "--connect", dead, "--set", "bus.mode=peer", "--duration", "0.3")
    assert out.returncode == 0, out.stderr
    assert "no router or peer reachable" in out.stderr and "duration reached" in out.stderr


def test_a_router_named_with_connect_that_does_not_answer_is_an_error():
    dead = f"tcp/127.0.0.1:{free_port()}"
    out = tsnav("tap", "tsnav/**", "--connect", dead, "--duration", "0.3")  # client mode: it must answer
    assert out.returncode == 2 and f"no Zenoh router reachable at {dead}" in out.stderr, out.stderr


def test_count_prints_exactly_that_many_lines(router, procs):
    tap = start_tap(procs, router, "--count", "5")
    publish(procs, router)
    assert tap.wait() == 0, tap.stderr
    lines = tap.out
    assert len(lines) == 5
    assert all(POSE_KEY in line and "<uint8 4x8x3>" in line for line in lines)
    assert [int(line.split('"seq": ')[1].split(",")[0]) for line in lines] == [0, 1, 2, 3, 4]
    assert "tap: 5 messages" in tap.stderr and "count reached" in tap.stderr


def test_json_lines_summarise_arrays_and_flag_garbage(router, procs):
    tap = start_tap(procs, router, "--format", "json", "--count", "51")
    publish(procs, router)
    assert tap.wait() == 0, tap.stderr
    rows = [json.loads(line) for line in tap.out]
    assert len(rows) == 51
    poses = [r for r in rows if r["key"] == POSE_KEY]
    assert len(poses) == 50 and [r["message"]["seq"] for r in poses] == list(range(50))
    assert (
        poses[0]["message"]["image"] == "<uint8 4x8x3>" and poses[0]["message"]["depth_mm"] == "<uint16 2x3>"
    )
    assert poses[0]["message"]["pose"] == {"x": 0.0, "y": 1.0, "heading": 0.5}
    assert all(abs(r["t"] - time.time()) < 60 and r["bytes"] > 0 for r in rows)
    (junk,) = [r for r in rows if r["key"] == JUNK_KEY]
    assert junk["message"] is None and junk["bytes"] == len(GARBAGE)


def test_duration_stops_by_itself_and_ctrl_c_cleanly(router, procs):
    t0 = time.monotonic()
    tap = start_tap(procs, router, "--duration", "1")
    assert tap.wait(timeout=10) == 0, tap.stderr
    assert 1.0 <= time.monotonic() - t0 < 8
    assert "tap: 0 messages" in tap.stderr and "duration reached" in tap.stderr
    tap = start_tap(procs, router)
    tap.p.send_signal(signal.SIGINT)
    assert tap.wait(timeout=10) == 0, tap.stderr
    assert "interrupted" in tap.stderr and "Traceback" not in tap.stderr


def test_hz_and_bw_report_the_publishers_rate(router, procs):
    as_json = start_tap(procs, router, "--hz", "--bw", "--format", "json", "--count", "120")
    as_text = start_tap(procs, router, "--hz", "--bw", "--window", "50", "--count", "120")
    publish(procs, router, n=150, hz=100)
    assert as_json.wait() == 0, as_json.stderr
    assert as_text.wait() == 0, as_text.stderr
    reports = [json.loads(line) for line in as_json.out]
    final = reports[-1]
    assert final["final"] and final["messages"] == 120
    assert 30 <= final["hz"]["rate"] <= 300, final
    assert final["hz"]["min"] <= final["hz"]["mean"] <= final["hz"]["max"]
    assert final["bw"]["bytes_per_s"] > 0 and final["bw"]["mean"] > 100, final
    assert any(not r["final"] for r in reports)  # at least one per-second report before the end
    hz_lines = [line for line in as_text.out if line.startswith("hz ")]
    bw_lines = [line for line in as_text.out if line.startswith("bw ")]
    assert hz_lines and bw_lines and "window 50" in hz_lines[-1] and "final" in hz_lines[-1]
    assert 30 <= float(hz_lines[-1].split()[1]) <= 300
    assert not any(POSE_KEY in line for line in as_text.out)  # rates instead of messages


def test_record_then_replay_is_lossless(router, procs, tmp_path):
    first = tmp_path / "first.mcap"
    tap = start_tap(procs, router, "--record", str(first), "--count", "51")
    publish(procs, router)
    assert tap.wait() == 0, tap.stderr
    assert tap.out == []  # recording is quiet unless --echo
    assert "recorded 51 messages on 2 keys" in tap.stderr

    with open(first, "rb") as f:
        summary = make_reader(f).get_summary()
    counts = summary.statistics.channel_message_counts
    roles = {ch.topic: ch.metadata.get("tsnav.role") for ch in summary.channels.values()}
    views = {ch.topic: ch for ch in summary.channels.values() if ch.message_encoding == "json"}
    assert set(views) == {POSE_KEY, JUNK_KEY, POSE_KEY + "/pose"}  # the messages carry a pose
    assert roles[POSE_KEY] == roles[JUNK_KEY] == "view" and roles[POSE_KEY + "/pose"] == "pose"
    for ch in views.values():
        assert summary.schemas[ch.schema_id].encoding == "jsonschema"
    assert summary.schemas[views[POSE_KEY + "/pose"].schema_id].name == "foxglove.PoseInFrame"
    assert counts[views[POSE_KEY].id] == 50 and counts[views[JUNK_KEY].id] == 1
    assert counts[views[POSE_KEY + "/pose"].id] == 50
    recorded = raw_messages(first)
    assert len(recorded[POSE_KEY]) == 50 and recorded[JUNK_KEY] == [GARBAGE]

    second, third = tmp_path / "second.mcap", tmp_path / "third.mcap"
    plain = start_tap(procs, router, "--record", str(second), "--count", "51")
    prefixed = start_tap(procs, router, "--record", str(third), "--count", "51", key="replay/**")
    out = tsnav("replay", str(first), "--rate", "0", "--connect", router)
    assert out.returncode == 0, out.stderr
    assert "sent 51 messages" in out.stdout
    assert plain.wait() == 0, plain.stderr
    assert raw_messages(second) == recorded  # same keys, byte-identical payloads, same order

    t0 = time.monotonic()  # at rate 1 the recorded ~0.5 s of timing is kept
    out = tsnav("replay", str(first), "--key-prefix", "replay", "--connect", router)
    assert out.returncode == 0 and "sent 51 messages" in out.stdout, out.stderr
    assert prefixed.wait() == 0, prefixed.stderr
    assert time.monotonic() - t0 > 0.45
    assert raw_messages(third) == {f"replay/{k}": v for k, v in recorded.items()}


def test_a_tap_given_a_router_taps_through_it_in_client_mode(procs, router):
    tap = start_tap(procs, router)  # --connect: client mode, so data from other hosts comes through it
    assert any(f"(client mode, {router})" in line for line in tap.err), tap.err
    peer = start_tap(procs, router, "--set", "bus.mode=peer")  # unless the operator says otherwise
    assert any(f"(peer mode, {router})" in line for line in peer.err), peer.err

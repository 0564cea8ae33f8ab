"""Operator's taps on the Zenoh bus: echo, rate (hz), bandwidth (bw), record to MCAP, replay.

`tsnav tap` and `tsnav replay` (tsnav/cli/tap.py) are thin commands over this module.

Threads: a Zenoh subscriber callback (`Tap.on_sample`) runs on a Zenoh thread. It only stamps the
receive time, copies the payload, updates the meters under a lock and appends to a queue; decoding,
printing and MCAP writing happen in the caller's (main) thread in `run_tap`.

MCAP layout (`McapRecorder`), two channels per concrete key the tap receives, and up to two derived
Foxglove channels per key:

- topic `<key>`: the view, message_encoding `json`, a `jsonschema` schema inferred from the key's first
  decodable message (field types only, no `required`, so later messages may differ). The JSON is the
  decoded tsnav message; each ndarray becomes `{"dtype", "shape", "nbytes", "data_base64"}`, with
  `data_base64` present only for arrays of at most `inline_limit` bytes (64 KiB by default): inlining
  costs 4/3 of the array's size again in the file, so a 1.8 MB panorama would add 2.4 MB per message;
  larger arrays (and bytes fields such as JPEG views) carry only their size in the view. Non-finite
  floats become null (JSON has none). A payload that is not a tsnav message is viewed as
  `{"tsnav_error": "...", "bytes": n}`. Foxglove opens these channels directly (Raw Messages, Plot).
  Channel metadata `tsnav.role=view`, `tsnav.key=<key>`.
- topic `<key>/@raw`: the exact payload bytes as received (normally tsnav msgpack), message_encoding
  `msgpack`, no schema (schema id 0), channel metadata `tsnav.role=raw`, `tsnav.key=<key>`. Replay reads
  only these, so it is lossless: the same key expressions, byte-identical payloads. (`@` makes a verbatim
  Zenoh chunk, so the topic can never be confused with a key a tap matched with wildcards.) Foxglove
  lists these channels but cannot decode them; ignore them there.
- topic `<key>/image`, only for messages that carry a panorama (the sim's `sim/<w>/panorama`
  publication is the panorama map itself; an observation holds it under `panorama`), with RGB as
  `rgb` uint8 (views, H, W, 3) or `rgb_jpeg` (JPEG bytes per view): a `foxglove.CompressedImage`
  (schema encoding `jsonschema`, message_encoding `json`, Foxglove's own JSON schema), the views side
  by side as `tsnav.world.topdown.panorama_strip` lays them out (view 0, straight ahead, in the
  middle), JPEG at quality `IMAGE_QUALITY`, `data` base64, `format` "jpeg", `frame_id` "panorama".
  Foxglove's Image panel shows it. Metadata `tsnav.role=image`, `tsnav.key=<key>`.
- topic `<key>/pose`, only for messages whose `pose` is `{x, y, heading}` with finite numbers (the
  sim's `sim/<w>/pose` publications, panoramas and observations): a `foxglove.PoseInFrame` in
  `frame_id` "house": position (x, y, 0) in house-frame metres, orientation the yaw quaternion
  (0, 0, sin(heading/2), cos(heading/2)). The sim's heading is the agent's yaw in radians,
  counter-clockwise from +x seen from above, a rotation about the house's +z (up) axis
  (services/sim/world.py; the MuJoCo yaw hinge has axis 0 0 1 and forward is (cos, sin) of it), so
  the pose's +x axis, the arrow Foxglove's 3D panel draws, points where the agent looks.
  Metadata `tsnav.role=pose`, `tsnav.key=<key>`.

A derived channel is registered on its key's first message that yields one; a panorama or pose that
cannot be converted (a JPEG that does not decode, a wrong shape) gets no derived message, never an
error: its view and raw messages are still written. Derived topics are only names for viewers: a key
that itself ends in `/image` or `/pose` may share a topic with one, and replay, which goes by
`tsnav.role=raw`, is unaffected.

Every channel gets a key's message with the same log time: the receive time in ns since the Unix
epoch (publish time is the same: Zenoh samples carry no publish time unless timestamping is enabled),
and the derived messages' `timestamp` is that time too. Sequence numbers count per channel from 0. The
file metadata record `tsnav` holds the tap's key expression and tsnav version. DELETE samples are shown
by the echo but not recorded.
"""

from __future__ import annotations

import base64
import contextlib
import itertools
import json
import math
import queue
import threading
import time
from collections import deque
from collections.abc import Callable, Iterator
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any, BinaryIO

import numpy as np

from tsnav import __version__
from tsnav.kernel import protocol
from tsnav.kernel.errors import UserError, zenoh_message

MCAP_MAGIC = b"\x89MCAP0\r\n"
RAW_SUFFIX = "/@raw"
IMAGE_SUFFIX = "/image"
POSE_SUFFIX = "/pose"
INLINE_LIMIT = 64 * 1024
IMAGE_QUALITY = 85  # JPEG quality of the /image channels
HOUSE_FRAME = "house"
PANORAMA_FRAME = "panorama"


# ------------------------------------------------------------------------------------------ keys
def check_keyexpr(text: str, what: str = "key expression", wildcards: bool = True) -> str:
    """`text` if it is a canonical Zenoh key expression, else a UserError that says why."""
    import zenoh

    try:
        zenoh.KeyExpr(text)
    except Exception as exc:  # zenoh raises ZError for every malformed expression
        raise UserError(f"{text!r} is not a valid Zenoh {what}: {zenoh_message(exc)}") from exc
    if not wildcards and ("*" in text or "$" in text):
        raise UserError(f"{what} {text!r} must be a plain key, without * or $* wildcards")
    return text


def open_bus(bus: Any) -> tuple[Any, str | None]:
    """A session from the bus config, and a warning when nothing is reachable yet (peer mode).

    In client mode Zenoh fails to open when no router answers: that becomes a UserError saying so.
    In peer mode the session opens anyway and waits for peers; the warning says nothing is connected.
    """
    from tsnav.kernel.bus import open_session

    where = ", ".join(bus.connect) or "(no endpoints)"
    try:
        session = open_session(bus)
    except UserError:
        raise
    except Exception as exc:
        if bus.mode == "client":
            raise UserError(f"no Zenoh router reachable at {where}: {zenoh_message(exc)}") from exc
        raise UserError(f"cannot open a Zenoh session ({bus.mode} mode): {zenoh_message(exc)}") from exc
    warning = None
    if not list(session.info.routers_zid()) and not list(session.info.peers_zid()):
        warning = (
            f"no router or peer reachable at {where} yet; waiting for one "
            "(peer mode; --set bus.mode=client fails instead)"
        )
    return session, warning


# ------------------------------------------------------------------------------------------ messages
@dataclass(frozen=True)
class TapMessage:
    """One received sample: wall-clock receive time (ns), concrete key, payload bytes, put or delete."""

    t_ns: int
    key: str
    payload: bytes
    kind: str = "put"


def describe(payload: bytes) -> tuple[dict[str, Any] | None, str | None]:
    """(decoded message, None), or (None, why) for a payload that is not a tsnav message."""
    try:
        return protocol.decode(payload), None
    except protocol.ProtocolError as exc:
        return None, str(exc)
    except Exception as exc:  # never crash a tap on someone else's bytes
        return None, f"{type(exc).__name__}: {exc}"


def _plain(value: Any, digits: int | None = None) -> Any:
    """A summarised value made JSON-safe: string keys, floats optionally shortened, odd types as repr."""
    if isinstance(value, dict):
        return {k if isinstance(k, str) else str(k): _plain(v, digits) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_plain(v, digits) for v in value]
    if isinstance(value, float):
        return float(f"{value:.{digits}g}") if digits and math.isfinite(value) else value
    if value is None or isinstance(value, str | int | bool):
        return value
    return repr(value)


def summary_of(payload: bytes) -> Any:
    """The summarised message (arrays as `<uint8 4x8x3>`), or None for a non-tsnav payload."""
    msg, _ = describe(payload)
    return None if msg is None else _plain(protocol.summarise(msg))


def format_text(msg: TapMessage) -> str:
    """`HH:MM:SS.mmm key {summary}`: one readable line per message."""
    t = msg.t_ns / 1e9
    stamp = time.strftime("%H:%M:%S", time.localtime(t)) + f".{int(t * 1000) % 1000:03d}"
    if msg.kind != "put":
        body = f"<{msg.kind}>"
    else:
        decoded, _ = describe(msg.payload)
        if decoded is None:
            body = f"<{len(msg.payload)} bytes, not a tsnav message>"
        else:
            body = json.dumps(_plain(protocol.summarise(decoded), digits=6), ensure_ascii=False)
    return f"{stamp} {msg.key} {body}"


def format_json(msg: TapMessage) -> str:
    """`{"t", "key", "bytes", "message", "kind"}`: message summarised, null when not a tsnav message."""
    message = summary_of(msg.payload) if msg.kind == "put" else None
    out = {"t": msg.t_ns / 1e9, "key": msg.key, "bytes": len(msg.payload), "message": message}
    out["kind"] = msg.kind
    return json.dumps(out, ensure_ascii=False)


# ------------------------------------------------------------------------------------------ meters
@dataclass(frozen=True)
class HzStats:
    """Message rate over a window of the last `window` messages; intervals in seconds."""

    rate: float  # messages per second: intervals / time between the window's first and last message
    mean: float
    min: float
    max: float
    std: float
    window: int  # messages in the window


@dataclass(frozen=True)
class BwStats:
    """Bandwidth over a window of the last `window` messages; sizes in bytes."""

    bytes_per_s: float  # bytes that arrived after the window's first message / its time span
    mean: float
    min: int
    max: int
    window: int


class RateMeter:
    """Receive times of the last `window` messages -> rate and interval statistics (like `ros2 topic hz`)."""

    def __init__(self, window: int = 100):
        if window < 2:
            raise ValueError("a rate window needs at least 2 messages")
        self._t: deque[float] = deque(maxlen=window)
        self.total = 0

    def add(self, t: float) -> None:
        """Counts a message received at monotonic time `t` (seconds)."""
        self._t.append(t)
        self.total += 1

    def stats(self) -> HzStats | None:
        """Rate and interval statistics over the window; None until it holds two messages."""
        if len(self._t) < 2:
            return None
        ts = list(self._t)
        gaps = [b - a for a, b in itertools.pairwise(ts)]
        mean = (ts[-1] - ts[0]) / len(gaps)
        std = math.sqrt(sum((g - mean) ** 2 for g in gaps) / len(gaps))
        rate = 1.0 / mean if mean > 0 else math.inf
        return HzStats(rate, mean, min(gaps), max(gaps), std, len(ts))


class BandwidthMeter:
    """(receive time, size) of the last `window` messages -> bytes/s and size statistics."""

    def __init__(self, window: int = 100):
        if window < 2:
            raise ValueError("a bandwidth window needs at least 2 messages")
        self._m: deque[tuple[float, int]] = deque(maxlen=window)
        self.total = 0
        self.total_bytes = 0

    def add(self, t: float, nbytes: int) -> None:
        """Counts a message of `nbytes` bytes received at monotonic time `t` (seconds)."""
        self._m.append((t, nbytes))
        self.total += 1
        self.total_bytes += nbytes

    def stats(self) -> BwStats | None:
        """Bytes/s and size statistics over the window; None until it holds two messages."""
        if len(self._m) < 2:
            return None
        span = self._m[-1][0] - self._m[0][0]
        sizes = [n for _, n in self._m]
        later = sum(sizes) - sizes[0]
        bps = later / span if span > 0 else math.inf
        return BwStats(bps, sum(sizes) / len(sizes), min(sizes), max(sizes), len(sizes))


def human_bytes(n: float) -> str:
    """A byte count in B, KiB, MiB or GiB: `512 B`, `1.50 MiB`."""
    for unit in ("B", "KiB", "MiB", "GiB"):
        if abs(n) < 1024 or unit == "GiB":
            return f"{n:.0f} {unit}" if unit == "B" else f"{n:.2f} {unit}"
        n /= 1024
    raise AssertionError("unreachable")


@dataclass(frozen=True)
class Report:
    """What --hz/--bw print each second and at the end."""

    t: float  # unix time of the report
    messages: int  # messages received so far
    new: int  # messages since the previous report
    hz: HzStats | None
    bw: BwStats | None
    final: bool = False


def format_report_text(r: Report, hz: bool, bw: bool) -> list[str]:
    """A Report as readable --hz/--bw lines, or one line saying there is nothing to measure yet."""
    tail = f"  (final, {r.messages} messages)" if r.final else ""
    if r.messages < 2:
        return [f"waiting for messages ({r.messages} so far){tail}"]
    if not r.new and not r.final:
        return ["no new messages"]
    lines = []
    if hz and r.hz:
        s = r.hz
        lines.append(
            f"hz  {s.rate:.2f} msg/s  mean {s.mean * 1e3:.2f} ms  min {s.min * 1e3:.2f} ms  "
            f"max {s.max * 1e3:.2f} ms  std {s.std * 1e3:.2f} ms  window {s.window}{tail}"
        )
    if bw and r.bw:
        s = r.bw
        lines.append(
            f"bw  {human_bytes(s.bytes_per_s)}/s  mean {human_bytes(s.mean)}  min {human_bytes(s.min)}  "
            f"max {human_bytes(s.max)}  window {s.window}{tail}"
        )
    return lines


def format_report_json(r: Report, hz: bool, bw: bool) -> list[str]:
    """A Report as one JSON line, with `hz` and `bw` only for the meters asked for."""
    out: dict[str, Any] = {"t": r.t, "messages": r.messages, "new": r.new, "final": r.final}
    if hz:
        out["hz"] = asdict(r.hz) if r.hz else None
    if bw:
        out["bw"] = asdict(r.bw) if r.bw else None
    return [json.dumps(out)]


# ------------------------------------------------------------------------------------------ the tap
class Tap:
    """A subscriber that stamps, counts and queues samples; the main thread drains the queue.

    `keep=False` (rate/bandwidth only) queues nothing, so a long `--hz` keeps no messages in memory.
    With `count`, samples after the count-th are ignored and `done` is set at the count-th.
    """

    def __init__(self, keyexpr: str, *, count: int | None = None, window: int = 100, keep: bool = True):
        self.keyexpr = keyexpr
        self.count = count
        self.rate = RateMeter(window)
        self.bw = BandwidthMeter(window)
        self.received = 0
        self.keys: set[str] = set()
        self.done = threading.Event()
        self._lock = threading.Lock()
        self._inbox: queue.SimpleQueue[TapMessage] | None = queue.SimpleQueue() if keep else None
        self._sub = None
        self._reported = 0

    # Zenoh thread ----------------------------------------------------------------------------
    def on_sample(self, sample: Any) -> None:
        """The Zenoh subscriber callback: unpacks the sample and hands it to on_payload."""
        import zenoh

        kind = "delete" if sample.kind == zenoh.SampleKind.DELETE else "put"
        self.on_payload(str(sample.key_expr), sample.payload.to_bytes(), kind)

    def on_payload(
        self, key: str, payload: bytes, kind: str = "put", t_ns: int | None = None, mono: float | None = None
    ) -> None:
        """What on_sample does once the sample is unpacked (tests call it with synthetic times)."""
        t_ns = time.time_ns() if t_ns is None else t_ns
        mono = time.monotonic() if mono is None else mono
        with self._lock:
            if self.done.is_set():
                return
            self.received += 1
            self.keys.add(key)
            self.rate.add(mono)
            self.bw.add(mono, len(payload))
            if self.count is not None and self.received >= self.count:
                self.done.set()
        if self._inbox is not None:
            self._inbox.put(TapMessage(t_ns, key, payload, kind))

    # main thread -----------------------------------------------------------------------------
    def start(self, session: Any) -> None:
        """Subscribes to the tap's key expression on `session`."""
        self._sub = session.declare_subscriber(self.keyexpr, self.on_sample)

    def stop(self) -> None:
        """Undeclares the subscriber; safe to call twice."""
        if self._sub is not None:
            self._sub.undeclare()
            self._sub = None

    def drain(self, timeout: float, limit: int = 1000) -> list[TapMessage]:
        """Queued messages, waiting up to `timeout` for the first one."""
        if self._inbox is None:
            self.done.wait(max(timeout, 0))
            return []
        out: list[TapMessage] = []
        try:
            out.append(self._inbox.get(timeout=max(timeout, 0)) if timeout > 0 else self._inbox.get_nowait())
            while len(out) < limit:
                out.append(self._inbox.get_nowait())
        except queue.Empty:
            pass
        return out

    def pending(self) -> bool:
        """True if messages are queued and not yet drained."""
        return self._inbox is not None and not self._inbox.empty()

    def report(self, final: bool = False) -> Report:
        """The meters' Report now; `new` counts the messages since the previous report."""
        with self._lock:
            hz, bw, total = self.rate.stats(), self.bw.stats(), self.received
        new, self._reported = total - self._reported, total
        return Report(time.time(), total, new, hz, bw, final)


@dataclass(frozen=True)
class TapSummary:
    messages: int  # received (and, when queued, handled)
    keys: int
    seconds: float
    reason: str  # count, duration, interrupted, closed (stdout went away)
    bytes: int


def run_tap(
    tap: Tap,
    *,
    duration: float | None = None,
    echo: Callable[[TapMessage], None] | None = None,
    recorder: McapRecorder | None = None,
    report: Callable[[Report], None] | None = None,
    report_every: float = 1.0,
    stop: threading.Event | None = None,
) -> TapSummary:
    """Runs a started tap until its count, the duration, or `stop`; the caller stops the tap after.

    `echo` and `recorder` see every queued message in the calling thread; `report` gets a Report each
    `report_every` seconds and a final one. BrokenPipeError from either (stdout went away) ends the tap
    ("closed"); recording goes on to the end of what was received.
    """
    stop = stop or threading.Event()
    start = time.monotonic()
    deadline = start + duration if duration is not None else None
    next_report = start + report_every if report else None
    reason = ""

    def handle(batch: list[TapMessage]) -> None:
        nonlocal echo, reason
        for msg in batch:
            if recorder is not None and msg.kind == "put":
                recorder.write(msg)
            if echo is not None:
                try:
                    echo(msg)
                except BrokenPipeError:
                    echo, reason = None, "closed"
                    stop.set()

    while not reason:
        now = time.monotonic()
        if stop.is_set():
            reason = reason or "interrupted"
            break
        if deadline is not None and now >= deadline:
            reason = "duration"
            break
        if next_report is not None and now >= next_report:
            try:
                report(tap.report())
            except BrokenPipeError:
                reason = "closed"
                break
            while next_report <= now:
                next_report += report_every
        if tap.done.is_set() and not tap.pending():
            reason = "count"
            break
        waits = [0.1] + [t - now for t in (deadline, next_report) if t is not None]
        handle(tap.drain(max(0.0, min(waits))))
    handle(tap.drain(0, limit=1 << 30))  # what arrived before the end is still shown and recorded
    if report is not None and reason != "closed":
        with contextlib.suppress(BrokenPipeError):
            report(tap.report(final=True))
    with tap._lock:
        return TapSummary(tap.received, len(tap.keys), time.monotonic() - start, reason, tap.bw.total_bytes)


# ------------------------------------------------------------------------------------------ MCAP
def json_view(value: Any, inline_limit: int = INLINE_LIMIT) -> Any:
    """A decoded tsnav message as JSON for viewers; see the module docstring for the array rule."""
    if isinstance(value, np.ndarray):
        out: dict[str, Any] = {"dtype": str(value.dtype), "shape": list(value.shape), "nbytes": value.nbytes}
        if value.nbytes <= inline_limit:
            out["data_base64"] = base64.b64encode(np.ascontiguousarray(value).tobytes()).decode()
        return out
    if isinstance(value, bytes | bytearray | memoryview):
        data = bytes(value)
        if len(data) <= inline_limit:
            return base64.b64encode(data).decode()
        return f"<{len(data)} bytes, in the {RAW_SUFFIX[1:]} channel>"
    if isinstance(value, dict):
        return {k if isinstance(k, str) else str(k): json_view(v, inline_limit) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [json_view(v, inline_limit) for v in value]
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, np.generic):
        return json_view(value.item(), inline_limit)
    if value is None or isinstance(value, str | int | bool):
        return value
    return repr(value)


_ARRAY_SCHEMA = {
    "type": "object",
    "title": "ndarray",
    "properties": {
        "dtype": {"type": "string"},
        "shape": {"type": "array", "items": {"type": "integer"}},
        "nbytes": {"type": "integer"},
        "data_base64": {"type": "string", "contentEncoding": "base64"},
    },
}


def json_schema(decoded: Any) -> dict[str, Any]:
    """A JSON schema for json_view(decoded): field types only (null fields left untyped)."""
    if isinstance(decoded, np.ndarray):
        return dict(_ARRAY_SCHEMA)
    if isinstance(decoded, bytes | bytearray | memoryview):
        return {"type": "string", "contentEncoding": "base64"}
    if isinstance(decoded, dict):
        props = {str(k): json_schema(v) for k, v in decoded.items() if v is not None}
        return {"type": "object", "properties": props}
    if isinstance(decoded, list | tuple):
        return {"type": "array", "items": json_schema(decoded[0]) if decoded else {}}
    if isinstance(decoded, bool):
        return {"type": "boolean"}
    if isinstance(decoded, int | float | np.number):
        return {"type": "number"}
    if isinstance(decoded, str):
        return {"type": "string"}
    return {}


_TIME_SCHEMA = {
    "type": "object",
    "title": "time",
    "properties": {
        "sec": {"type": "integer", "minimum": 0},
        "nsec": {"type": "integer", "minimum": 0, "maximum": 999999999},
    },
}

# Foxglove's JSON schemas (foxglove-sdk schemas/jsonschema/CompressedImage.json and PoseInFrame.json),
# without their descriptions and PoseInFrame's optional message_id / lineage fields.
COMPRESSED_IMAGE_SCHEMA: dict[str, Any] = {
    "title": "foxglove.CompressedImage",
    "description": "A compressed image",
    "type": "object",
    "properties": {
        "timestamp": {**_TIME_SCHEMA, "description": "Timestamp of image"},
        "frame_id": {"type": "string"},
        "data": {"type": "string", "contentEncoding": "base64"},
        "format": {"type": "string"},
    },
}

POSE_IN_FRAME_SCHEMA: dict[str, Any] = {
    "title": "foxglove.PoseInFrame",
    "description": "A timestamped pose for an object or reference frame in 3D space",
    "type": "object",
    "properties": {
        "timestamp": {**_TIME_SCHEMA, "description": "Timestamp of pose"},
        "frame_id": {"type": "string"},
        "pose": {
            "title": "foxglove.Pose",
            "type": "object",
            "properties": {
                "position": {
                    "title": "foxglove.Vector3",
                    "type": "object",
                    "properties": {k: {"type": "number"} for k in "xyz"},
                    "required": ["x", "y", "z"],
                },
                "orientation": {
                    "title": "foxglove.Quaternion",
                    "type": "object",
                    "properties": {k: {"type": "number"} for k in "xyzw"},
                    "required": ["x", "y", "z", "w"],
                },
            },
            "required": ["position", "orientation"],
        },
    },
    "required": ["timestamp", "frame_id", "pose"],
}


def foxglove_time(t_ns: int) -> dict[str, int]:
    """A time in ns since the Unix epoch as Foxglove's {sec, nsec}."""
    sec, nsec = divmod(int(t_ns), 1_000_000_000)
    return {"sec": sec, "nsec": nsec}


def yaw_quaternion(heading: float) -> dict[str, float]:
    """The unit quaternion {x, y, z, w} of a rotation by `heading` radians about +z (anticlockwise
    seen from above, the sim's heading convention): (0, 0, sin(h/2), cos(h/2))."""
    return {"x": 0.0, "y": 0.0, "z": math.sin(heading / 2), "w": math.cos(heading / 2)}


def panorama_rgb(decoded: Any) -> np.ndarray | None:
    """The RGB views (views, H, W, 3) uint8 of a message that carries a panorama, else None.

    The panorama is the message itself (the sim's panorama publication) or its `panorama` map (an
    observation); RGB as `rgb` or as `rgb_jpeg` (tsnav.world.topdown.panorama_rgb). Raises
    ValueError for JPEG views that do not decode.
    """
    from tsnav.world.topdown import panorama_rgb as views_of

    if not isinstance(decoded, dict):
        return None
    pano = decoded.get("panorama")
    if not isinstance(pano, dict):
        pano = decoded
    if isinstance(pano.get("rgb"), np.ndarray) or isinstance(pano.get("rgb_jpeg"), list):
        try:
            return views_of(pano)
        except ValueError:
            if "rgb" in pano:  # an array of another shape is no panorama; an undecodable JPEG is an error
                return None
            raise
    return None


def pose_of(decoded: Any) -> tuple[float, float, float] | None:
    """(x, y, heading) of a message whose `pose` is {x, y, heading} with finite numbers, else None."""
    pose = decoded.get("pose") if isinstance(decoded, dict) else None
    if not isinstance(pose, dict):
        return None
    values = [pose.get(k) for k in ("x", "y", "heading")]
    if not all(isinstance(v, int | float | np.number) and not isinstance(v, bool) for v in values):
        return None
    x, y, heading = (float(v) for v in values)
    if not all(math.isfinite(v) for v in (x, y, heading)):
        return None
    return x, y, heading


class McapRecorder:
    """Writes tap messages to an MCAP file: a JSON view channel and a raw channel per key, plus
    Foxglove image and pose channels for keys whose messages carry a panorama or a pose."""

    def __init__(
        self,
        path: str | Path,
        keyexpr: str = "",
        inline_limit: int = INLINE_LIMIT,
        chunk_size: int = 1 << 20,
        image_quality: int = IMAGE_QUALITY,
    ):
        from mcap.writer import Writer

        self.path = Path(path)
        self.inline_limit = inline_limit
        self.image_quality = image_quality
        try:
            self._file: BinaryIO = open(self.path, "wb")  # noqa: SIM115 - closed in close()
        except OSError as exc:
            raise UserError(f"cannot write {self.path}: {exc.strerror or exc}") from exc
        self._writer = Writer(self._file, chunk_size=chunk_size)
        self._writer.start(profile="", library=f"tsnav {__version__}")
        self._writer.add_metadata("tsnav", {"keyexpr": keyexpr, "version": __version__})
        self._channels: dict[str, tuple[int, int]] = {}  # key -> (view channel, raw channel)
        self._derived: dict[tuple[str, str], int] = {}  # (key, role) -> image or pose channel
        self._schemas: dict[str, int] = {}  # Foxglove schema name -> schema id
        self._seq: dict[int, int] = {}
        self.messages = 0
        self.images = 0  # /image messages written
        self.poses = 0  # /pose messages written
        self.closed = False

    def _channels_for(self, key: str, decoded: dict[str, Any] | None) -> tuple[int, int]:
        if key not in self._channels:
            schema = {"title": key, **json_schema(decoded if decoded is not None else {})}
            schema_id = self._writer.register_schema(
                name=key, encoding="jsonschema", data=json.dumps(schema).encode()
            )
            view = self._writer.register_channel(
                topic=key,
                message_encoding="json",
                schema_id=schema_id,
                metadata={"tsnav.role": "view", "tsnav.key": key},
            )
            raw = self._writer.register_channel(
                topic=key + RAW_SUFFIX,
                message_encoding="msgpack",
                schema_id=0,
                metadata={"tsnav.role": "raw", "tsnav.key": key},
            )
            self._channels[key] = (view, raw)
        return self._channels[key]

    def _derived_channel(self, key: str, role: str) -> int:
        if (key, role) not in self._derived:
            schema = COMPRESSED_IMAGE_SCHEMA if role == "image" else POSE_IN_FRAME_SCHEMA
            name = schema["title"]
            if name not in self._schemas:
                self._schemas[name] = self._writer.register_schema(
                    name=name, encoding="jsonschema", data=json.dumps(schema).encode()
                )
            suffix = IMAGE_SUFFIX if role == "image" else POSE_SUFFIX
            self._derived[(key, role)] = self._writer.register_channel(
                topic=key + suffix,
                message_encoding="json",
                schema_id=self._schemas[name],
                metadata={"tsnav.role": role, "tsnav.key": key},
            )
        return self._derived[(key, role)]

    def _add(self, channel: int, t_ns: int, data: bytes) -> None:
        seq = self._seq.get(channel, 0)
        self._seq[channel] = seq + 1
        self._writer.add_message(channel, log_time=t_ns, data=data, publish_time=t_ns, sequence=seq)

    def _write_derived(self, msg: TapMessage, decoded: dict[str, Any]) -> None:
        stamp = foxglove_time(msg.t_ns)
        try:
            from tsnav.world.topdown import views_strip_jpeg

            rgb = panorama_rgb(decoded)  # the views at their own size
            jpeg = views_strip_jpeg(rgb, None, self.image_quality) if rgb is not None else None
        except Exception:  # someone else's odd panorama: no image, the view and raw still hold it
            jpeg = None
        if jpeg is not None:
            image = {
                "timestamp": stamp,
                "frame_id": PANORAMA_FRAME,
                "data": base64.b64encode(jpeg).decode(),
                "format": "jpeg",
            }
            self._add(self._derived_channel(msg.key, "image"), msg.t_ns, json.dumps(image).encode())
            self.images += 1
        pose = pose_of(decoded)
        if pose is not None:
            x, y, heading = pose
            out = {
                "timestamp": stamp,
                "frame_id": HOUSE_FRAME,
                "pose": {"position": {"x": x, "y": y, "z": 0.0}, "orientation": yaw_quaternion(heading)},
            }
            self._add(self._derived_channel(msg.key, "pose"), msg.t_ns, json.dumps(out).encode())
            self.poses += 1

    def write(self, msg: TapMessage) -> None:
        """Writes one message to its key's view and raw channels (registering them on its key's first),
        and to its image and pose channels when it carries a panorama or a pose."""
        decoded, why = describe(msg.payload)
        view_id, raw_id = self._channels_for(msg.key, decoded)
        if decoded is None:
            view: Any = {"tsnav_error": why, "bytes": len(msg.payload)}
        else:
            view = json_view(decoded, self.inline_limit)
        data = json.dumps(view, ensure_ascii=False, allow_nan=False).encode()
        self._add(view_id, msg.t_ns, data)
        self._add(raw_id, msg.t_ns, msg.payload)
        if decoded is not None:
            self._write_derived(msg, decoded)
        self.messages += 1

    @property
    def keys(self) -> int:
        """How many keys the recording has channels for."""
        return len(self._channels)

    def close(self) -> None:
        """Finishes the MCAP file (its summary and footer) and closes it; safe to call twice."""
        if not self.closed:
            self.closed = True
            try:
                self._writer.finish()
            finally:
                self._file.close()

    def __enter__(self) -> McapRecorder:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


# ------------------------------------------------------------------------------------------ replay
@dataclass
class Recording:
    """The raw channels of a tap recording: what replay publishes."""

    path: Path
    keys: dict[int, str]  # raw channel id -> original key
    messages: int  # raw messages
    start_ns: int | None
    end_ns: int | None
    complete: bool = True  # False: the file was not closed cleanly and was read up to its cut


def _raw_key(channel: Any) -> str | None:
    meta = channel.metadata or {}
    if meta.get("tsnav.role") == "raw":
        return meta.get("tsnav.key") or channel.topic.removesuffix(RAW_SUFFIX)
    if channel.message_encoding == "msgpack" and not meta.get("tsnav.role"):
        return channel.topic.removesuffix(RAW_SUFFIX)
    return None


def _linear(f: BinaryIO) -> Iterator[tuple[Any, Any]]:
    """(channel, message) in file order, up to where an unclosed file was cut."""
    from mcap.reader import NonSeekingReader

    try:
        for _schema, channel, message in NonSeekingReader(f).iter_messages(log_time_order=False):
            yield channel, message
    except Exception:  # an unclosed recording ends mid-record: keep what was complete
        return


def open_recording(path: str | Path) -> Recording:
    """Checks the file is an MCAP tap recording with raw channels; UserError naming it otherwise."""
    from mcap.reader import make_reader

    p = Path(path)
    try:
        with open(p, "rb") as f:
            if f.read(len(MCAP_MAGIC)) != MCAP_MAGIC:
                raise UserError(f"{p} is not an MCAP file")
            f.seek(0)
            try:
                summary = make_reader(f).get_summary()
            except Exception:  # no footer: a recording that was not closed cleanly
                summary = None
            if summary is not None and summary.statistics is not None:
                keys = {cid: k for cid, ch in summary.channels.items() if (k := _raw_key(ch)) is not None}
                counts = summary.statistics.channel_message_counts
                n = sum(counts.get(cid, 0) for cid in keys)
                start, end, complete = (
                    summary.statistics.message_start_time,
                    summary.statistics.message_end_time,
                    True,
                )
            else:  # read it linearly, as far as it goes
                f.seek(0)
                keys, n, start, end, complete = {}, 0, None, None, summary is not None
                for channel, message in _linear(f):
                    key = _raw_key(channel)
                    if key is not None:
                        keys[channel.id] = key
                        n += 1
                        start = message.log_time if start is None else min(start, message.log_time)
                        end = message.log_time if end is None else max(end, message.log_time)
    except OSError as exc:
        raise UserError(f"cannot read {p}: {exc.strerror or exc}") from exc
    if not keys:
        raise UserError(
            f"{p} has no raw tsnav channels to replay (record one with `tsnav tap KEYEXPR --record {p.name}`)"
        )
    return Recording(p, keys, n, start, end, complete)


def iter_raw(rec: Recording) -> Iterator[tuple[int, str, bytes]]:
    """(log time ns, original key, payload) in log-time order (file order for an unclosed file)."""
    from mcap.reader import make_reader

    with open(rec.path, "rb") as f:
        if not rec.complete:
            for channel, message in _linear(f):
                if channel.id in rec.keys:
                    yield message.log_time, rec.keys[channel.id], message.data
            return
        try:
            for _schema, channel, message in make_reader(f).iter_messages(log_time_order=True):
                if channel.id in rec.keys:
                    yield message.log_time, rec.keys[channel.id], message.data
        except (OSError, UserError):
            raise
        except Exception as exc:
            raise UserError(f"{rec.path} is damaged: {exc}") from exc


def replay(
    session: Any,
    rec: Recording,
    *,
    rate: float = 1.0,
    loop: bool = False,
    key_prefix: str | None = None,
    stop: threading.Event | None = None,
    settle: float = 1.0,
) -> int:
    """Publishes the recording's raw messages with their keys (under `key_prefix`) and recorded timing.

    `rate` scales time (2.0 = twice as fast, 0 = as fast as possible); `loop` repeats until `stop` is
    set. Returns the messages sent. Publishers use congestion control BLOCK, so none are dropped.

    A session that has just opened may not yet know the subscribers it should deliver to (measured
    here in peer mode: the first put, made at once, was lost; 50 ms later all arrived). So every key's
    publisher is declared first, and replay waits up to `settle` seconds until each has a matching
    subscriber; keys nobody subscribes to only cost that wait once.
    """
    import zenoh

    stop = stop or threading.Event()
    prefix = key_prefix.strip("/") + "/" if key_prefix else ""
    pubs: dict[str, Any] = {}
    sent = 0
    try:
        for key in sorted(set(rec.keys.values())):
            pubs[key] = session.declare_publisher(
                prefix + key, congestion_control=zenoh.CongestionControl.BLOCK
            )
        end = time.monotonic() + settle
        while time.monotonic() < end and not all(p.matching_status.matching for p in pubs.values()):
            if stop.wait(0.01):
                return 0
        while not stop.is_set():
            first_ns: int | None = None
            wall0 = time.monotonic()
            for t_ns, key, data in iter_raw(rec):
                if first_ns is None:
                    first_ns = t_ns
                if rate > 0:
                    delay = wall0 + (t_ns - first_ns) / 1e9 / rate - time.monotonic()
                    if delay > 0 and stop.wait(delay):
                        break
                if stop.is_set():
                    break
                pubs[key].put(data)
                sent += 1
            if not loop or not rec.messages:
                break
    finally:
        for pub in pubs.values():
            pub.undeclare()
    return sent

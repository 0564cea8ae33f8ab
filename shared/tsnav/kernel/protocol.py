"""The wire contract: key expressions, payload encoding, request/reply envelopes, errors, liveliness.

docs/PROTOCOL.md is the human-readable form of this module; keep the two in step. A payload is a frame:
a 4-byte little-endian length N, a msgpack map of N bytes carrying `v` (the schema version), then the
raw bytes of any NumPy arrays, which the map references as `{"__nd__": 1, "dtype", "shape", "at", "n"}`
(offset and size within that tail). Arrays are written once and decoded as read-only views of the
payload (no copy): msgpack's own bin type would copy every array on both sides. RGB may travel as JPEG
per view for thin links; depth travels as uint16 millimetres. An array may also travel compressed
(`Packed`, zstd, lossless): its reference then adds `"codec": "zstd"` and `"raw"` (its size unpacked),
and `n` is the packed size; it decodes to the same array.
"""

from __future__ import annotations

import functools
import math
import re
import uuid
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

import msgpack
import numpy as np

SCHEMA_VERSION = 1
ROOT = "tsnav"
LIVE_ROOT = f"{ROOT}/@live"
_CHUNK = re.compile(r"^[A-Za-z0-9_.\-:=+]+$")


class ProtocolError(Exception):
    """A message that cannot be served; becomes a structured error reply."""

    def __init__(self, code: str, message: str):
        super().__init__(f"{code}: {message}")
        self.code = code
        self.message = message


# planner/now's `choice` for "the sub-goal is done where the agent stands": no move (every index walks)
HERE = -1
MAX_MOVE_M = 10.0  # the longest move_to a sim carries out in one request


# error codes (docs/PROTOCOL.md lists them with their meaning)
MALFORMED = "malformed"  # not msgpack, not a map, or a field missing or of the wrong type
VERSION = "version_mismatch"  # a schema version this service does not speak
BAD_REQUEST = "bad_request"  # well-formed but unacceptable: an unknown action, a pose in a wall
NO_EPISODE = "no_episode"  # act/observe before reset
INTERNAL = "internal"  # the service failed; it keeps serving
BUSY = "busy"  # every worker is busy and the inbox is full: ask again after a short wait
NO_FRAME = "no_frame"  # a panorama frame the sim no longer holds, or a sim that did not give it

# a stateless service's handler must answer this long before its client's `deadline_s` runs out, so
# that a late answer (a model's fallback) still reaches the client
REPLY_MARGIN_S = 2.0


# ------------------------------------------------------------------------------------------ keys
def _chunk(value: str | int, what: str) -> str:
    text = str(value)
    if not _CHUNK.match(text):
        raise ValueError(f"{what} {text!r} may use only letters, digits and _ . - : = +")
    return text


def sim_key(ns: str, worker: int | str, op: str) -> str:
    """`tsnav/<ns>/sim/<worker>/<op>`: reset, act, observe (queryables); pose, panorama (publications)."""
    return f"{ROOT}/{_chunk(ns, 'namespace')}/sim/{_chunk(worker, 'worker')}/{_chunk(op, 'operation')}"


def every_worker(ns: str, op: str) -> str:
    """`tsnav/<ns>/sim/*/<op>`: the same operation of every sim worker, on every host (`info`)."""
    return f"{ROOT}/{_chunk(ns, 'namespace')}/sim/*/{_chunk(op, 'operation')}"


def service_key(ns: str, service: str, op: str) -> str:
    """`tsnav/<ns>/<service>/<op>`, e.g. perception/candidates, planner/forward, judge/backward."""
    return f"{ROOT}/{_chunk(ns, 'namespace')}/{_chunk(service, 'service')}/{_chunk(op, 'operation')}"


def instance_key(key: str, instance: str) -> str:
    """`<key>/<instance>`: the same request to one instance of a stateless service only (each serves
    both), so that instances share requests instead of each serving every one."""
    return f"{key}/{_chunk(instance, 'instance')}"


def events_key(ns: str, episode_id: str) -> str:
    """`tsnav/<ns>/episode/<episode_id>/events`: where an episode's events are published."""
    return f"{ROOT}/{_chunk(ns, 'namespace')}/episode/{_chunk(episode_id, 'episode id')}/events"


def eval_key(ns: str) -> str:
    """`tsnav/<ns>/eval/progress`: an evaluation's running figures after each episode it writes."""
    return f"{ROOT}/{_chunk(ns, 'namespace')}/eval/progress"


@dataclass(frozen=True)
class LiveInfo:
    """What a liveliness token says about a running service instance."""

    namespace: str
    service: str
    instance: str
    host: str
    pid: int
    version: str
    since: int  # unix seconds when the instance started

    @property
    def key(self) -> str:
        """The token's key: `tsnav/@live/<ns>/<service>/<instance>/<host>/<pid>/<version>/<since>`."""
        return (
            f"{LIVE_ROOT}/{_chunk(self.namespace, 'namespace')}/{_chunk(self.service, 'service')}/"
            f"{_chunk(self.instance, 'instance')}/{_chunk(self.host, 'host')}/{self.pid}/"
            f"{_chunk(self.version, 'version')}/{self.since}"
        )

    @classmethod
    def parse(cls, key: str) -> LiveInfo:
        """The LiveInfo a liveliness key spells; ValueError for a key that is not one."""
        parts = str(key).split("/")
        if len(parts) != 9 or "/".join(parts[:2]) != LIVE_ROOT:
            raise ValueError(
                f"{key!r} is not a tsnav liveliness key ({LIVE_ROOT}/ns/service/instance/host/pid/version/since)"
            )
        ns, service, instance, host, pid, version, since = parts[2:]
        return cls(ns, service, instance, host, int(pid), version, int(since))


def live_selector(ns: str = "*") -> str:
    """Every token of a namespace (`*` for all namespaces)."""
    return f"{LIVE_ROOT}/{ns}/**"


# ------------------------------------------------------------------------------------------ encoding
HEADER = 4  # bytes of the frame's map length
ZSTD_LEVEL = 1  # rendered depth packs 40x at level 1 in 2 ms; higher levels gain a few percent


class Packed:
    """An array that travels zstd-compressed (lossless): packed when first encoded into a frame, and
    once however often. A reply whose arrays stay in shared memory (tsnav.kernel.shm) carries the
    array itself, so a client on the sim's host never waits for a packing it would only undo."""

    def __init__(self, array: np.ndarray):
        self.array = np.ascontiguousarray(array)

    @functools.cached_property
    def data(self) -> bytes:
        """The packed bytes (the array must not change before this is first read)."""
        import zstandard

        return zstandard.ZstdCompressor(level=ZSTD_LEVEL).compress(memoryview(self.array).cast("B"))

    @property
    def nbytes(self) -> int:
        """The bytes it takes on the wire."""
        return len(self.data)


def array_ref(arr: np.ndarray, at: int, n: int | None = None) -> dict[str, Any]:
    """The map's reference to an array whose bytes lie at `at` in the tail (`n` of them: its own
    size unless packed). Only arrays of plain numbers travel (a decoder refuses any other dtype)."""
    if arr.dtype.kind not in "biufc":  # a structured dtype is kind "V"
        raise TypeError(f"cannot encode an array of {arr.dtype}: only bool, integer, float or complex")
    return {
        "__nd__": 1,
        "dtype": arr.dtype.str,
        "shape": list(arr.shape),
        "at": at,
        "n": arr.nbytes if n is None else n,
    }


def encode(message: Mapping[str, Any]) -> bytes | FrameBuffer:
    """A message map to a frame, with the schema version added.

    A message whose arrays are exactly the arrays of one FrameBuffer is encoded in that buffer and
    the buffer itself is returned (valid until its next encode); any other is a fresh `bytes`."""
    full = {"v": SCHEMA_VERSION, **message}
    blobs: list[memoryview] = []
    offset = 0
    owner: FrameBuffer | None = None

    def default(obj: Any) -> Any:
        nonlocal offset, owner
        if isinstance(obj, np.ndarray):
            if not blobs and owner is None and (owner := _owner(obj)) is not None:
                raise _InPlace  # the first array lies in a FrameBuffer: try to encode the frame there
            arr = obj if obj.flags.c_contiguous else np.ascontiguousarray(obj)
            ref = array_ref(arr, offset)
            blobs.append(memoryview(arr).cast("B") if arr.size else memoryview(b""))  # cast refuses 0-size
            offset += arr.nbytes
            return ref
        if isinstance(obj, Packed):
            ref = {**array_ref(obj.array, offset, len(obj.data)), "codec": "zstd", "raw": obj.array.nbytes}
            blobs.append(memoryview(obj.data))
            offset += len(obj.data)
            return ref
        if isinstance(obj, np.generic):
            return obj.item()
        raise TypeError(f"cannot encode {type(obj).__name__}")

    try:
        head = msgpack.packb(full, default=default, use_bin_type=True)
    except _InPlace:
        framed = owner.encode_in_place(full)
        if framed is not None:
            return framed
        head = msgpack.packb(full, default=default, use_bin_type=True)  # owner is set: no second try
    return b"".join([len(head).to_bytes(HEADER, "little"), head, *blobs])


class _InPlace(Exception):
    """Raised inside msgpack's packing to leave it for FrameBuffer.encode_in_place."""


HEAD_ROOM = 8 << 10  # what a FrameBuffer keeps before its arrays for the length and map (a panorama: ~1 kB)
ALIGN = 64  # a FrameBuffer's arrays start at multiples of this


class FrameBuffer(bytearray):
    """A frame's memory, laid out before its arrays are filled in (the sim renders into them); made by
    `FrameBuffer.arrays`, which hands out the arrays.

    A message whose arrays are exactly those arrays is encoded where it lies: its map is written into
    the head room, the array references point at the arrays' places, and this one buffer goes to Zenoh,
    which copies it once. A fresh frame costs one more pass over every array first, and zenoh-python
    takes neither a list of buffers nor foreign memory, so this is how a reply skips that pass. The
    unused head room travels as a gap before the arrays, which the frame format allows.

    Encoding rewrites the head in place: the bytes `encode` returns are valid until the next encode of
    a message from the same buffer, so encode from one thread and hand the result on at once.
    """

    def __init__(self, size: int, head_room: int, places: set[tuple[int, int]]):
        super().__init__(size)
        self.head_room = head_room
        self._head = 0
        self._places = places  # (offset, size) of every array, all of which a message must carry
        self._address = np.frombuffer(self, np.uint8).ctypes.data

    @classmethod
    def arrays(
        cls, layout: Mapping[str, tuple[tuple[int, ...], Any]], head_room: int = HEAD_ROOM
    ) -> dict[str, np.ndarray]:
        """A new buffer's arrays, by name (`layout`: each one's shape and dtype, in the order they lie).
        The buffer lives as long as they do: it holds no reference to them, so that it is freed, and
        its memory reused, as soon as the last frame that carries them is dropped."""
        places, end = lay_out(layout, head_room)
        held = {(at, n) for at, n, _, _ in places.values() if n}  # an empty array has no place
        return views(np.frombuffer(cls(end, head_room, held), np.uint8), places)

    def encode_in_place(self, full: Mapping[str, Any]) -> FrameBuffer | None:
        """`full` (with its version) encoded in this buffer, or None when it cannot be: an array that is
        not one of ours, one of ours left out (the frame would carry its bytes for nothing), or a map
        too large for the head room."""
        n, seen = self._head, set()  # the last map's length: the next one's is most often the same

        def default(obj: Any) -> Any:
            if isinstance(obj, np.ndarray):
                if not obj.size:  # no bytes: its reference may point anywhere
                    return array_ref(obj, 0)
                at = obj.ctypes.data - self._address
                if (
                    (at, obj.nbytes) not in self._places
                    or _owner(obj) is not self
                    or not obj.flags.c_contiguous
                ):
                    raise _InPlace  # part of one of ours, or another array
                seen.add(at)
                return array_ref(obj, at - HEADER - n)
            if isinstance(obj, np.generic):
                return obj.item()
            raise _InPlace  # a Packed array (new bytes) or something encode will refuse

        try:
            # the references' offsets count from the map's end, so the map's length settles them: one
            # packing when the guess is right, two when not, unless an offset's msgpack width changes
            for _ in range(4):
                head = msgpack.packb(full, default=default, use_bin_type=True)
                if len(head) == n:
                    break
                n = len(head)
            else:
                return None
        except _InPlace:
            return None
        if len(seen) != len(self._places) or HEADER + n > self.head_room:
            return None
        if n < self._head:  # what is left of a longer map before: the gap carries zeros
            self[HEADER + n : HEADER + self._head] = bytes(self._head - n)
        self._head = n
        self[:HEADER] = n.to_bytes(HEADER, "little")
        self[HEADER : HEADER + n] = head
        return self


Places = dict[str, tuple[int, int, tuple[int, ...], np.dtype]]  # name -> (offset, bytes, shape, dtype)


def lay_out(layout: Mapping[str, tuple[tuple[int, ...], Any]], start: int = 0) -> tuple[Places, int]:
    """Where each array of `layout` (name -> shape and dtype, in order) lies from `start`, each at a
    multiple of ALIGN, and where the last one ends."""
    places, at = {}, start
    for name, (shape, dtype) in layout.items():
        dt = np.dtype(dtype)
        n = math.prod(shape) * dt.itemsize
        places[name] = (at, n, tuple(shape), dt)
        at += -(-n // ALIGN) * ALIGN
    return places, at


def views(whole: np.ndarray, places: Places, base: int = 0) -> dict[str, np.ndarray]:
    """The arrays laid out at `places` in the bytes `whole`, from `base`."""
    return {
        name: whole[base + at : base + at + n].view(dt).reshape(shape)
        for name, (at, n, shape, dt) in places.items()
    }


def reply_message(request_id: str | None, fields: Mapping[str, Any]) -> dict[str, Any]:
    """A success reply's map, before it is encoded (see reply)."""
    return {"id": request_id, "ok": True, **fields}


def _owner(obj: Any) -> FrameBuffer | None:
    """The FrameBuffer an array is a view of, if any."""
    base = obj.base if isinstance(obj, np.ndarray) else None
    while isinstance(base, np.ndarray):
        base = base.base
    if isinstance(base, memoryview):
        base = base.obj
    return base if isinstance(base, FrameBuffer) else None


def unpacked(value: Any) -> Any:
    """A message with every Packed array replaced by the array itself: what a core's reply becomes
    when it is handed over in-process instead of sent."""
    if isinstance(value, Packed):
        return value.array
    if isinstance(value, dict):
        return {k: unpacked(v) for k, v in value.items()}
    if isinstance(value, list):
        return [unpacked(v) for v in value]
    return value


MAX_FRAME_BYTES = 256 << 20  # a raw panorama is about 4 MB; nothing tsnav sends comes near this
MAX_HEAD_BYTES = 16 << 20  # the msgpack map without its arrays: a house is about 20 kB


def _split(payload: bytes | bytearray | memoryview) -> tuple[Any, memoryview]:
    view = memoryview(payload).cast("B")
    if len(view) < HEADER:
        raise ProtocolError(MALFORMED, f"payload of {len(view)} bytes is too short to be a tsnav frame")
    if len(view) > MAX_FRAME_BYTES:
        raise ProtocolError(MALFORMED, f"payload of {len(view)} bytes; at most {MAX_FRAME_BYTES >> 20} MiB")
    n = int.from_bytes(view[:HEADER], "little")
    if n > MAX_HEAD_BYTES:
        raise ProtocolError(MALFORMED, f"frame map of {n} bytes; at most {MAX_HEAD_BYTES >> 20} MiB")
    if n > len(view) - HEADER:
        raise ProtocolError(
            MALFORMED, f"frame says its map has {n} bytes but the payload has {len(view) - HEADER}"
        )
    try:
        msg = msgpack.unpackb(view[HEADER : HEADER + n], raw=False, strict_map_key=False)
    except Exception as exc:  # msgpack raises several unrelated types for garbage
        raise ProtocolError(MALFORMED, f"payload is not a tsnav frame: {exc}") from exc
    return msg, view[HEADER + n :]


MAX_NESTING = 32  # no tsnav message nests deeper than a few levels; a deeper one is hostile


def _arrays(msg: dict, tail: memoryview) -> dict:
    """The map with its array references replaced by arrays (views on the frame's tail), in place,
    refused when it nests deeper than MAX_NESTING. Level by level, containers only: a panorama's map
    of a few hundred values is decoded on every step, and a call per value cost twice as much."""
    level: list = [msg]
    for _ in range(MAX_NESTING + 1):
        below = []
        for container in level:
            for k, v in container.items() if type(container) is dict else enumerate(container):
                kind = type(v)
                if kind is dict:
                    if v.get("__nd__") == 1:
                        container[k] = _array(v, tail)
                    else:
                        below.append(v)
                elif kind is list:
                    below.append(v)
        if not below:
            return msg
        level = below
    raise ProtocolError(MALFORMED, f"payload nests deeper than {MAX_NESTING} levels")


# an array's dtype: a scalar of bool, integer, float or complex, its byte order first (`arr.dtype.str`);
# numpy parses richer strings itself ("i4,i4" through ast.literal_eval, objects), so none reach it
_DTYPE = re.compile(r"^[<>|=]?[biufc][1-9][0-9]?$")


def _array(ref: dict, tail: memoryview) -> np.ndarray:
    """The array a reference names: a view on the frame's tail, or its packed bytes unpacked."""
    try:
        if not (isinstance(ref["dtype"], str) and _DTYPE.match(ref["dtype"])):
            raise ValueError(
                f"dtype {str(ref['dtype'])[:40]!r} is not a bool, integer, float or complex type"
            )
        dtype = np.dtype(ref["dtype"])
        at, n = _count(ref["at"], "at"), _count(ref["n"], "n")
        if at + n > len(tail):
            raise ValueError(f"bytes {at}..{at + n} lie outside the frame's {len(tail)}")
        if not isinstance(ref["shape"], list):
            raise ValueError("shape must be a list")
        shape = [_count(s, "a shape's length") for s in ref["shape"]]
        data = tail[at : at + n] if "codec" not in ref else _unpack(ref, tail[at : at + n])
        return np.frombuffer(data, dtype=dtype).reshape(shape)
    except (KeyError, TypeError, ValueError) as exc:
        raise ProtocolError(MALFORMED, f"bad array: {exc}") from exc


def _count(value: Any, what: str) -> int:
    """A reference's offset, size or length: a non-negative integer (no float, however whole; an
    infinite one would overflow)."""
    if type(value) is not int or value < 0:
        raise ValueError(f"{what} must be a non-negative integer, not {str(value)[:40]}")
    return value


def _unpack(ref: dict, data: memoryview) -> bytes:
    """A packed array's bytes, unpacked to at most the size its reference states (a small payload
    that would unpack to gigabytes is refused, not unpacked)."""
    import zstandard

    if ref["codec"] != "zstd":
        raise ValueError(f"unknown codec {ref['codec']!r} (zstd)")
    raw = _count(ref["raw"], "raw")
    if raw > MAX_FRAME_BYTES:
        raise ValueError(f"a packed array of {raw} bytes unpacked; at most {MAX_FRAME_BYTES >> 20} MiB")
    try:
        stated = zstandard.frame_content_size(data)  # the frame's own size, -1 if it omits it
        if stated not in (-1, raw):
            raise ValueError(f"a packed array would unpack to {stated} bytes, not the {raw} it states")
        out = zstandard.ZstdDecompressor().decompress(data, max_output_size=raw)
    except zstandard.ZstdError as exc:
        raise ValueError(f"a packed array does not unpack: {exc}") from exc
    if len(out) != raw:
        raise ValueError(f"a packed array unpacked to {len(out)} bytes, not the {raw} it states")
    return out


def decode(
    payload: bytes | bytearray | memoryview, shared: Callable[[Any], bytes] | None = None
) -> dict[str, Any]:
    """A frame to a message map; raises ProtocolError for anything that is not one of ours.

    With `shared` (a client's tsnav.kernel.shm.read_tail), a frame whose arrays stay in a sim's
    shared memory (`shm_tail`, docs/PROTOCOL.md) has them copied from there; `shared` raises when
    it cannot."""
    msg, tail = _split(payload)
    if not isinstance(msg, dict):
        raise ProtocolError(MALFORMED, f"payload is a {type(msg).__name__}, not a map")
    v = msg.get("v")
    if type(v) is not int or v != SCHEMA_VERSION:  # True and 1.0 equal 1, and are not a version
        raise ProtocolError(VERSION, f"schema version {v!r}; this side speaks {SCHEMA_VERSION}")
    if shared is not None and "shm_tail" in msg:
        tail = memoryview(shared(msg.pop("shm_tail")))
    return _arrays(msg, tail)


def field(msg: Mapping[str, Any], name: str, kind: type | tuple[type, ...], default: Any = ...) -> Any:
    """A required (or defaulted) field of the expected type, else a MALFORMED error naming it."""
    if name not in msg or msg[name] is None:
        if default is ...:
            raise ProtocolError(MALFORMED, f"missing field {name!r}")
        return default
    value = msg[name]
    if kind is float and isinstance(value, int) and not isinstance(value, bool):
        value = float(value)
    if not isinstance(value, kind) or (isinstance(value, bool) and kind in (int, float)):
        want = kind.__name__ if isinstance(kind, type) else " or ".join(k.__name__ for k in kind)
        raise ProtocolError(MALFORMED, f"field {name!r} must be {want}, not {type(value).__name__}")
    return value


def new_request_id() -> str:
    """A fresh request id: 16 random hex digits."""
    return uuid.uuid4().hex[:16]


def reply(request_id: str | None, **fields: Any) -> bytes | FrameBuffer:
    """A success reply frame to request `request_id`, carrying `fields` (see encode)."""
    return encode(reply_message(request_id, fields))


def error_reply(request_id: str | None, code: str, message: str) -> bytes:
    """An error reply frame to request `request_id`, with its code and message."""
    return encode({"id": request_id, "ok": False, "error": {"code": code, "message": message}})


def request_id_of(payload: bytes | None) -> str | None:
    """Best-effort id of a request that failed to decode, so the error reply still names it."""
    if not payload:
        return None
    try:
        msg, _ = _split(payload)
    except ProtocolError:
        return None
    rid = msg.get("id") if isinstance(msg, dict) else None
    return rid if isinstance(rid, str) else None


# ------------------------------------------------------------------------------------------ headings
def wrap(angle: float) -> float:
    """An angle in radians brought into [-pi, pi): the form every relative heading on the wire takes."""
    return (angle + math.pi) % (2 * math.pi) - math.pi


# ------------------------------------------------------------------------------------------ images
def depth_to_mm(depth_m: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
    """Metres (float) to uint16 millimetres: 1 mm steps up to 65.5 m, half the bytes of float32;
    written into `out` when given."""
    mm = np.clip(np.rint(depth_m * 1000.0), 0, 65535)
    if out is None:
        return mm.astype(np.uint16)
    np.copyto(out, mm, casting="unsafe")
    return out


def mm_to_depth(depth_mm: np.ndarray) -> np.ndarray:
    """uint16 millimetres back to float32 metres (depth_to_mm's inverse)."""
    return depth_mm.astype(np.float32) / 1000.0


def jpeg_views(rgb: np.ndarray, quality: int) -> list[bytes]:
    """Each RGB view of an (N, H, W, 3) stack as JPEG bytes at `quality`, for thin links."""
    import cv2

    out = []
    for view in rgb:
        ok, buf = cv2.imencode(
            ".jpg", cv2.cvtColor(view, cv2.COLOR_RGB2BGR), [cv2.IMWRITE_JPEG_QUALITY, quality]
        )
        if not ok:
            raise ProtocolError(INTERNAL, "JPEG encoding failed")
        out.append(buf.tobytes())
    return out


def unjpeg_views(views: list[bytes]) -> np.ndarray:
    """JPEG views back to an (N, H, W, 3) RGB stack; MALFORMED for one that does not decode."""
    import cv2

    imgs = []
    for b in views:
        img = cv2.imdecode(np.frombuffer(b, np.uint8), cv2.IMREAD_COLOR)
        if img is None:
            raise ProtocolError(MALFORMED, "a JPEG view does not decode")
        imgs.append(cv2.cvtColor(img, cv2.COLOR_BGR2RGB))
    return np.stack(imgs)


def summarise(value: Any, depth: int = 0) -> Any:
    """A readable stand-in for a decoded message: arrays as shape/dtype, long bytes as their size."""
    if isinstance(value, np.ndarray):
        return f"<{value.dtype} {'x'.join(map(str, value.shape))}>"
    if isinstance(value, bytes | bytearray | memoryview):
        return f"<{len(value)} bytes>"
    if isinstance(value, dict):
        return {k: summarise(v, depth + 1) for k, v in value.items()}
    if isinstance(value, list):
        if len(value) > 8 and depth > 0:
            return [summarise(v, depth + 1) for v in value[:3]] + [f"... {len(value)} items"]
        return [summarise(v, depth + 1) for v in value]
    return value

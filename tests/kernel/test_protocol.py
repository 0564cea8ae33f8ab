import math

import msgpack
import numpy as np
import pytest

from tsnav.kernel import protocol
from tsnav.kernel.protocol import LiveInfo, ProtocolError


def test_arrays_round_trip_as_views_of_the_payload():
    rgb = np.random.default_rng(0).integers(0, 255, (12, 8, 8, 3), dtype=np.uint8)
    depth = np.arange(24, dtype=np.uint16).reshape(2, 3, 4)
    payload = protocol.encode(
        {"id": "r1", "pano": {"rgb": rgb, "depth_mm": depth[:, ::2]}, "xs": [np.float32(1.5)]}
    )
    msg = protocol.decode(payload)
    assert msg["v"] == protocol.SCHEMA_VERSION and msg["id"] == "r1"
    assert np.array_equal(msg["pano"]["rgb"], rgb) and msg["pano"]["rgb"].dtype == np.uint8
    assert np.array_equal(msg["pano"]["depth_mm"], depth[:, ::2])  # non-contiguous input is made contiguous
    assert msg["xs"] == [1.5]
    assert not msg["pano"]["rgb"].flags.writeable  # a view of the payload, not a copy
    assert len(payload) < rgb.nbytes + depth.nbytes + 400  # arrays are not re-encoded


@pytest.mark.parametrize(
    ("payload", "code"),
    [
        (b"", protocol.MALFORMED),
        (b"\x09\x00\x00\x00abc", protocol.MALFORMED),
        (b"\x01\x00\x00\x00\xc1", protocol.MALFORMED),
        (len(msgpack.packb([1, 2])).to_bytes(4, "little") + msgpack.packb([1, 2]), protocol.MALFORMED),
        (len(msgpack.packb({"v": 99})).to_bytes(4, "little") + msgpack.packb({"v": 99}), protocol.VERSION),
    ],
)
def test_garbage_is_a_protocol_error(payload, code):
    with pytest.raises(ProtocolError) as err:
        protocol.decode(payload)
    assert err.value.code == code


def _frame(head: object) -> bytes:
    packed = msgpack.packb(head)
    return len(packed).to_bytes(4, "little") + packed


@pytest.mark.parametrize("version", [True, 1.0, "1", [1]])
def test_a_version_that_only_equals_one_is_refused(version):
    with pytest.raises(ProtocolError) as err:
        protocol.decode(_frame({"v": version}))
    assert err.value.code == protocol.VERSION


@pytest.mark.parametrize("depth", [40, 600, 5000])
def test_deep_nesting_is_malformed_not_a_crash(depth):
    inner: object = 1
    for _ in range(depth):
        inner = [inner]
    try:
        payload = _frame({"v": 1, "x": inner})
    except ValueError:  # msgpack's own limit on what it writes: build the frame by hand
        payload = _frame({"v": 1, "x": 0}).replace(b"\xa1x\x00", b"\xa1x" + b"\x91" * depth + b"\x01")
        payload = (len(payload) - 4).to_bytes(4, "little") + payload[4:]
    with pytest.raises(ProtocolError) as err:
        protocol.decode(payload)
    assert err.value.code == protocol.MALFORMED


def test_an_array_pointing_outside_the_frame_is_refused():
    head = msgpack.packb({"v": 1, "a": {"__nd__": 1, "dtype": "|u1", "shape": [10], "at": 0, "n": 10}})
    with pytest.raises(ProtocolError, match="bad array"):
        protocol.decode(len(head).to_bytes(4, "little") + head + b"12345")


@pytest.mark.parametrize(
    "dtype", ["0 8", "i4,i4", "(2)i4", "O", "|O", "<U4", "V8", "S4", "<M8[s]", 7, None, "<f3"]
)
def test_an_array_of_any_dtype_but_a_plain_number_is_malformed(dtype):
    # "0 8" is what the fuzzer found: numpy handed it to ast.literal_eval, which raised SyntaxError
    head = msgpack.packb({"v": 1, "a": {"__nd__": 1, "dtype": dtype, "shape": [1], "at": 0, "n": 8}})
    with pytest.raises(ProtocolError, match="bad array") as err:
        protocol.decode(len(head).to_bytes(4, "little") + head + bytes(8))
    assert err.value.code == protocol.MALFORMED


@pytest.mark.parametrize(
    "change",
    [
        {"at": math.inf},
        {"n": 4.0},
        {"shape": [math.inf]},
        {"shape": {"a": 1}},
        {"shape": [-1]},
        {"shape": [True]},
    ],
)
def test_an_array_reference_with_a_count_that_is_no_whole_number_is_malformed(change):
    ref = {"__nd__": 1, "dtype": "|u1", "shape": [4], "at": 0, "n": 4, **change}
    head = msgpack.packb({"v": 1, "a": ref})
    with pytest.raises(ProtocolError, match="bad array") as err:
        protocol.decode(len(head).to_bytes(4, "little") + head + bytes(4))
    assert err.value.code == protocol.MALFORMED


@pytest.mark.parametrize(
    "dtype", [np.bool_, np.uint8, np.int16, np.uint16, np.int64, np.float16, np.float32, np.complex64]
)
def test_arrays_of_plain_numbers_round_trip(dtype):
    a = (np.arange(6) % 2).astype(dtype).reshape(2, 3)
    back = protocol.decode(protocol.encode({"a": a}))["a"]
    assert back.dtype == a.dtype and np.array_equal(back, a)


def test_an_array_of_anything_else_is_refused_when_encoded():
    with pytest.raises(TypeError, match="cannot encode an array of <U1"):
        protocol.encode({"a": np.array(["x"])})


def test_fields_are_checked_by_name_and_type():
    msg = {"a": 1, "b": "x", "c": True}
    assert protocol.field(msg, "a", float) == 1.0
    assert protocol.field(msg, "missing", int, 7) == 7
    with pytest.raises(ProtocolError, match="missing field 'z'"):
        protocol.field(msg, "z", int)
    with pytest.raises(ProtocolError, match="field 'b' must be int"):
        protocol.field(msg, "b", int)
    with pytest.raises(ProtocolError, match="field 'c' must be float"):
        protocol.field(msg, "c", float)


def test_replies_and_errors_name_the_request():
    ok = protocol.decode(protocol.reply("abc", x=1))
    assert ok == {"v": 1, "id": "abc", "ok": True, "x": 1}
    err = protocol.decode(protocol.error_reply("abc", protocol.BAD_REQUEST, "no"))
    assert err["ok"] is False and err["error"] == {"code": "bad_request", "message": "no"}
    assert protocol.request_id_of(protocol.encode({"id": "q7"})) == "q7"
    assert protocol.request_id_of(b"garbage") is None


def test_keys_and_liveliness_grammar():
    assert protocol.sim_key("default", 0, "reset") == "tsnav/default/sim/0/reset"
    assert protocol.service_key("lab", "planner", "now") == "tsnav/lab/planner/now"
    info = LiveInfo("lab", "sim", "host-1", "host", 42, "0.1.0", 1700000000)
    assert info.key == "tsnav/@live/lab/sim/host-1/host/42/0.1.0/1700000000"
    assert LiveInfo.parse(info.key) == info
    with pytest.raises(ValueError, match="not a tsnav liveliness key"):
        LiveInfo.parse("tsnav/@live/lab/sim")
    with pytest.raises(ValueError, match="namespace"):
        protocol.sim_key("a/b", 0, "act")
    with pytest.raises(ValueError, match="namespace"):
        protocol.sim_key("**", 0, "act")


def test_depth_millimetres_and_jpeg_views():
    depth = np.array([[0.0, 1.2344, 9.9996, 12.0]], dtype=np.float32)
    mm = protocol.depth_to_mm(depth)
    assert mm.dtype == np.uint16 and mm.tolist() == [[0, 1234, 10000, 12000]]
    assert np.allclose(protocol.mm_to_depth(mm), [[0, 1.234, 10.0, 12.0]])
    rgb = np.zeros((2, 32, 32, 3), np.uint8)
    rgb[0, :, :16] = (200, 30, 30)
    views = protocol.jpeg_views(rgb, 90)
    assert len(views) == 2 and all(isinstance(v, bytes) for v in views)
    back = protocol.unjpeg_views(views)
    assert back.shape == rgb.shape and np.abs(back.astype(int) - rgb).mean() < 4
    with pytest.raises(ProtocolError, match="JPEG"):
        protocol.unjpeg_views([b"not a jpeg"])


def test_summaries_hide_bytes():
    s = protocol.summarise({"rgb": np.zeros((12, 4, 4, 3), np.uint8), "jpeg": [b"x" * 100], "n": 3})
    assert s == {"rgb": "<uint8 12x4x4x3>", "jpeg": ["<100 bytes>"], "n": 3}


def test_oversized_frames_are_refused_before_decoding():
    with pytest.raises(ProtocolError, match="frame map of"):
        protocol.decode((protocol.MAX_HEAD_BYTES + 1).to_bytes(4, "little") + b"\x80")
    with pytest.raises(ProtocolError, match="at most 256 MiB"):
        protocol.decode(bytes(protocol.MAX_FRAME_BYTES + 1))


def test_an_empty_array_round_trips():
    msg = protocol.decode(protocol.encode({"positions": np.zeros((0, 2))}))
    assert msg["positions"].shape == (0, 2)


def _retold(frame: bytes, **changes) -> bytes:
    """The frame with its one array reference changed (a hostile or broken sender)."""
    n = int.from_bytes(frame[:4], "little")
    head = msgpack.unpackb(frame[4 : 4 + n])
    head["x"].update(changes)
    packed = msgpack.packb(head)
    return len(packed).to_bytes(4, "little") + packed + frame[4 + n :]


def test_packed_arrays_travel_small_and_decode_to_the_same_array():
    depth = np.full((12, 64, 64), 1500, np.uint16)
    depth[:, 32:] = 2500  # a rendered wall and floor: long runs, as in a real panorama
    frame = protocol.encode({"x": protocol.Packed(depth), "y": depth[0]})
    assert len(frame) < depth.nbytes / 20 + depth[0].nbytes + 200
    msg = protocol.decode(frame)
    assert msg["x"].dtype == np.uint16 and msg["x"].shape == depth.shape
    assert np.array_equal(msg["x"], depth) and np.array_equal(msg["y"], depth[0])
    handed = protocol.unpacked({"a": [protocol.Packed(depth)], "b": 1})  # in-process: no encoding
    assert handed["a"][0] is depth and handed["b"] == 1


@pytest.mark.parametrize(
    ("changes", "message"),
    [
        ({"raw": 100}, "unpack to"),  # a frame that states another size than it holds
        ({"codec": "lz4"}, "unknown codec"),
        ({"raw": 1 << 40}, "at most"),
        ({"shape": [7]}, "cannot reshape"),
    ],
)
def test_a_packed_array_that_lies_about_itself_is_malformed(changes, message):
    frame = protocol.encode({"x": protocol.Packed(np.zeros((100, 100), np.uint16))})
    with pytest.raises(ProtocolError, match=message) as err:
        protocol.decode(_retold(frame, **changes))
    assert err.value.code == protocol.MALFORMED


def test_packed_bytes_that_are_no_zstd_frame_are_malformed():
    frame = protocol.encode({"x": protocol.Packed(np.zeros(1000, np.uint8))})
    n = int.from_bytes(frame[:4], "little")
    broken = frame[: 4 + n] + b"\x00" * (len(frame) - 4 - n)
    with pytest.raises(ProtocolError, match="does not unpack"):
        protocol.decode(broken)


def _frame_arrays() -> dict[str, np.ndarray]:
    arrays = protocol.FrameBuffer.arrays(
        {"rgb": ((2, 4, 4, 3), np.uint8), "depth_mm": ((2, 5, 5), np.uint16), "none": ((0,), np.int16)}
    )
    rng = np.random.default_rng(1)
    arrays["rgb"][...] = rng.integers(0, 255, (2, 4, 4, 3))
    arrays["depth_mm"][...] = rng.integers(0, 9000, (2, 5, 5))
    return arrays


def test_a_message_of_a_frame_buffers_arrays_is_encoded_in_that_buffer():
    arrays = _frame_arrays()
    pano = {"headings": [0.5, 1.0], **arrays}
    buffer = None
    for rid, extra in (("a-long-request-id", "x" * 300), ("b", ""), ("c", "y" * 40)):  # longer, shorter maps
        payload = protocol.reply(rid, panorama=pano, note=extra)
        assert isinstance(
            payload, protocol.FrameBuffer
        )  # no new frame: the map was written before the arrays
        assert buffer is None or payload is buffer
        buffer = payload
        msg = protocol.decode(bytes(payload))
        assert msg["id"] == rid and msg["note"] == extra and msg["panorama"]["headings"] == [0.5, 1.0]
        for name, array in arrays.items():
            assert np.array_equal(msg["panorama"][name], array) and msg["panorama"][name].dtype == array.dtype
        n = int.from_bytes(payload[:4], "little")
        assert not any(payload[4 + n : payload.head_room])  # what a longer map left before is zeroed


def test_a_frame_buffer_is_freed_with_its_last_array():
    import weakref

    arrays = _frame_arrays()
    buffer = weakref.ref(protocol.encode(arrays))
    assert buffer() is not None
    del arrays
    assert buffer() is None  # no reference cycle: freed at once, not at the collector's next pass


@pytest.mark.parametrize(
    "message",
    [
        lambda arrays: {
            "rgb": arrays["rgb"]
        },  # one of its arrays left out: its bytes would travel for nothing
        lambda arrays: {**arrays, "rgb": arrays["rgb"][:1]},  # part of one of its arrays
        lambda arrays: {**arrays, "rgb": arrays["rgb"][:, ::-1]},  # a view that is no longer contiguous
        lambda arrays: {**arrays, "other": np.zeros(3)},  # an array of no frame buffer
        lambda arrays: {"other": np.zeros(3), **arrays},
        lambda arrays: {**arrays, "packed": protocol.Packed(np.zeros(3))},
        lambda arrays: {**arrays, "big": "z" * (protocol.HEAD_ROOM + 1)},  # a map larger than the head room
    ],
)
def test_any_other_message_with_a_frame_buffers_arrays_gets_a_fresh_frame(message):
    fields = message(_frame_arrays())
    payload = protocol.encode(fields)
    assert type(payload) is bytes
    msg = protocol.decode(payload)
    for name, value in fields.items():
        if isinstance(value, np.ndarray):
            assert np.array_equal(msg[name], value)

"""A property-based fuzzer against every queryable of a real system: each service its own process,
meeting at a router, fed random and mutated payloads (hypothesis).

Every answer must be a structured reply (ok, or an error other than `internal`) within the wait: no
hang, no service death, no `internal` (a bug). After every batch a good request must still get its
correct answer. Frame decoding is fuzzed on its own, in this process, first.
"""

from __future__ import annotations

import copy
import math
import struct
from typing import Any

import msgpack
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from tsnav.dataset.episodes import find_episode
from tsnav.evaluation.episode import spec_of
from tsnav.kernel import protocol
from tsnav.kernel.bus import NoReply, RemoteError, request
from tsnav.ops import local
from tsnav.services.sim.scenes import is_seed

pytestmark = pytest.mark.slow
CASES = 1000  # per queryable
BATCH = 100  # a good request after every this many
WAIT_S = 60.0  # a reply later than this is a hang
STRUCTURED = {
    protocol.MALFORMED,
    protocol.BAD_REQUEST,
    protocol.VERSION,
    protocol.NO_EPISODE,
    protocol.BUSY,
}

ARRAYS = [
    np.zeros((0, 2)),
    np.full((3,), np.nan),
    np.zeros((2, 2), np.complex64),
    np.zeros((12, 100, 224, 3), np.uint8),
    np.zeros((12, 8, 8), np.float32),
    np.zeros((1,), np.int64),
    np.zeros((12, 4, 4, 3), np.uint8),
]


def _deep(n: int) -> Any:
    value: Any = 0
    for _ in range(n):
        value = [value]
    return value


HOSTILE = st.one_of(
    st.none(),
    st.booleans(),
    st.integers(min_value=-(2**63), max_value=2**64 - 1),
    st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from([1e308, -1e308, 2**63, -1, 0, 1.0, True, math.inf, -math.inf, math.nan]),
    st.text(max_size=40),
    st.binary(max_size=40),
    st.sampled_from(["x" * 5000, "/dev/zero", "/proc/self/fd/1", "../../etc/passwd", "9" * 5000]),
    st.lists(st.one_of(st.integers(-5, 5), st.floats(), st.text(max_size=5)), max_size=13),
    st.dictionaries(
        st.text(max_size=6), st.one_of(st.integers(-(2**63), 2**63), st.text(max_size=6)), max_size=4
    ),
    st.sampled_from(ARRAYS),
    st.integers(30, 120).map(_deep),
)


def _paths(value: Any, prefix: tuple = ()) -> list[tuple]:
    """The places in a request map a mutation may hit: every key down the map, the first few entries
    of a list or of a long table (labels), arrays as leaves."""
    out = [prefix] if prefix else []
    if isinstance(value, dict):
        for k in list(value)[:8]:
            out += _paths(value[k], (*prefix, k))
    elif isinstance(value, list):
        for i, v in enumerate(value[:3]):
            out += _paths(v, (*prefix, i))
    return out


def _mutate(base: dict, path: tuple, how: str, value: Any) -> dict:
    msg = copy.deepcopy(base)
    parent = msg
    for step in path[:-1]:
        parent = parent[step]
    last = path[-1]
    if last == "scene" and isinstance(value, int | str) and is_seed(value):
        value = parent[last]  # another valid seed would only cost seconds to build: keep the house
    if how == "drop" and isinstance(parent, dict):
        parent.pop(last, None)
    elif how == "add" and isinstance(parent, dict):
        parent[f"{last}_extra"] = value
    else:
        parent[last] = value
    return msg


def payloads(base: dict) -> st.SearchStrategy[dict]:
    """Mutations of a good request (one field set to a hostile value, dropped, or joined by junk), and
    maps of junk."""
    mutated = st.builds(
        _mutate,
        st.just(base),
        st.sampled_from(_paths(base) or [("x",)]),
        st.sampled_from(["set", "set", "drop", "add"]),
        HOSTILE,
    )
    junk = st.dictionaries(st.text(max_size=12), HOSTILE, max_size=5)
    return st.one_of(mutated, mutated, mutated, junk)


# ------------------------------------------------------------------------------------------ frames
GOOD_FRAME = protocol.encode({"id": "r", "a": np.arange(4)})
FRAMES = st.one_of(
    st.binary(max_size=200),
    st.builds(  # a good frame with a few bytes overwritten
        lambda at, junk: GOOD_FRAME[:at] + junk + GOOD_FRAME[at + len(junk) :],
        st.integers(0, len(GOOD_FRAME) - 1),
        st.binary(min_size=1, max_size=4),
    ),
)


@settings(max_examples=CASES, deadline=None)
@given(FRAMES)
def test_frame_decoding_refuses_garbage_with_a_protocol_error(payload):
    try:
        protocol.decode(payload)
    except protocol.ProtocolError as exc:
        assert exc.code in (protocol.MALFORMED, protocol.VERSION)


@settings(max_examples=CASES, deadline=None)
@given(HOSTILE, st.integers(0, 2**32 - 1))
def test_frame_decoding_of_hostile_maps_and_lengths(value, length):
    head = msgpack.packb(
        {"v": 1, "x": value}, default=lambda o: f"{type(o).__name__}{getattr(o, 'shape', '')}"
    )
    for payload in (len(head).to_bytes(4, "little") + head, struct.pack("<I", length) + head):
        try:
            protocol.decode(payload)
        except protocol.ProtocolError as exc:
            assert exc.code in (protocol.MALFORMED, protocol.VERSION)


GOOD_REF = {"__nd__": 1, "dtype": "<i8", "shape": [4], "at": 0, "n": 32}
REF_FIELDS = ["dtype", "shape", "at", "n", "codec", "raw"]


@settings(max_examples=CASES, deadline=None)
@given(st.sampled_from(REF_FIELDS), HOSTILE, st.booleans())
def test_an_array_reference_with_a_hostile_field_is_a_protocol_error(name, value, packed):
    # each field of a good reference (packed or not) set to a hostile value: a dtype numpy would parse
    # with ast.literal_eval, an infinite offset, a float length, a map for a shape...
    ref = {**GOOD_REF, **({"codec": "zstd", "raw": 32} if packed else {}), name: value}
    head = msgpack.packb({"v": 1, "a": ref}, default=lambda o: f"{type(o).__name__}{getattr(o, 'shape', '')}")
    try:
        protocol.decode(len(head).to_bytes(4, "little") + head + np.arange(4).tobytes())
    except protocol.ProtocolError as exc:
        assert exc.code == protocol.MALFORMED


# ------------------------------------------------------------------------------------------ services
SMALL_VIEWS = {  # 16-pixel views: a fuzzed observe renders in milliseconds, not half a second
    **{f"TSNAV__SIM__SENSORS__{k}": "16" for k in ("RGB_SIZE", "DEPTH_SIZE", "SEGMENTATION_SIZE")},
    "TSNAV__PERCEPTION__PREDICTOR": "geometric",  # the learned weights read 256-pixel depth only
}


@pytest.fixture(scope="module")
def system():
    s = local.start(
        [("sim", []), ("perception", []), ("planner", []), ("judge", [])], "fuzz", env=SMALL_VIEWS
    )
    yield s
    local.stop(s)


def _episode() -> dict:
    return spec_of(find_episode("val_unseen:0")).reset_map()  # what the navigator sends


@pytest.fixture(scope="module")
def goods(system) -> dict[str, tuple[str, dict, Any]]:
    """Per queryable: its key, a good request, and a check of a good answer."""
    ns, s = system.namespace, system.session
    obs = request(s, protocol.sim_key(ns, 0, "reset"), WAIT_S, episode=_episode())
    pano = {k: v for k, v in obs["panorama"].items()}
    cands = request(s, protocol.service_key(ns, "perception", "candidates"), WAIT_S, panorama=pano)
    light = [{k: v for k, v in c.items() if k not in ("view", "view_jpeg")} for c in cands["candidates"]]
    episode = _episode()
    sim = lambda op: protocol.sim_key(ns, 0, op)  # noqa: E731
    svc = lambda name, op: protocol.service_key(ns, name, op)  # noqa: E731
    return {
        "sim/reset": (sim("reset"), {"episode": episode, "panorama": False}, lambda r: r["step"] == 0),
        "sim/act": (sim("act"), {"action": "TURN_LEFT", "panorama": False}, lambda r: r["steps"] == 1),
        "sim/observe": (sim("observe"), {"panorama": False}, lambda r: "pose" in r),
        "sim/trajectory": (sim("trajectory"), {}, lambda r: r["positions"].shape[1] == 2),
        "sim/geodesic": (
            sim("geodesic"),
            {"goal": list(find_episode("val_unseen:0").goal_position), "positions": np.zeros((1, 2)) + 3.0},
            lambda r: r["distances"].shape == (1,),
        ),
        "perception/candidates": (
            svc("perception", "candidates"),
            {"panorama": pano, "describer": "semantic"},
            lambda r: len(r["candidates"]) == len(cands["candidates"]),
        ),
        "perception/info": (svc("perception", "info"), {}, lambda r: r["service"] == "perception"),
        "planner/forward": (
            svc("planner", "forward"),
            {"instruction": "Walk into the kitchen and stop at the fridge.", "candidates": light[:2]},
            lambda r: len(r["sub_instructions"]) >= 1,
        ),
        "planner/now": (
            svc("planner", "now"),
            {
                "sub_instruction": "Walk into the kitchen.",
                "landmarks": ["kitchen"],
                "candidates": light,
                "history": ["started"],
                "next_sub_instruction": "Stop at the fridge.",
            },
            lambda r: 0 <= r["choice"] < len(light),
        ),
        "planner/info": (svc("planner", "info"), {}, lambda r: r["service"] == "planner"),
        "judge/backward": (
            svc("judge", "backward"),
            {
                "finished": ["Walk into the hall."],
                "current": "Stop at the fridge.",
                "current_landmarks": ["fridge"],
                "replay": [{"seen": "a kitchen", "room": "kitchen", "distance_m": 2.0, "turn_deg": 30.0}],
            },
            lambda r: r["decision"] in ("continue", "stay", "backtrack", "look_around"),
        ),
        "judge/info": (svc("judge", "info"), {}, lambda r: r["service"] == "judge"),
    }


def _answer(session, key: str, msg: dict) -> str:
    """'ok' or the error code; a hang or an `internal` fails the test with the payload."""
    try:
        request(session, key, WAIT_S, **msg)
    except RemoteError as exc:
        assert exc.code in STRUCTURED, f"{key} answered {exc.code}: {exc.message} to {msg!r:.300}"
        return exc.code
    except NoReply as exc:
        pytest.fail(f"{key} hung ({exc}) on {msg!r:.300}")
    return "ok"


def _still_serves(system, goods, name: str) -> None:
    key, msg, good = goods[name]
    for proc_name, proc in system.procs.items():
        assert proc.poll() is None, f"{proc_name} died (exit {proc.returncode}) while {name} was fuzzed"
    if name.startswith("sim/") and name != "sim/reset":  # the fuzz may have left no episode
        request(system.session, goods["sim/reset"][0], WAIT_S, **goods["sim/reset"][1])
    assert good(request(system.session, key, WAIT_S, **msg)), f"{name}: a good request got a wrong answer"


QUERYABLES = [
    "sim/reset",
    "sim/act",
    "sim/observe",
    "sim/trajectory",
    "sim/geodesic",
    "perception/candidates",
    "perception/info",
    "planner/forward",
    "planner/now",
    "planner/info",
    "judge/backward",
    "judge/info",
]


@pytest.mark.parametrize("name", QUERYABLES)
def test_every_queryable_answers_hostile_payloads_with_structured_errors(system, goods, name):
    key, base, _ = goods[name]
    seen: dict[str, int] = {}

    @settings(
        max_examples=CASES,
        deadline=None,
        database=None,
        suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
    )
    @given(payloads(base))
    def fuzz(msg):
        code = _answer(system.session, key, msg)
        seen[code] = seen.get(code, 0) + 1
        if sum(seen.values()) % BATCH == 0:
            _still_serves(system, goods, name)

    fuzz()
    _still_serves(system, goods, name)
    assert sum(seen.values()) >= CASES and set(seen) - {"ok"}, seen  # it was fed, and refused some

"""Stage requests and answers to and from protocol maps (docs/PROTOCOL.md, planner and judge)."""

from __future__ import annotations

import math
from dataclasses import asdict
from typing import Any

import numpy as np

from tsnav.kernel import protocol
from tsnav.kernel.protocol import MALFORMED, ProtocolError
from tsnav.llm.stages import (
    BackwardRequest,
    Candidate,
    ForwardRequest,
    NowRequest,
    ReplayStep,
    SeenObject,
)


def _strings(msg: dict, name: str, default=...) -> tuple[str, ...]:
    value = protocol.field(msg, name, list, default)
    if not all(isinstance(v, str) for v in value):
        raise ProtocolError(MALFORMED, f"field {name!r} must be a list of strings")
    return tuple(value)


MAX_HEADING = 4 * math.pi  # radians; perception sends them wrapped to ±pi
MAX_DISTANCE_M = 100.0  # farther than any house
MAX_TURN_DEG = 720.0
MAX_INDEX = 10_000


def _number(msg: dict, name: str, bound: float, low: float | None = None, default: Any = ...) -> float:
    """A float field that is finite and within [low, bound] (low defaults to -bound): NaN, inf and
    1e308 would otherwise travel into the reasoner's arithmetic and out into the episode's record."""
    value = protocol.field(msg, name, float, default)
    low = -bound if low is None else low
    if value is not None and not (math.isfinite(value) and low <= value <= bound):
        raise ProtocolError(
            MALFORMED, f"field {name!r} is {value!r}: it must be finite, {low:g} to {bound:g}"
        )
    return value


def _index(msg: dict, name: str, default: Any = ...) -> int | None:
    value = protocol.field(msg, name, int, default)
    if value is not None and not 0 <= value <= MAX_INDEX:
        raise ProtocolError(MALFORMED, f"field {name!r} is {value}: it must be 0 to {MAX_INDEX}")
    return value


def _candidates(cands: list) -> tuple[Candidate, ...]:
    out = tuple(candidate_from(c, k) for k, c in enumerate(cands))
    if len({c.index for c in out}) != len(out):
        raise ProtocolError(MALFORMED, "candidate indices repeat: each candidate needs its own")
    return out


def candidate_from(msg: Any, k: int) -> Candidate:
    """The candidate in a request's map (``k``: its position, its default index); ProtocolError if bad."""
    if not isinstance(msg, dict):
        raise ProtocolError(MALFORMED, f"candidates[{k}] must be a map")
    objects = []
    for j, o in enumerate(protocol.field(msg, "objects", list, [])):
        if not isinstance(o, dict):
            raise ProtocolError(MALFORMED, f"candidates[{k}].objects[{j}] must be a map")
        objects.append(
            SeenObject(
                protocol.field(o, "name", str),
                _number(o, "heading", MAX_HEADING),
                _number(o, "distance", MAX_DISTANCE_M, 0.0),
            )
        )
    image = msg.get("view")
    if image is None and isinstance(msg.get("view_jpeg"), bytes):  # perception.view_jpeg's form
        image = protocol.unjpeg_views([msg["view_jpeg"]])[0]
    if image is not None and not (
        isinstance(image, np.ndarray) and image.dtype == np.uint8 and image.ndim == 3 and image.shape[2] == 3
    ):
        raise ProtocolError(MALFORMED, f"candidates[{k}].view must be a uint8 (H, W, 3) array")
    return Candidate(
        index=_index(msg, "index", k),
        heading=_number(msg, "heading", MAX_HEADING),
        heading_word=protocol.field(msg, "heading_word", str, ""),
        distance=_number(msg, "distance", MAX_DISTANCE_M, 0.0),
        description=protocol.field(msg, "description", str, ""),
        objects=tuple(objects),
        room=protocol.field(msg, "room", str, None),
        leads_to=protocol.field(msg, "leads_to", str, None),
        image=image,
    )


def forward_request(msg: dict, max_words: int) -> ForwardRequest:
    """The look-forward request; ProtocolError for an empty instruction or one over max_words words."""
    text = protocol.field(msg, "instruction", str)
    words = len(text.split())
    if words == 0:
        raise ProtocolError(protocol.BAD_REQUEST, "the instruction is empty")
    if words > max_words:
        raise ProtocolError(
            protocol.BAD_REQUEST, f"the instruction has {words} words; at most {max_words} are served"
        )
    cands = protocol.field(msg, "candidates", list, [])
    return ForwardRequest(text, _candidates(cands))


def now_request(msg: dict, max_candidates: int) -> NowRequest:
    """The look-now request; ProtocolError for no candidates or more than max_candidates."""
    cands = protocol.field(msg, "candidates", list)
    if not cands:
        raise ProtocolError(protocol.BAD_REQUEST, "there are no candidates to choose from")
    if len(cands) > max_candidates:
        raise ProtocolError(
            protocol.BAD_REQUEST, f"{len(cands)} candidates; at most {max_candidates} are served"
        )
    return NowRequest(
        sub_instruction=protocol.field(msg, "sub_instruction", str),
        landmarks=_strings(msg, "landmarks", []),
        candidates=_candidates(cands),
        history=_strings(msg, "history", []),
        next_sub_instruction=protocol.field(msg, "next_sub_instruction", str, None),
    )


def backward_request(msg: dict, max_replay: int) -> tuple[BackwardRequest, int]:
    """The request, and how many old replay steps were dropped to keep the most recent max_replay."""
    steps = []
    for k, s in enumerate(protocol.field(msg, "replay", list)):
        if not isinstance(s, dict):
            raise ProtocolError(MALFORMED, f"replay[{k}] must be a map")
        steps.append(
            ReplayStep(
                seen=protocol.field(s, "seen", str, ""),
                room=protocol.field(s, "room", str, None),
                distance_m=_number(s, "distance_m", MAX_DISTANCE_M, 0.0, 0.0),
                turn_deg=_number(s, "turn_deg", MAX_TURN_DEG, None, 0.0),
                objects=_strings(s, "objects", []),
                sub_goal=_index(s, "sub_goal", None),
            )
        )
    dropped = max(0, len(steps) - max_replay)
    return BackwardRequest(
        finished=_strings(msg, "finished", []),
        current=protocol.field(msg, "current", str),
        current_landmarks=_strings(msg, "current_landmarks", []),
        replay=tuple(steps[dropped:]),
    ), dropped


def answer_map(answer: Any) -> dict[str, Any]:
    """A stage answer as a protocol map (its tuples as lists)."""
    d = asdict(answer)
    if "sub_instructions" in d:
        d["sub_instructions"] = [
            {"text": s["text"], "landmarks": list(s["landmarks"])} for s in d["sub_instructions"]
        ]
    return d

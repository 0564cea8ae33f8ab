"""The three stages' answers as typed values, validated from a reasoner's JSON.

Every backend (the offline `rules` reasoner or an MLLM behind an OpenAI-compatible endpoint) answers
with JSON; `parse_*` turn it into these values or raise SchemaError with a message precise enough to
show the model on a retry ("field 'choice' must be an integer 0..3, got 'left'"). `answer_schema` gives
the same shapes as JSON Schema, for servers that enforce a response format; what a schema cannot say
(a stay must complete) the parsers still check.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from typing import Any

from tsnav.kernel.protocol import HERE

DECISIONS = ("continue", "stay", "backtrack", "look_around")


class SchemaError(ValueError):
    """An answer that does not match its stage's schema."""


@dataclass(frozen=True)
class SubGoal:
    text: str
    landmarks: tuple[str, ...]


@dataclass(frozen=True)
class ForwardAnswer:
    sub_instructions: tuple[SubGoal, ...]


@dataclass(frozen=True)
class NowAnswer:
    thought: str
    distance_m: float  # estimated distance to the active sub-goal's landmark
    choice: int  # index into the candidates, or HERE: the sub-goal is reached where the agent stands
    complete: bool  # the reasoner's estimate that the sub-goal is done


@dataclass(frozen=True)
class BackwardAnswer:
    followed_in_order: str  # the answer to the paper's first question
    missed: str  # the answer to its second question (an overlooked landmark or turn)
    decision: str  # one of DECISIONS
    confidence: int  # 0..10
    reasoning: str


def extract_json(text: str) -> dict[str, Any]:
    """The first JSON object in a model's reply (models wrap JSON in prose or ``` fences); braces inside
    its strings are the decoder's business, not a count's."""
    if not isinstance(text, str) or not text.strip():
        raise SchemaError("the answer is empty")
    decoder = json.JSONDecoder(strict=False)  # a raw newline inside a string is a model's, not an error
    start = text.find("{")
    while start >= 0:
        try:
            value, _ = decoder.raw_decode(text, start)
        except json.JSONDecodeError:
            value = None
        if isinstance(value, dict):
            return value
        start = text.find("{", start + 1)
    raise SchemaError("the answer contains no JSON object")


def _str(d: dict, name: str, allow_empty: bool = False) -> str:
    v = d.get(name)
    if not isinstance(v, str) or (not allow_empty and not v.strip()):
        raise SchemaError(f"field {name!r} must be a non-empty string, got {v!r}")
    return v.strip()


def parse_forward(answer: dict[str, Any]) -> ForwardAnswer:
    """The look-forward answer: one or more sub-instructions with their landmarks; else SchemaError."""
    subs = answer.get("sub_instructions")
    if not isinstance(subs, list) or not subs:
        raise SchemaError("field 'sub_instructions' must be a non-empty list of {text, landmarks}")
    out = []
    for k, s in enumerate(subs):
        if not isinstance(s, dict):
            raise SchemaError(f"sub_instructions[{k}] must be an object with 'text' and 'landmarks'")
        text = _str(s, "text")
        marks = s.get("landmarks", [])
        if not isinstance(marks, list) or not all(isinstance(m, str) for m in marks):
            raise SchemaError(f"sub_instructions[{k}].landmarks must be a list of strings")
        out.append(SubGoal(text, tuple(m.strip() for m in marks if m.strip())))
    return ForwardAnswer(tuple(out))


def parse_now(answer: dict[str, Any], candidates: int) -> NowAnswer:
    """The look-now answer: a choice among the candidates (or HERE with complete), a distance in range; else
    SchemaError."""
    if candidates < 1:
        raise SchemaError("there are no candidates to choose from")
    choice = answer.get("choice")
    if isinstance(choice, bool) or not isinstance(choice, int) or not HERE <= choice < candidates:
        raise SchemaError(
            f"field 'choice' must be an integer 0..{candidates - 1}, or {HERE} to stay, got {choice!r}"
        )
    distance = answer.get("distance_m")
    if (
        isinstance(distance, bool)
        or not isinstance(distance, int | float)
        or not math.isfinite(distance)
        or not 0 <= distance <= MAX_DISTANCE_M
    ):
        raise SchemaError(
            f"field 'distance_m' must be a number of metres 0..{MAX_DISTANCE_M:.0f}, got {distance!r}"
        )
    complete = answer.get("complete")
    if not isinstance(complete, bool):
        raise SchemaError(f"field 'complete' must be true or false, got {complete!r}")
    if choice == HERE and not complete:
        raise SchemaError(f"choice {HERE} (stay where the agent stands) needs complete: true")
    return NowAnswer(_str(answer, "thought", allow_empty=True), float(distance), choice, complete)


def parse_backward(answer: dict[str, Any]) -> BackwardAnswer:
    """The look-backward answer: a decision in DECISIONS and a confidence 0..10; else SchemaError."""
    decision = answer.get("decision")
    if decision not in DECISIONS:
        raise SchemaError(f"field 'decision' must be one of {', '.join(DECISIONS)}, got {decision!r}")
    confidence = answer.get("confidence")
    if isinstance(confidence, bool) or not isinstance(confidence, int) or not 0 <= confidence <= 10:
        raise SchemaError(f"field 'confidence' must be an integer 0..10, got {confidence!r}")
    return BackwardAnswer(
        _str(answer, "followed_in_order"),
        _str(answer, "missed", allow_empty=True),
        decision,
        confidence,
        _str(answer, "reasoning", allow_empty=True),
    )


MAX_DISTANCE_M = 100.0  # a landmark estimated farther than this is not in a house
DIALECTS = ("strict", "full")
# the distances a grammar-constrained server may answer: llama.cpp's schema grammars bound no number,
# so a range is written as the values in it; finer near the audit's 1.5 m threshold, where it matters
GRAMMAR_DISTANCES_M = (0, 0.5, 1, 1.5, 2, 2.5, 3, 3.5, 4, 5, 6, 7, 8, 10, 12, 15, 20, 30, 50, 100)


def _string(full: bool, max_length: int) -> dict[str, Any]:
    return {"type": "string", "maxLength": max_length} if full else {"type": "string"}


def _object(properties: dict[str, Any]) -> dict[str, Any]:
    """Every property required and no others: OpenAI's strict mode needs both, and they hold for all."""
    return {
        "type": "object",
        "properties": properties,
        "required": list(properties),
        "additionalProperties": False,
    }


def answer_schema(stage: str, options: int = 0, dialect: str = "strict") -> dict[str, Any]:
    """The JSON Schema of a stage's answer, for a server that enforces it.

    `options` is the number of candidates (now) or views to caption (describe), so a schema-valid
    choice is always one offered. The `strict` dialect is the subset OpenAI's strict mode accepts (no
    length or numeric bounds); `full` adds them for grammar-constrained servers (llama.cpp), where an
    unbounded string lets a small model ramble until the token limit cuts the JSON.
    """
    if dialect not in DIALECTS:
        raise ValueError(f"unknown schema dialect {dialect!r} ({', '.join(DIALECTS)})")
    full = dialect == "full"
    if stage == "forward":  # the bounds keep the longest answer within the default 512 tokens
        landmarks: dict[str, Any] = {"type": "array", "items": _string(full, 30)}
        subs: dict[str, Any] = {
            "type": "array",
            "items": _object({"text": _string(full, 120), "landmarks": landmarks}),
        }
        if full:
            landmarks["maxItems"] = 3
            subs.update(minItems=1, maxItems=8)
            subs["items"]["properties"]["text"]["minLength"] = 1
        return _object({"sub_instructions": subs})
    if stage == "now":
        if options < 1:
            raise ValueError("a look-now schema needs at least one candidate")
        if not full:
            return _object(
                {
                    "thought": {"type": "string"},
                    "distance_m": {"type": "number"},
                    "choice": {"enum": [*range(options), HERE]},
                    "complete": {"type": "boolean"},
                }
            )

        # a grammar holds what the strict subset cannot: a distance in range, and a stay that completes
        def answer(choice: dict[str, Any], complete: dict[str, Any]) -> dict[str, Any]:
            return _object(
                {
                    "thought": _string(True, 200),
                    "distance_m": {"enum": list(GRAMMAR_DISTANCES_M)},
                    "choice": choice,
                    "complete": complete,
                }
            )

        return {
            "anyOf": [
                answer({"enum": list(range(options))}, {"type": "boolean"}),
                answer({"const": HERE}, {"const": True}),
            ]
        }
    if stage == "backward":
        confidence: dict[str, Any] = {"type": "integer"}
        if full:
            confidence.update(minimum=0, maximum=10)
        return _object(
            {
                "followed_in_order": _string(full, 160),
                "missed": _string(full, 160),
                "decision": {"enum": list(DECISIONS)},
                "confidence": confidence,
                "reasoning": _string(full, 200),
            }
        )
    if stage == "describe":
        if options < 1:
            raise ValueError("a caption schema needs at least one view")
        captions: dict[str, Any] = {"type": "array", "items": _string(full, 200)}
        if full:
            captions.update(minItems=options, maxItems=options)
        return _object({"captions": captions})
    raise ValueError(f"no answer schema for stage {stage!r}")


def parse_captions(answer: dict[str, Any], views: int) -> tuple[str, ...]:
    """One caption per view, in order, whitespace collapsed; an empty one is outside the schema."""
    captions = answer.get("captions")
    if not isinstance(captions, list) or len(captions) != views:
        raise SchemaError(f"field 'captions' must be a list of exactly {views} strings, one per view")
    out = []
    for k, c in enumerate(captions):
        text = " ".join(c.split()) if isinstance(c, str) else ""
        if not text:
            raise SchemaError(f"captions[{k}] must be a non-empty string, got {c!r}")
        out.append(text)
    return tuple(out)

import json

import pytest

from tsnav.kernel.protocol import HERE
from tsnav.llm.schemas import (
    SchemaError,
    answer_schema,
    extract_json,
    parse_backward,
    parse_captions,
    parse_forward,
    parse_now,
)


def test_json_is_found_in_prose_and_fences():
    assert extract_json('Sure! ```json\n{"a": 1}\n``` done') == {"a": 1}
    assert extract_json('Thought: go left. {"choice": 2, "x": {"y": 1}} trailing') == {
        "choice": 2,
        "x": {"y": 1},
    }
    for bad in ("", "no json here", "{broken", "[1, 2]"):
        with pytest.raises(SchemaError):
            extract_json(bad)


def test_forward_answers():
    a = parse_forward({"sub_instructions": [{"text": " Turn left. ", "landmarks": ["hallway", " "]}]})
    assert a.sub_instructions[0].text == "Turn left." and a.sub_instructions[0].landmarks == ("hallway",)
    with pytest.raises(SchemaError, match="non-empty list"):
        parse_forward({"sub_instructions": []})
    with pytest.raises(SchemaError, match=r"\[0\].landmarks"):
        parse_forward({"sub_instructions": [{"text": "go", "landmarks": "door"}]})


@pytest.mark.parametrize(
    ("answer", "message"),
    [
        ({"thought": "", "distance_m": 1.0, "choice": "left", "complete": False}, "choice"),
        ({"thought": "", "distance_m": 1.0, "choice": 4, "complete": False}, r"0\.\.3"),
        ({"thought": "", "distance_m": -2, "choice": 0, "complete": False}, "distance_m"),
        ({"thought": "", "distance_m": 1.0, "choice": 0, "complete": "yes"}, "complete"),
        ({"thought": "", "distance_m": True, "choice": 0, "complete": True}, "distance_m"),
        ({"thought": "", "distance_m": 0.0, "choice": -2, "complete": True}, "choice"),
        ({"thought": "", "distance_m": 0.0, "choice": -1, "complete": False}, "complete: true"),
    ],
)
def test_now_answers_are_checked(answer, message):
    with pytest.raises(SchemaError, match=message):
        parse_now(answer, candidates=4)


def test_now_and_backward_good_answers():
    n = parse_now({"thought": "the sofa is ahead", "distance_m": 2, "choice": 1, "complete": False}, 3)
    assert (n.choice, n.distance_m, n.complete) == (1, 2.0, False)
    here = parse_now({"thought": "at the sofa", "distance_m": 0, "choice": -1, "complete": True}, 3)
    assert (here.choice, here.complete) == (HERE, True)
    b = parse_backward(
        {
            "followed_in_order": "yes",
            "missed": "",
            "decision": "look_around",
            "confidence": 4,
            "reasoning": "r",
        }
    )
    assert b.decision == "look_around" and b.confidence == 4
    with pytest.raises(SchemaError, match="decision"):
        parse_backward(
            {"followed_in_order": "yes", "missed": "", "decision": "fly", "confidence": 4, "reasoning": ""}
        )


@pytest.mark.parametrize("stage", ["forward", "now", "backward", "describe"])
def test_answer_schemas_require_every_property_and_allow_no_other(stage):
    for dialect in ("strict", "full"):
        schema = answer_schema(stage, 3, dialect)
        roots = schema.get("anyOf", [schema])
        objects = [*roots, *(p.get("items", {}) for r in roots for p in r["properties"].values())]
        typed = [o for o in objects if o.get("type") == "object"]
        assert typed, (stage, dialect)  # at least the answer itself is an object to check
        for obj in typed:
            assert obj["additionalProperties"] is False and obj["required"] == list(obj["properties"])
    bounds = ("maxLength", "minimum", "maximum", "minItems", "maxItems")
    assert not any(b in json.dumps(answer_schema(stage, 3, "strict")) for b in bounds)  # OpenAI's subset


def test_the_look_now_schema_offers_only_the_candidates_and_stay():
    assert answer_schema("now", 2)["properties"]["choice"] == {"enum": [0, 1, -1]}
    move, stay = answer_schema("now", 2, "full")["anyOf"]  # a grammar also says a stay completes
    assert move["properties"]["choice"] == {"enum": [0, 1]} and stay["properties"]["complete"] == {
        "const": True
    }
    assert min(move["properties"]["distance_m"]["enum"]) == 0  # llama.cpp grammars bound no number
    with pytest.raises(ValueError, match="at least one candidate"):
        answer_schema("now", 0)


def test_captions_are_one_per_view():
    assert parse_captions({"captions": [" a  red\nsofa ", "a door"]}, 2) == ("a red sofa", "a door")
    with pytest.raises(SchemaError, match="exactly 3"):
        parse_captions({"captions": ["a", "b"]}, 3)
    with pytest.raises(SchemaError, match=r"captions\[1\]"):
        parse_captions({"captions": ["a", " "]}, 2)

import json

import pytest

from tsnav.llm.prompts import PROMPTS, STAGES, load_prompt
from tsnav.llm.schemas import answer_schema

VALUES = {
    "forward": {"instruction": "Go through the door and turn left.", "initial_views": ""},
    "now": {
        "sub_instruction": "Turn left.",
        "landmarks": "door",
        "next_sub_instruction": "Stop.",
        "history": "none",
        "candidates": "0: a doorway into a kitchen 2.1 m ahead",
    },
    "backward": {"finished": "Go through the door.", "current": "Turn left.", "replay": "1. hallway, 2.0 m"},
    "describe": {"count": "2", "views": "View 0: ahead, 1.0 m away\nView 1: left, 2.0 m away"},
}


@pytest.mark.parametrize("stage", PROMPTS)
def test_templates_render_with_their_schema(stage):
    prompt = load_prompt(stage)
    assert prompt.id.startswith(f"{stage}@{prompt.version}:") and len(prompt.digest) == 8
    schema = json.dumps(answer_schema(stage, 2))
    system, user = prompt.render(schema=schema, **VALUES[stage])
    assert schema in system and "JSON" in system
    assert "{" not in user  # every placeholder filled
    assert set(PROMPTS) == {*STAGES, "describe"}


def test_a_missing_value_is_named():
    with pytest.raises(ValueError, match="instruction"):
        load_prompt("forward").render(schema="{}", initial_views="")
    with pytest.raises(ValueError, match="unknown stage"):
        load_prompt("sideways")

import json

import pytest

from tsnav.llm.prompts import PROMPTS, STAGES, load_prompt
from tsnav.llm.schemas import JSON_SCHEMAS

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
}


@pytest.mark.parametrize("stage", STAGES)
def test_templates_render_with_their_schema(stage):
    prompt = load_prompt(stage)
    assert prompt.id.startswith(f"{stage}@{prompt.version}:") and len(prompt.digest) == 8
    system, user = prompt.render(**VALUES[stage])
    assert json.dumps(JSON_SCHEMAS[stage]) in system
    assert "{" not in user.replace(json.dumps(JSON_SCHEMAS[stage]), "")  # every placeholder filled
    assert "JSON" in system


def test_the_caption_template_asks_for_plain_text_without_a_schema():
    prompt = load_prompt("describe")
    assert "describe" in PROMPTS and "describe" not in STAGES
    system, user = prompt.render(heading_word="slightly left", distance="2.4")
    assert "plain text" in system and "no JSON" in system and "{" not in system + user
    assert "slightly left" in user and "2.4 m" in user
    with pytest.raises(ValueError, match="distance"):
        prompt.render(heading_word="ahead")


def test_a_missing_value_is_named():
    with pytest.raises(ValueError, match="instruction"):
        load_prompt("forward").render(initial_views="")
    with pytest.raises(ValueError, match="unknown stage"):
        load_prompt("sideways")

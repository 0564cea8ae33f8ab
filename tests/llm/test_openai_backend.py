"""The `openai` backend against a REAL OpenAI-compatible server (llama.cpp serving Gemma 3 270M, offline),
and its fault handling against the scripted endpoint (conftest.py), which can fail on demand.

The 270M model navigates badly; what is tested is the path: the structured-output mode is probed and
honoured, so every stage's answer is schema-valid and used, tokens are billed, and a recorded call
replays identically with the server gone.
"""

from __future__ import annotations

import json
from dataclasses import replace

import numpy as np
import pytest

from tsnav.llm.cache import ResponseCache
from tsnav.llm.calls import Call, DeadlineExpired, call_stage
from tsnav.llm.client import EndpointError
from tsnav.llm.config import LLMConfig
from tsnav.llm.openai_backend import OpenAIBackend
from tsnav.llm.schemas import BackwardAnswer, ForwardAnswer, NowAnswer, SchemaError
from tsnav.llm.stages import (
    BackwardRequest,
    Candidate,
    ForwardRequest,
    NowRequest,
    ReplayStep,
    SeenObject,
)
from tsnav.ops.local import free_port

CANDIDATES = (
    Candidate(
        0,
        -1.2,
        "left",
        2.4,
        "a hallway with a white door at its end",
        (SeenObject("white door", -1.1, 3.5),),
        "bedroom",
        "hallway",
    ),
    Candidate(1, 0.1, "ahead", 1.8, "a bed with a blue blanket", (SeenObject("bed", 0.0, 1.5),), "bedroom"),
    Candidate(2, 2.5, "behind right", 2.0, "a window and a desk", (), "bedroom"),
)
FORWARD = ForwardRequest("Walk out of the bedroom and turn left. Stop next to the white fridge.")
NOW = NowRequest(
    "Walk out of the bedroom.", ("bedroom",), CANDIDATES, ("started in the bedroom",), "Turn left."
)
BACKWARD = BackwardRequest(
    ("Walk out of the bedroom.",),
    "Turn left.",
    ("hallway",),
    (
        ReplayStep("a hallway with a white door", "bedroom", 2.4, -70.0, ("white door",)),
        ReplayStep("a long hallway", "hallway", 1.9, -85.0),
    ),
)
GOOD_NOW = '{"thought": "out", "distance_m": 2, "choice": 0, "complete": false}'


def backend(
    url: str, model: str = "gemma-3-270m", cache: ResponseCache | None = None, **llm
) -> OpenAIBackend:
    cfg = LLMConfig(model=model, base_url=url, max_tokens=200, backoff_s=0.01, **llm)
    return OpenAIBackend(cfg, cache)


# -- the real server ---------------------------------------------------------------------------------


@pytest.mark.slow
def test_every_stage_answers_in_schema_through_the_probed_mode(llama_server):
    real = backend(llama_server.url, llama_server.model)
    assert real.preflight()["structured"] == "json_object"  # llama-cpp-python: schema-constrained JSON
    view = np.full((64, 64, 3), 120, np.uint8)
    asks = {
        "forward": (lambda call: real.forward(FORWARD, call), ForwardAnswer),
        "now": (lambda call: real.now(NOW, call), NowAnswer),
        "backward": (lambda call: real.backward(BACKWARD, call), BackwardAnswer),
        "describe": (
            lambda call: real.describe([(view, "ahead", 1.5), (view, "left", 2.0)], call, 40),
            tuple,
        ),
    }
    for stage, (ask, kind) in asks.items():
        answer, record = call_stage(
            stage, real, ask, lambda error, s=stage: pytest.fail(f"{s} fell back: {error}")
        )
        assert isinstance(answer, kind)
        assert record["structured"] == "json_object" and not record["fallback"]
        assert record["model_calls"] in (1, 2) and record["input_tokens"] > 0 and record["output_tokens"] > 0
        assert record["cost_usd"] is None  # the local model has no price in [llm.prices]
    assert len(answer) == 2 and all(answer)


@pytest.mark.slow
def test_a_recorded_call_replays_identically_without_the_server(llama_server, tmp_path):
    recorder = backend(llama_server.url, llama_server.model, ResponseCache(tmp_path, "record"))
    first, record = call_stage("now", recorder, lambda call: recorder.now(NOW, call), lambda e: e)
    assert record["model_calls"] >= 1
    nobody = f"http://127.0.0.1:{free_port()}/v1"  # nothing listens here: the probe must be replayed too
    replayer = backend(nobody, llama_server.model, ResponseCache(tmp_path, "replay"))
    again, replayed = call_stage("now", replayer, lambda call: replayer.now(NOW, call), lambda e: e)
    assert again == first and replayed["model_calls"] == 0 and replayed["cache_hits"] == record["model_calls"]
    assert (replayed["input_tokens"], replayed["output_tokens"]) == (
        record["input_tokens"],
        record["output_tokens"],
    )


# -- the scripted endpoint: structured modes, retries, faults ---------------------------------------


def test_auto_probes_once_and_falls_to_the_mode_the_server_honours(scripted, tmp_path):
    refused = scripted.Reply(500, {"error": {"message": "Input should be 'text' or 'json_object'"}})
    scripted.script(refused, '{"ok": true}', GOOD_NOW, GOOD_NOW)
    b = backend(scripted.url, cache=ResponseCache(tmp_path, "record"))
    assert b.now(NOW, Call()) == NowAnswer("out", 2.0, 0, False)
    b.now(replace(NOW, history=()), Call())
    formats = [r.get("response_format", {}).get("type") for r in scripted.requests]
    assert formats == ["json_schema", "json_object", "json_object", "json_object"]  # probed once
    move, stay = scripted.requests[2]["response_format"]["schema"]["anyOf"]
    assert move["properties"]["choice"] == {"enum": [0, 1, 2]}  # only the offered candidates
    assert (stay["properties"]["choice"], stay["properties"]["complete"]) == ({"const": -1}, {"const": True})
    assert move["properties"]["thought"]["maxLength"] == 200 and move["additionalProperties"] is False
    replayed = backend(f"http://127.0.0.1:{free_port()}/v1", cache=ResponseCache(tmp_path, "replay"))
    assert replayed.preflight() == {"model": "gemma-3-270m", "structured": "json_object", "replay": True}


def test_strict_json_schema_is_sent_as_openai_wants_it(scripted):
    scripted.script(
        '{"decision": "stay", "confidence": 4, "followed_in_order": "yes", "missed": "", '
        '"reasoning": "close"}'
    )
    b = backend(scripted.url, structured="json_schema")
    assert b.backward(BACKWARD, Call()).decision == "stay"
    fmt = scripted.requests[0]["response_format"]
    assert fmt["type"] == "json_schema" and fmt["json_schema"]["strict"] is True
    schema = fmt["json_schema"]["schema"]
    assert set(schema["required"]) == set(schema["properties"]) and schema["additionalProperties"] is False
    assert "maxLength" not in json.dumps(schema) and "maximum" not in json.dumps(schema)  # strict subset


def test_an_answer_failing_the_semantic_checks_is_retried_once_quoting_the_error(scripted):
    stay_undone = '{"thought": "here", "distance_m": 0, "choice": -1, "complete": false}'
    scripted.script(stay_undone, f"Sure! ```json\n{GOOD_NOW}\n```")
    b = backend(scripted.url, structured="off", prices={"gemma-3-270m": [10.0, 30.0]})
    call = Call()
    assert b.now(NOW, call) == NowAnswer("out", 2.0, 0, False)
    retry = scripted.requests[1]["messages"]
    assert retry[-2] == {"role": "assistant", "content": stay_undone}
    assert retry[-1]["content"].startswith("Your answer was invalid: choice -1 (stay where the agent stands)")
    assert "response_format" not in scripted.requests[0]  # off: the schema is in the prompt only
    assert (call.model_calls, call.input_tokens, call.output_tokens) == (2, 200, 40)
    assert call.cost_usd == pytest.approx((200 * 10.0 + 40 * 30.0) / 1e6)


def test_two_bad_answers_raise_schema_error_for_the_fallback(scripted):
    scripted.script("I think left.", '{"decision": "maybe"}')
    with pytest.raises(SchemaError, match="decision"):
        backend(scripted.url, structured="off").backward(BACKWARD, Call())
    assert len(scripted.requests) == 2


def test_429_waits_its_retry_after_and_5xx_and_bad_bodies_are_retried(scripted):
    waits: list[float] = []
    scripted.script(
        scripted.Reply(429, {"error": {"message": "slow down"}}, {"Retry-After": "0.2"}),
        scripted.Reply(503, {"error": {"message": "overloaded"}}),
        scripted.Reply(200, "this is not json"),
        scripted.Reply(200, json.dumps(scripted.completion(GOOD_NOW).body), truncate=True),
        GOOD_NOW,
    )
    b = backend(scripted.url, structured="off", attempts=5)
    b.endpoint.sleep = waits.append
    call = Call()
    assert b.now(NOW, call).choice == 0
    assert call.tries == 5 and call.model_calls == 1
    assert waits[0] == pytest.approx(0.2)  # the server's Retry-After, not the back-off
    assert waits[1:] == pytest.approx([0.02, 0.04, 0.08])  # the back-off, doubling


def test_retries_stop_at_the_attempts_and_name_the_last_failure(scripted):
    scripted.script(*[scripted.Reply(500, {"error": {"message": "boom"}})] * 3)
    b = backend(scripted.url, structured="off")
    b.endpoint.sleep = lambda s: None
    with pytest.raises(RuntimeError, match=r"now: 3 attempt\(s\) failed, the last: server error \(500\)"):
        b.now(NOW, Call())


def test_a_call_never_outlives_its_deadline(scripted):
    scripted.script(scripted.Reply(200, scripted.completion(GOOD_NOW).body, delay_s=3.0), GOOD_NOW)
    b = backend(scripted.url, structured="off", attempts=3)
    import time

    call = Call(deadline=time.monotonic() + 1.5)
    with pytest.raises(DeadlineExpired, match="its deadline came"):
        b.now(NOW, call)
    assert call.tries == 1  # the first try was cut at the deadline; no second one started
    _, record = call_stage("now", b, lambda c: b.now(NOW, c), lambda e: "fallback", deadline=time.monotonic())
    assert record["fallback"] and record["timed_out"]


@pytest.mark.parametrize(
    ("status", "message"),
    [(401, "refused the API key \\(401\\): set the key in \\$OPENAI_API_KEY"), (404, "not found \\(404\\)")],
)
def test_a_wrong_key_or_model_is_final_at_once(scripted, status, message):
    scripted.script(scripted.Reply(status, {"error": {"message": "no"}}))
    with pytest.raises(EndpointError, match=message):
        backend(scripted.url, structured="off").now(NOW, Call())
    assert len(scripted.requests) == 1


def test_an_unreachable_endpoint_fails_the_preflight_in_one_line():
    nobody = f"http://127.0.0.1:{free_port()}/v1"
    with pytest.raises(EndpointError, match=f"model 'gemma-3-270m' at {nobody} cannot be reached"):
        backend(nobody).preflight()


def test_views_go_as_image_parts_of_one_message_and_captions_come_from_one_call(scripted):
    image = np.zeros((480, 640, 3), np.uint8)
    cands = tuple(Candidate(k, 0.0, "ahead", 1.0, f"view {k}", image=image) for k in range(3))
    scripted.script(GOOD_NOW, GOOD_NOW, '{"captions": ["a red sofa", "a door", "a sink"]}')
    backend(scripted.url, structured="off").now(replace(NOW, candidates=cands), Call())
    assert isinstance(scripted.requests[0]["messages"][1]["content"], str)  # text-only by default
    with_images = backend(scripted.url, structured="off", images=True, image_size=64)
    with_images.now(replace(NOW, candidates=cands), Call())
    parts = scripted.requests[1]["messages"][1]["content"]
    images = [p for p in parts if p["type"] == "image_url"]
    assert len(images) == 3 and images[0]["image_url"]["url"].startswith("data:image/jpeg;base64,")
    call = Call()
    captions = with_images.describe(
        [(image, "ahead", 1.0), (image, "left", 2.0), (image, "right", 3.0)], call
    )
    assert captions == ("a red sofa", "a door", "a sink") and call.model_calls == 1
    parts = scripted.requests[2]["messages"][1]["content"]
    assert [p["type"] for p in parts].count("image_url") == 3
    assert "View 1: left, 2.0 m away" in parts[0]["text"]


def test_the_model_comes_from_the_environment(monkeypatch):
    monkeypatch.delenv("TSNAV_OPENAI_MODEL", raising=False)
    with pytest.raises(ValueError, match="TSNAV_OPENAI_MODEL"):
        OpenAIBackend(LLMConfig())
    monkeypatch.setenv("TSNAV_OPENAI_MODEL", "from-env")
    assert OpenAIBackend(LLMConfig()).model == "from-env"

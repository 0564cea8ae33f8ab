"""The `openai` backend against a REAL OpenAI-compatible server: llama.cpp serving Gemma 3 270M offline.

The 270M model is weak and often answers outside the schema, so the tests check the contract, not the
content: every stage returns a schema-valid answer or raises SchemaError after exactly one retry, the
tokens are recorded, the planner core never crashes, and a recorded call replays identically with the
server gone. The fast tests at the end drive the same code with a tiny fake client (no server).
"""

from __future__ import annotations

import os
from types import SimpleNamespace

import numpy as np
import pytest

from tsnav.local import free_port
from tsnav.services.planner import core
from tsnav.llm.stages import (
    BackwardRequest,
    Candidate,
    ForwardRequest,
    NowRequest,
    ReplayStep,
    SeenObject,
)
from tsnav.llm.cache import ResponseCache
from tsnav.llm.schemas import BackwardAnswer, ForwardAnswer, NowAnswer, SchemaError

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
    "Walk out of the bedroom.",
    ("bedroom",),
    CANDIDATES,
    ("started in the bedroom",),
    "Turn left.",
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
NOW_MSG = {
    "sub_instruction": NOW.sub_instruction,
    "landmarks": list(NOW.landmarks),
    "candidates": [
        {"index": c.index, "heading": c.heading, "heading_word": c.heading_word, "distance": c.distance}
        | {"description": c.description}
        for c in CANDIDATES
    ],
}


def make(server, url: str | None = None, **kw):
    """A backend for the `llama_server` fixture's model, at its URL unless another is given."""
    from tsnav.llm.openai_backend import OpenAIBackend

    return OpenAIBackend(
        server.model, url or server.url, "sk-local", max_tokens=200, temperature=0.0, seed=7, timeout=60, **kw
    )


def outcome(run):
    try:
        return ("answer", run())
    except SchemaError as exc:
        return ("schema_error", str(exc))


@pytest.mark.slow
@pytest.mark.parametrize(
    ("stage", "request_", "kind"),
    [("forward", FORWARD, ForwardAnswer), ("now", NOW, NowAnswer), ("backward", BACKWARD, BackwardAnswer)],
)
def test_each_stage_answers_in_schema_or_raises_after_one_retry(llama_server, stage, request_, kind):
    backend = make(llama_server)
    result, value = outcome(lambda: getattr(backend, stage)(request_))
    if result == "answer":
        assert isinstance(value, kind) and backend.last_calls in (1, 2)
        if stage == "now":
            assert 0 <= value.choice < len(CANDIDATES)
    else:
        assert backend.last_calls == 2  # the first answer, then exactly one retry
    assert backend.calls == backend.last_calls
    assert backend.last_input_tokens > 0 and backend.last_output_tokens > 0
    assert backend.prompt_id(stage).startswith(f"{stage}@")


@pytest.mark.slow
def test_the_planner_core_never_crashes_on_the_real_model(llama_server, monkeypatch):
    backend = make(llama_server)
    monkeypatch.setattr(core, "make_backend", lambda name, llm=None: backend)
    planner, judge = core.Planner(), core.Judge()
    fwd = planner.forward({"instruction": FORWARD.instruction})
    assert fwd["sub_instructions"] and all(isinstance(s["text"], str) for s in fwd["sub_instructions"])
    now = planner.now(NOW_MSG)
    assert 0 <= now["choice"] < len(CANDIDATES) and isinstance(now["complete"], bool)
    back = judge.backward(
        {"finished": list(BACKWARD.finished), "current": "Turn left.", "replay": [{"seen": "a hallway"}]}
    )
    assert back["decision"] in ("continue", "stay", "backtrack", "look_around")
    for reply, stage in ((fwd, "forward"), (now, "now"), (back, "backward")):
        call = reply["call"]
        assert (
            call["backend"] == "openai"
            and call["model"] == llama_server.model
            and call["prompt"].startswith(stage)
        )
        assert call["fallback"] in (True, False) and (call["error"] is None) == (not call["fallback"])
        assert call["input_tokens"] > 0


@pytest.mark.slow
def test_a_recorded_call_replays_identically_without_the_server(llama_server, tmp_path):
    recorder = make(llama_server, cache=ResponseCache(tmp_path, "record"))
    first = outcome(lambda: recorder.now(NOW))
    assert recorder.calls in (1, 2)
    closed = f"http://127.0.0.1:{free_port()}/v1"  # nothing listens there
    replayer = make(llama_server, closed, cache=ResponseCache(tmp_path, "replay"), max_retries=0)
    assert outcome(lambda: replayer.now(NOW)) == first
    assert replayer.calls == 0
    assert (replayer.last_input_tokens, replayer.last_output_tokens) == (
        recorder.last_input_tokens,
        recorder.last_output_tokens,
    )


# -- fast: the same backend with a tiny fake client, no server --------------------------------------


class FakeClient:
    """Answers the queued texts in turn and keeps every request (a stand-in for the endpoint)."""

    def __init__(self, *texts, reject_json=False):
        self.texts = list(texts)
        self.requests = []
        self.reject_json = reject_json
        self.chat = SimpleNamespace(completions=SimpleNamespace(create=self.create))

    def create(self, **kwargs):
        import openai

        self.requests.append(kwargs)
        if self.reject_json and "response_format" in kwargs:
            # built without an HTTP response: the SDK's http library differs between versions
            error = openai.BadRequestError.__new__(openai.BadRequestError)
            Exception.__init__(error, "response_format is not supported")
            raise error
        usage = SimpleNamespace(prompt_tokens=100, completion_tokens=20)
        message = SimpleNamespace(content=self.texts.pop(0))
        return SimpleNamespace(choices=[SimpleNamespace(message=message)], usage=usage)


def fake(client, **kw):
    pytest.importorskip("openai")
    from tsnav.llm.openai_backend import OpenAIBackend

    return OpenAIBackend("fake-model", client=client, **kw)


def test_a_bad_answer_is_retried_once_with_the_error_shown():
    good = '{"thought": "out", "distance_m": 2, "choice": 0, "complete": false}'
    client = FakeClient('{"choice": "left"}', f"Sure! ```json\n{good}\n```")
    backend = fake(client, prices={"fake-model": (0.01, 0.03)})
    assert backend.now(NOW) == NowAnswer("out", 2.0, 0, False)
    retry = client.requests[1]["messages"]
    assert retry[-2] == {"role": "assistant", "content": '{"choice": "left"}'}
    assert retry[-1]["content"].startswith("Your answer was invalid: field 'choice' must be an integer 0..2")
    assert client.requests[0]["response_format"] == {"type": "json_object"}
    assert (backend.last_calls, backend.last_input_tokens, backend.last_output_tokens) == (2, 200, 40)
    assert backend.last_cost_usd == pytest.approx(0.2 * 0.01 + 0.04 * 0.03)
    user = client.requests[0]["messages"][1]["content"]
    assert "0: left (-69°), 2.4 m away: a hallway with a white door" in user and "white door (3.5 m" in user


def test_two_bad_answers_raise_schema_error_for_the_core_fallback():
    client = FakeClient("I think left.", '{"decision": "maybe"}')
    backend = fake(client)
    with pytest.raises(SchemaError, match="decision"):
        backend.backward(BACKWARD)
    assert backend.last_calls == 2 and len(client.requests) == 2


def test_a_server_rejecting_json_mode_falls_back_to_plain_text_once():
    answer = '{"sub_instructions": [{"text": "Walk out.", "landmarks": ["bedroom"]}]}'
    client = FakeClient(answer, answer, reject_json=True)
    backend = fake(client)
    assert backend.forward(FORWARD).sub_instructions[0].landmarks == ("bedroom",)
    assert backend.forward(FORWARD).sub_instructions[0].text == "Walk out."
    assert ["response_format" in r for r in client.requests] == [True, False, False]


def test_images_are_sent_as_jpeg_data_urls_only_when_asked():
    image = np.zeros((480, 640, 3), np.uint8)
    image[..., 0] = 255
    cands = tuple(Candidate(k, 0.0, "ahead", 1.0, f"view {k}", image=image if k else None) for k in range(2))
    req = NowRequest("Go ahead.", (), cands)
    good = '{"thought": "", "distance_m": 1, "choice": 1, "complete": true}'
    client = FakeClient(good, good)
    fake(client).now(req)
    assert isinstance(client.requests[0]["messages"][1]["content"], str)  # text-only by default
    fake(client, images=True, image_size=64, image_detail="low").now(req)
    content = client.requests[1]["messages"][1]["content"]
    images = [p for p in content if p["type"] == "image_url"]
    assert len(images) == 1 and images[0]["image_url"]["detail"] == "low"
    assert images[0]["image_url"]["url"].startswith("data:image/jpeg;base64,")


def test_the_model_comes_from_the_environment(monkeypatch):
    monkeypatch.delenv("TSNAV_OPENAI_MODEL", raising=False)
    pytest.importorskip("openai")
    from tsnav.llm.openai_backend import OpenAIBackend

    with pytest.raises(ValueError, match="TSNAV_OPENAI_MODEL"):
        OpenAIBackend(client=FakeClient())
    monkeypatch.setenv("TSNAV_OPENAI_MODEL", "from-env")
    assert OpenAIBackend(client=FakeClient()).model == "from-env"
    assert os.environ["TSNAV_OPENAI_MODEL"] == "from-env"


def test_a_caption_is_plain_text_with_the_view_as_a_data_url():
    view = np.full((224, 224, 3), 90, np.uint8)
    client = FakeClient("  A white fridge\n and a doorway  into a kitchen. ", "", "a sofa")
    backend = fake(client, images=True, image_size=64, image_detail="high")
    assert backend.describe(view, "slightly left", 2.43, max_tokens=40) == (
        "A white fridge and a doorway into a kitchen."
    )
    sent = client.requests[0]
    assert "response_format" not in sent and sent["max_tokens"] == 40  # never JSON mode for a caption
    text, image = sent["messages"][1]["content"]
    assert "slightly left" in text["text"] and "2.4 m" in text["text"]
    assert image["image_url"]["detail"] == "high"
    assert image["image_url"]["url"].startswith("data:image/jpeg;base64,")
    assert (backend.last_calls, backend.last_input_tokens, backend.last_output_tokens) == (1, 100, 20)
    assert backend.prompt_id("describe").startswith("describe@")
    with pytest.raises(SchemaError, match="caption is empty"):
        backend.describe(view, "ahead", 1.0)
    assert fake(client).describe(view, "ahead", 1.0) == "a sofa"
    assert isinstance(client.requests[2]["messages"][1]["content"], str)  # text only unless images is on
    assert client.requests[2]["max_tokens"] == 512  # the backend's own limit by default

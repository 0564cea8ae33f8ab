"""The `mllm` describer: captions of candidate views through the OpenAI-compatible backend.

The slow tests talk to a REAL llama.cpp server with Gemma 3 270M (the `llama_server` fixture). The model
is text-only, so a request with an image may be answered (the image ignored) or refused; either way the
contract holds: a caption becomes the description, a failed one keeps the semantic description and says
why in `caption_error`. A dead endpoint (a free port nobody listens on) degrades without a server.
"""

from __future__ import annotations

import dataclasses
import json
import time

import pytest

from tsnav import protocol
from tsnav.bus import request
from tsnav.local import free_port
from tsnav.services.perception.config import PerceptionConfig
from tsnav.services.perception.core import Perception
from tsnav.llm.cache import ResponseCache
from tsnav.services.planner.config import LLMConfig

GEOMETRIC = PerceptionConfig(predictor="geometric")  # no weights to load; the same candidates every time
MLLM = PerceptionConfig(predictor="geometric", describer="mllm", caption_max_tokens=24)
SEMANTIC_FIELDS = ("room", "leads_to", "objects")


def dead_endpoint() -> str:
    return f"http://127.0.0.1:{free_port()}/v1"


def without_segmentation(panorama: dict) -> dict:
    return {k: v for k, v in panorama.items() if k not in ("objects", "rooms", "labels")}


@pytest.fixture(scope="module")
def semantic(observation) -> list[dict]:
    return Perception(GEOMETRIC).candidates({"panorama": observation["panorama"]})["candidates"]


def recorded_texts(cache_dir, model: str) -> list[str]:
    """The raw caption texts a `record` cache stored, in call order (cache.py's JSON-lines store)."""
    path = ResponseCache(cache_dir).path("openai", model)
    lines = path.read_text().splitlines() if path.exists() else []  # nothing is stored for refused calls
    return [" ".join(json.loads(line)["response"]["text"].split()) for line in lines]


def test_a_dead_endpoint_degrades_every_caption_quickly(observation, semantic):
    llm = LLMConfig(model="any-model", base_url=dead_endpoint(), timeout_s=2.0, max_retries=0)
    perception = Perception(MLLM, llm)
    t = time.monotonic()
    out = perception.candidates({"panorama": observation["panorama"]})
    assert time.monotonic() - t < 10
    assert out["describer"] == "mllm" and len(out["candidates"]) == len(semantic) >= 1
    first, *rest = out["candidates"]
    assert first["caption_error"].startswith("RuntimeError: the model endpoint failed")
    call = first["caption_call"]
    assert call["stage"] == "describe" and call["fallback"] is True and call["model"] == "any-model"
    for got in rest:  # the endpoint is not asked again within the request
        assert got["caption_error"].startswith("skipped: an earlier caption") and "caption_call" not in got
    for got, sem in zip(out["candidates"], semantic, strict=True):
        assert got["description"] == sem["description"] and got["description"]
        assert {k: got[k] for k in SEMANTIC_FIELDS} == {k: sem[k] for k in SEMANTIC_FIELDS}
    # without segmentation there is nothing to fall back on: an empty description, still marked
    bare = perception.candidates({"panorama": without_segmentation(observation["panorama"])})
    for got in bare["candidates"]:
        assert got["description"] == "" and got["caption_error"]
        assert not set(SEMANTIC_FIELDS) & set(got)


def test_a_missing_model_refuses_to_start_or_is_a_bad_request(observation, monkeypatch):
    monkeypatch.delenv("TSNAV_OPENAI_MODEL", raising=False)
    with pytest.raises(ValueError, match="needs a model"):
        Perception(MLLM, LLMConfig(base_url=dead_endpoint()))
    with pytest.raises(protocol.ProtocolError, match="mllm describer cannot run") as err:
        Perception(GEOMETRIC).candidates({"panorama": observation["panorama"], "describer": "mllm"})
    assert err.value.code == protocol.BAD_REQUEST


def real(server, cache_dir, mode: str = "record", **kw) -> LLMConfig:
    return LLMConfig(
        model=server.model,
        base_url=server.url,
        timeout_s=60.0,
        max_retries=0,
        cache=mode,
        cache_dir=str(cache_dir),
        **kw,
    )


@pytest.mark.slow
def test_the_servers_caption_is_the_description_and_replays_offline(
    llama_server, observation, semantic, tmp_path
):
    out = Perception(MLLM, real(llama_server, tmp_path)).candidates({"panorama": observation["panorama"]})
    cands = out["candidates"]
    assert [c.get("caption_error") for c in cands] == [None] * len(cands)
    assert [c["description"] for c in cands] == recorded_texts(tmp_path, llama_server.model)
    for got, sem in zip(cands, semantic, strict=True):
        assert got["description"] and got["description"] != sem["description"]
        assert {k: got[k] for k in SEMANTIC_FIELDS} == {k: sem[k] for k in SEMANTIC_FIELDS}
        call = got["caption_call"]
        assert call["prompt"].startswith("describe@") and call["fallback"] is False
        assert call["input_tokens"] > 0 and 0 < call["output_tokens"] <= MLLM.caption_max_tokens
    # the recorded captions come back with the server out of reach and no model call
    offline = dataclasses.replace(real(llama_server, tmp_path, "replay"), base_url=dead_endpoint())
    replayer = Perception(MLLM, offline)
    again = replayer.candidates({"panorama": observation["panorama"]})["candidates"]
    assert [c["description"] for c in again] == [c["description"] for c in cands]
    assert replayer.captioner.calls == 0


@pytest.mark.slow
def test_with_images_a_caption_or_the_semantic_fallback(llama_server, observation, semantic, tmp_path):
    llm = real(llama_server, tmp_path, images=True, image_size=128)
    cands = Perception(MLLM, llm).candidates({"panorama": observation["panorama"]})["candidates"]
    answered = [c for c in cands if "caption_error" not in c]
    assert [c["description"] for c in answered] == recorded_texts(tmp_path, llama_server.model)
    for got, sem in zip(cands, semantic, strict=True):
        if "caption_error" in got:  # the server refused the image: the semantic description stays
            assert got["description"] == sem["description"] and got["caption_call"]["fallback"] is True
        else:
            assert got["description"] and got["caption_call"]["input_tokens"] > 0
        assert {k: got[k] for k in SEMANTIC_FIELDS} == {k: sem[k] for k in SEMANTIC_FIELDS}


@pytest.mark.slow
def test_the_service_reads_llm_and_stays_up_when_the_endpoint_is_dead(bus_system, observation, semantic):
    args = [
        "--set",
        "perception.predictor=geometric",
        "--set",
        "perception.describer=mllm",
        "--set",
        "llm.model=any-model",
        "--set",
        f"llm.base_url={dead_endpoint()}",
        "--set",
        "llm.max_retries=0",
        "--set",
        "llm.timeout_s=2",
    ]
    system = bus_system([("perception", args)], "pm")
    key = protocol.service_key(system.namespace, "perception", "candidates")
    for _ in range(2):  # the service keeps serving after degraded answers
        out = request(system.session, key, 30, panorama=observation["panorama"])
        assert out["describer"] == "mllm"
        assert [c["description"] for c in out["candidates"]] == [c["description"] for c in semantic]
        assert all(c["caption_error"] for c in out["candidates"])

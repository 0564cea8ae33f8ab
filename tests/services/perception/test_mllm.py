"""The `mllm` describer: one call per step captions every candidate view, through the OpenAI-compatible
backend.

The slow tests talk to a REAL llama.cpp server with Gemma 3 270M (the `llama_server` fixture), in its
schema-constrained JSON mode: a caption per view becomes the description. A failed call keeps the
semantic descriptions and says why in `caption_error`. A dead endpoint (a free port nobody listens on)
degrades without a server.
"""

from __future__ import annotations

import dataclasses

import pytest

from tsnav.kernel import protocol
from tsnav.kernel.bus import request
from tsnav.llm.config import LLMConfig
from tsnav.ops.local import free_port
from tsnav.services.perception.config import PerceptionConfig
from tsnav.services.perception.core import Perception

# no weights to load; the same candidates every time; the semantic text the mllm describer falls back on
GEOMETRIC = PerceptionConfig(predictor="geometric", describer="semantic")
MLLM = PerceptionConfig(predictor="geometric", describer="mllm", caption_max_tokens=24)
SEMANTIC_FIELDS = ("room", "leads_to", "objects")


def dead_endpoint() -> str:
    return f"http://127.0.0.1:{free_port()}/v1"


def without_segmentation(panorama: dict) -> dict:
    return {k: v for k, v in panorama.items() if k not in ("objects", "rooms", "labels")}


@pytest.fixture(scope="module")
def semantic(observation) -> list[dict]:
    return Perception(GEOMETRIC).candidates({"panorama": observation["panorama"]})["candidates"]


def test_a_dead_endpoint_degrades_every_caption_in_one_failed_call(observation, semantic):
    llm = LLMConfig(model="any-model", base_url=dead_endpoint(), attempts=1)
    perception = Perception(MLLM, llm)
    out = perception.candidates({"panorama": observation["panorama"]})
    assert out["describer"] == "mllm" and len(out["candidates"]) == len(semantic) >= 1
    call = out["caption_call"]
    assert call["stage"] == "describe" and call["fallback"] is True and call["model"] == "any-model"
    assert "cannot be reached" in call["error"]
    assert all(c["caption_error"] == call["error"] for c in out["candidates"])
    for got, sem in zip(out["candidates"], semantic, strict=True):
        assert got["description"] == sem["description"] and got["description"]
        assert {k: got[k] for k in SEMANTIC_FIELDS} == {k: sem[k] for k in SEMANTIC_FIELDS}
    # without segmentation there is nothing to fall back on: an empty description, still marked
    bare = perception.candidates({"panorama": without_segmentation(observation["panorama"])})
    assert len(bare["candidates"]) == len(semantic)  # the same ways, only undescribed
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
    return LLMConfig(model=server.model, base_url=server.url, cache=mode, cache_dir=str(cache_dir), **kw)


@pytest.mark.slow
def test_one_call_captions_every_view_and_replays_offline(llama_server, observation, semantic, tmp_path):
    out = Perception(MLLM, real(llama_server, tmp_path)).candidates({"panorama": observation["panorama"]})
    cands, call = out["candidates"], out["caption_call"]
    assert call["prompt"].startswith("describe@") and not call["fallback"] and call["model_calls"] == 1
    assert call["structured"] == "json_object" and call["input_tokens"] > 0
    assert len(cands) == len(semantic) >= 1
    assert [c.get("caption_error") for c in cands] == [None] * len(cands)
    for got, sem in zip(cands, semantic, strict=True):
        assert got["description"] and got["description"] != sem["description"]
        assert {k: got[k] for k in SEMANTIC_FIELDS} == {k: sem[k] for k in SEMANTIC_FIELDS}
    # the recorded captions come back with the server out of reach and no model call
    offline = dataclasses.replace(real(llama_server, tmp_path, "replay"), base_url=dead_endpoint())
    again = Perception(MLLM, offline).candidates({"panorama": observation["panorama"]})
    assert [c["description"] for c in again["candidates"]] == [c["description"] for c in cands]
    assert again["caption_call"]["model_calls"] == 0 and again["caption_call"]["cache_hits"] == 1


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
        "llm.attempts=1",
    ]
    system = bus_system([("perception", args)], "pm")
    key = protocol.service_key(system.namespace, "perception", "candidates")
    for _ in range(2):  # the service keeps serving after degraded answers
        out = request(system.session, key, 30, panorama=observation["panorama"])
        assert out["describer"] == "mllm"
        assert [c["description"] for c in out["candidates"]] == [c["description"] for c in semantic]
        assert out["candidates"] and all(c["caption_error"] for c in out["candidates"])

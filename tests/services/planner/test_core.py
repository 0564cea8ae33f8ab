"""The planner core: request checks, call records, and the fallbacks when a backend fails."""

from __future__ import annotations

import numpy as np
import pytest

from tsnav.kernel import protocol
from tsnav.llm.config import LLMConfig
from tsnav.llm.schemas import NowAnswer, SchemaError
from tsnav.llm.stages import Backend, make_backend
from tsnav.services.planner import core


class BrokenBackend(Backend):
    """A test double for a model that answers garbage on every stage (what a weak LLM can do)."""

    name = "broken"

    def forward(self, request, call):
        raise SchemaError("the answer contains no JSON object")

    def now(self, request, call):
        raise SchemaError("field 'choice' must be an integer 0..2, got 'left'")

    def backward(self, request, call):
        raise SchemaError(
            "field 'decision' must be one of continue, stay, backtrack, look_around, got 'maybe'"
        )


def candidates(n=3):
    return [
        {"index": k, "heading": h, "distance": 2.0, "description": f"candidate {k}", "heading_word": "x"}
        for k, h in zip(range(n), [-1.2, 0.1, 2.5], strict=False)
    ]


@pytest.fixture
def broken(monkeypatch):
    monkeypatch.setattr(core, "make_backend", lambda name, llm=None: BrokenBackend())


def test_failing_backends_get_deterministic_fallbacks(broken):
    planner = core.Planner()
    fwd = planner.forward({"instruction": "Walk out of the bedroom and turn left. Stop next to the fridge."})
    assert fwd["call"]["fallback"] and "no JSON" in fwd["call"]["error"]
    assert len(fwd["sub_instructions"]) >= 2  # the rules decomposition
    now = planner.now({"sub_instruction": "Turn left.", "landmarks": [], "candidates": candidates()})
    assert now["choice"] == 1 and now["complete"] is False and now["call"]["fallback"]  # most straight ahead
    again = core.Planner().now({"sub_instruction": "Turn left.", "landmarks": [], "candidates": candidates()})
    assert {k: v for k, v in again.items() if k != "call"} == {k: v for k, v in now.items() if k != "call"}


@pytest.mark.parametrize(
    ("stage", "msg", "code", "message"),
    [
        ("forward", {"instruction": "   "}, protocol.BAD_REQUEST, "empty"),
        ("forward", {"instruction": "go " * 5001}, protocol.BAD_REQUEST, "5001 words"),
        ("forward", {}, protocol.MALFORMED, "instruction"),
        ("now", {"sub_instruction": "go", "candidates": []}, protocol.BAD_REQUEST, "no candidates"),
        (
            "now",
            {"sub_instruction": "go", "candidates": candidates(1) * 40},
            protocol.BAD_REQUEST,
            "40 candidates",
        ),
        (
            "now",
            {"sub_instruction": "go", "candidates": [{"heading": "left"}]},
            protocol.MALFORMED,
            "heading",
        ),
        (
            "now",
            {"sub_instruction": "go", "candidates": candidates(), "history": "went left"},
            protocol.MALFORMED,
            "history",
        ),
        (
            "now",
            {
                "sub_instruction": "go",
                "candidates": [dict(candidates(1)[0], view=np.zeros((4, 4), np.uint8))],
            },
            protocol.MALFORMED,
            "view",
        ),
    ],
)
def test_bad_requests_are_named(broken, stage, msg, code, message):
    with pytest.raises(protocol.ProtocolError, match=message) as err:
        getattr(core.Planner(), stage)(msg)
    assert err.value.code == code


def _with(k: int, **change):
    cands = candidates()
    cands[k] = {**cands[k], **change}
    return cands


@pytest.mark.parametrize(
    ("cands", "message"),
    [
        (_with(0, heading=float("nan")), "'heading' is nan"),
        (_with(1, heading=float("inf")), "'heading' is inf"),
        (_with(1, distance=float("inf")), "'distance' is inf"),
        (_with(1, distance=-2.0), "'distance' is -2"),
        (_with(2, distance=1e308), "'distance'"),
        (_with(2, index=-1), "'index' is -1"),
        (_with(2, index=2**63), "'index'"),
        (_with(2, index=0), "indices repeat"),
        (_with(0, objects=[{"name": "sofa", "heading": 0.0, "distance": float("nan")}]), "'distance' is nan"),
    ],
)
def test_numbers_that_cannot_be_a_candidate_are_malformed(broken, cands, message):
    with pytest.raises(protocol.ProtocolError, match=message) as err:
        core.Planner().now({"sub_instruction": "go", "candidates": cands})
    assert err.value.code == protocol.MALFORMED


def test_the_openai_backend_is_built_from_the_llm_section(tmp_path):
    llm = LLMConfig(
        model="gemma-3-270m", base_url="http://127.0.0.1:9/v1", cache="record", cache_dir=str(tmp_path)
    )
    backend = make_backend("openai", llm)
    assert backend.name == "openai" and backend.model == "gemma-3-270m"
    assert make_backend("rules", llm).model is None  # a reasoner that calls no model
    with pytest.raises(ValueError, match="unknown backend 'oracle' \\(openai, rules\\)"):
        make_backend("oracle", llm)


def test_concurrency_follows_the_backends():
    assert core.Planner().concurrency() == 1  # rules: CPU-bound, one at a time
    cfg = core.PlannerConfig(now_backend="openai")
    llm = LLMConfig(model="m", base_url="http://127.0.0.1:9/v1", concurrency=6)
    assert core.Planner(cfg, llm).concurrency() == 6
    info = core.Planner(cfg, llm).info({})["stages"]
    assert info["forward"] == {"backend": "rules", "model": None, "budget_s": None, "ok": True}
    assert info["now"]["budget_s"] == llm.budget_s("now") and info["now"]["ok"] is False
    assert "cannot be reached" in info["now"]["error"]  # nothing listens on port 9


class OffRangeBackend(BrokenBackend):
    """A test double for a backend bug: answers that bypass the schema check with choices it forbids."""

    def __init__(self, answer):
        self.answer = answer

    def now(self, request, call):
        return self.answer


@pytest.mark.parametrize(
    ("answer", "error"),
    [
        (NowAnswer("past the end", 1.0, 3, False), "choice out of range"),
        (NowAnswer("stays, not done", 1.0, protocol.HERE, False), "stays without completing"),
    ],
)
def test_a_choice_the_sim_cannot_take_falls_back(monkeypatch, answer, error):
    monkeypatch.setattr(core, "make_backend", lambda name, llm=None: OffRangeBackend(answer))
    now = core.Planner().now({"sub_instruction": "Turn left.", "landmarks": [], "candidates": candidates()})
    assert now["call"]["fallback"] and now["call"]["error"] == error and now["choice"] == 1


def test_staying_where_the_agent_stands_passes(monkeypatch):
    done = NowAnswer("at the sofa", 0.0, protocol.HERE, True)
    monkeypatch.setattr(core, "make_backend", lambda name, llm=None: OffRangeBackend(done))
    now = core.Planner().now(
        {"sub_instruction": "Stop at the sofa.", "landmarks": [], "candidates": candidates()}
    )
    assert now["choice"] == protocol.HERE and now["complete"] and not now["call"]["fallback"]

"""The judge core: its fallback when a backend fails, and long replays kept to their recent steps."""

from __future__ import annotations

import pytest

from tsnav.kernel import protocol
from tsnav.llm.schemas import SchemaError
from tsnav.llm.stages import Backend
from tsnav.services.judge import core


class UndecidedBackend(Backend):
    """A test double for a model whose audits never parse."""

    name = "undecided"

    def forward(self, request, call):  # pragma: no cover - the judge asks only backward
        raise NotImplementedError

    def now(self, request, call):  # pragma: no cover
        raise NotImplementedError

    def backward(self, request, call):
        raise SchemaError(
            "field 'decision' must be one of continue, stay, backtrack, look_around, got 'maybe'"
        )


@pytest.fixture
def undecided(monkeypatch):
    monkeypatch.setattr(core, "make_backend", lambda name, llm=None: UndecidedBackend())


def test_a_failing_audit_looks_around_with_no_confidence(undecided):
    back = core.Judge().backward(
        {"current": "Turn left.", "replay": [{"seen": "a hallway", "distance_m": 2}]}
    )
    assert (back["decision"], back["confidence"]) == ("look_around", 0)
    assert (
        back["call"]["fallback"]
        and "decision" in back["call"]["error"]
        and back["call"]["stage"] == "backward"
    )


def test_long_replays_keep_the_recent_steps(undecided):
    judge = core.Judge()
    replay = [{"seen": f"step {k}", "distance_m": 1.0} for k in range(250)]
    assert judge.backward({"current": "Stop.", "replay": replay})["replay_dropped"] == 50
    with pytest.raises(protocol.ProtocolError, match=r"replay\[0\]"):
        judge.backward({"current": "Stop.", "replay": ["not a map"]})


def test_the_rules_judge_serves_one_audit_at_a_time_and_says_so():
    info = core.Judge().info({})
    assert info["concurrency"] == 1 and info["stages"]["backward"]["backend"] == "rules"


@pytest.mark.parametrize(
    "step",
    [
        {"distance_m": float("nan")},
        {"distance_m": float("inf")},
        {"turn_deg": float("-inf")},
        {"distance_m": -1.0},
        {"sub_goal": -3},
    ],
)
def test_replay_numbers_that_cannot_be_a_step_are_malformed(undecided, step):
    with pytest.raises(protocol.ProtocolError) as err:
        core.Judge().backward({"current": "Stop.", "replay": [{"seen": "a hall", **step}]})
    assert err.value.code == protocol.MALFORMED and next(iter(step)) in err.value.message

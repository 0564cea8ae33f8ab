"""tsnav.bench.step: a run's requests split into decision steps and their parts."""

from __future__ import annotations

import pytest

from tsnav.bench.step import PARTS, split_steps


def sample(service: str, op: str, ms: float, ended: float, timing=None, served=None, nbytes=1000) -> dict:
    return {
        "service": service,
        "op": op,
        "ms": ms,
        "ended": ended,
        "timing": timing or {},
        "served": served,
        "bytes": nbytes,
    }


def test_a_step_runs_from_one_look_now_answer_to_the_next_and_splits_into_its_parts():
    samples = [
        sample("sim", "reset", 60.0, 0.06, {"render": 50.0}),
        sample("perception", "candidates", 30.0, 0.10, {"predict": 10.0, "describe": 15.0}, served=26.0),
        sample("planner", "forward", 5.0, 0.11, served=4.0),
        sample("planner", "now", 3.0, 0.12, served=2.0),  # the first answer: steps start here
        sample("sim", "act", 80.0, 0.21, {"render": 50.0, "drive": 20.0}),
        sample(
            "perception", "candidates", 30.0, 0.25, {"fetch": 1.0, "predict": 10.0, "describe": 15.0}, 26.0
        ),
        sample("judge", "backward", 4.0, 0.26, served=3.5),
        sample("planner", "now", 3.0, 0.27, served=2.0),
    ]
    (step,) = split_steps(samples)
    assert set(step) == {*PARTS, "step", "link_mb"}
    assert step["link_mb"] == pytest.approx(4000 / 1e6)  # the four requests after the first answer
    assert step["step"] == pytest.approx(150.0)  # 0.27 - 0.12 s
    assert step["render"] == 50.0 and step["drive"] == 20.0 and step["sim transport"] == pytest.approx(10.0)
    assert step["fetch"] == 1.0 and step["predict"] == 10.0 and step["describe"] == 15.0
    assert step["perception transport"] == pytest.approx(4.0)
    assert step["planner"] == 2.0 and step["planner transport"] == pytest.approx(1.0)
    assert step["judge"] == 3.5 and step["judge transport"] == pytest.approx(0.5)
    assert step["navigator"] == pytest.approx(150.0 - (80 + 30 + 4 + 3))


def test_a_run_without_a_second_look_now_answer_has_no_step():
    assert split_steps([sample("planner", "now", 3.0, 0.1, served=2.0)]) == []

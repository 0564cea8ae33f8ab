"""Evaluation runs: the output folder's rules, crash-safe records, resume and parallel episodes.

The episodes are real (sim, perception, rules planner and judge cores in this process); the Zenoh
path of the same evaluation is in test_system.py."""

from __future__ import annotations

import json

import pytest

from tsnav.dataset.episodes import load_split
from tsnav.evaluation.episode import run_episode
from tsnav.evaluation.evaluate import Budget, BudgetSpent, RunFolder, evaluate
from tsnav.kernel.errors import UserError
from tsnav.navigator.config import NavConfig
from tsnav.ops.inprocess import InProcessServices

CFG = NavConfig(max_steps=6)
RUN = {"split": "val_unseen", "stages": CFG.stages, "episodes": ["a", "b"]}


@pytest.fixture(scope="module")
def services():
    s = InProcessServices(workers=2)
    yield s
    s.close()


@pytest.fixture(scope="module")
def episodes():
    return load_split("val_unseen")[:3]


def test_a_folder_holding_another_run_is_refused_unless_resumed_and_the_same(tmp_path):
    RunFolder(tmp_path, RUN, resume=False).append({"episode_id": "a", "status": "ok"})
    with pytest.raises(UserError, match="--resume"):
        RunFolder(tmp_path, RUN, resume=False)
    with pytest.raises(UserError, match="differs in stages"):
        RunFolder(tmp_path, {**RUN, "stages": "now"}, resume=True)
    assert RunFolder(tmp_path, RUN, resume=True).done() == {"a"}


def test_a_line_cut_by_a_crash_is_dropped_and_the_newest_record_wins(tmp_path):
    folder = RunFolder(tmp_path, RUN, resume=False)
    folder.append({"episode_id": "a", "status": "error", "error": "perception vanished"})
    folder.append({"episode_id": "a", "status": "ok", "metrics": {}})
    folder.append({"episode_id": "b", "status": "ok", "metrics": {}})
    with folder.episodes_file.open("ab") as f:
        f.write(b'{"episode_id": "c", "sta')  # the process died mid-write
    again = RunFolder(tmp_path, RUN, resume=True)
    assert again.done() == {"a", "b"} and again.records["a"]["status"] == "ok"
    assert folder.episodes_file.read_bytes().endswith(b"}\n")
    again.append({"episode_id": "c", "status": "ok"})
    assert [json.loads(x)["episode_id"] for x in folder.episodes_file.read_text().splitlines()] == [
        "a",
        "a",
        "b",
        "c",
    ]


class Crash(BaseException):
    """Stands for the process being killed (not an Exception, so the run does not absorb it)."""


def test_resume_after_a_crash_ends_with_the_stats_of_an_uninterrupted_run(tmp_path, services, episodes):
    run = {**RUN, "episodes": [e.episode_id for e in episodes]}
    whole = evaluate(services, episodes, RunFolder(tmp_path / "whole", run, False), CFG)
    assert whole["episodes"] == 3 and whole["errors"] == 0

    calls = []

    def crashing(*args, **kw):
        calls.append(1)
        if len(calls) == 2:
            raise Crash
        return run_episode(*args, **kw)

    with pytest.raises(Crash):
        evaluate(services, episodes, RunFolder(tmp_path / "cut", run, False), CFG, runner=crashing)
    cut = RunFolder(tmp_path / "cut", run, resume=True)
    assert len(cut.done()) == 1
    ran = []

    def counting(*args, **kw):
        ran.append(args[2].episode_id)
        return run_episode(*args, **kw)

    resumed = evaluate(services, episodes, cut, CFG, runner=counting)
    assert len(ran) == 2 and episodes[0].episode_id not in ran
    timing = ("wall_s_per_episode", "wall_s_per_step", "latency_ms_per_episode")
    assert {k: v for k, v in resumed.items() if k not in timing} == {
        k: v for k, v in whole.items() if k not in timing
    }
    saved = json.loads((tmp_path / "cut" / "stats.json").read_text())
    assert saved["SR"] == whole["SR"] and saved["episodes"] == 3


def test_parallel_episodes_on_two_workers_give_the_serial_results(tmp_path, services, episodes):
    run = {**RUN, "episodes": [e.episode_id for e in episodes]}
    serial = RunFolder(tmp_path / "serial", run, False)
    evaluate(services, episodes, serial, CFG)
    both = RunFolder(tmp_path / "both", run, False)
    evaluate(services, episodes, both, CFG, parallel=2)
    assert {r["worker"] for r in both.records.values()} == {0, 1}
    assert set(serial.records) == set(both.records) == {e.episode_id for e in episodes}
    for i in serial.records:
        assert both.records[i]["metrics"] == serial.records[i]["metrics"]
        assert both.records[i]["decisions"] == serial.records[i]["decisions"]


def test_an_episode_that_fails_is_recorded_as_error_and_the_run_goes_on(tmp_path, services, episodes):
    run = {**RUN, "episodes": [e.episode_id for e in episodes[:2]]}

    def flaky(services_, cfg, ep, **kw):
        if ep.episode_id == episodes[0].episode_id:
            raise KeyError("a bug in this episode")
        return run_episode(services_, cfg, ep, **kw)

    folder = RunFolder(tmp_path, run, False)
    stats = evaluate(services, episodes[:2], folder, CFG, runner=flaky)
    bad = folder.records[episodes[0].episode_id]
    assert bad["status"] == "error" and "KeyError" in bad["error"]
    assert stats["episodes"] == 1 and stats["errors"] == 1
    assert stats["error_episodes"] == [episodes[0].episode_id]
    log = (tmp_path / "logs" / f"{episodes[0].episode_id}.jsonl").read_text()
    assert "Traceback" in log


def test_episode_metrics_are_those_of_the_executed_path(services, episodes):
    from tsnav.evaluation import metrics
    from tsnav.services.sim.scenes import load_scene
    from tsnav.services.sim.world import World

    ep = episodes[0]
    record, path = run_episode(services, CFG, ep)
    world = World(load_scene(ep.scene))  # an independent geodesic field, from the house alone
    try:
        field = world.grid.field(ep.goal_position)
        again = metrics.score_episode(
            path, ep.reference_path, field.distance, record["end"] == "stopped", ep.geodesic_distance
        )
    finally:
        world.close()
    assert record["metrics"] == pytest.approx(again.as_dict(), abs=1e-5)
    assert record["low_level_steps"] == len(path) - 1
    assert record["metrics"]["TL"] == pytest.approx(
        metrics.trajectory_length(metrics.dedupe_path(path)), abs=1e-5
    )


def test_a_spent_budget_stops_the_run_cleanly_and_resume_goes_on(tmp_path, services, episodes):
    def paid(_services, _cfg, ep, worker=0, sink=None, **kw):
        """A test double for a model-backed episode: 3 model calls at $0.01 each, nothing navigated."""
        m = {k: 0.0 for k in ("TL", "NE", "nDTW", "OSR", "SR", "SPL", "SDTW")}
        record = {"episode_id": ep.episode_id, "status": "ok", "metrics": m, "decisions": 3}
        return {**record, "model_calls": 3, "cost_usd": 0.03}, None

    run = {**RUN, "episodes": [e.episode_id for e in episodes]}
    folder = RunFolder(tmp_path, run, False)
    with pytest.raises(BudgetSpent, match="made 6 model calls of --max-calls 5"):
        evaluate(services, episodes, folder, CFG, runner=paid, budget=Budget(max_calls=5))
    assert folder.done() == {episodes[0].episode_id, episodes[1].episode_id}  # written, none lost
    stats = json.loads((tmp_path / "stats.json").read_text())
    assert stats["model_calls_total"] == 6 and stats["cost_usd_total"] == pytest.approx(0.06)
    again = RunFolder(tmp_path, run, resume=True)
    with pytest.raises(BudgetSpent, match=r"spent \$0.0300 of --max-cost-usd 0.02"):
        evaluate(services, episodes, again, CFG, runner=paid, budget=Budget(max_cost_usd=0.02))
    assert again.done() == {e.episode_id for e in episodes}  # the third ran, then the budget held


def _fault(ep, worker=0):
    gone = "ServiceGone: the perception service is not running (it vanished during the request)"
    return {
        "episode_id": ep.episode_id,
        "scene": ep.scene,
        "worker": worker,
        "status": "error",
        "error": gone,
        "fault": "ServiceGone",
    }, None


def test_a_fault_ended_episode_is_run_again_and_recorded_once(tmp_path, services, episodes):
    run = {**RUN, "episodes": [e.episode_id for e in episodes]}
    whole = evaluate(services, episodes, RunFolder(tmp_path / "whole", run, False), CFG)
    attempts: dict[str, int] = {}

    def faulty(services_, cfg, ep, **kw):
        attempts[ep.episode_id] = attempts.get(ep.episode_id, 0) + 1
        if ep.episode_id == episodes[1].episode_id and attempts[ep.episode_id] <= 2:
            return _fault(ep, kw.get("worker", 0))
        return run_episode(services_, cfg, ep, **kw)

    folder = RunFolder(tmp_path / "hit", run, False)
    stats = evaluate(services, episodes, folder, CFG, runner=faulty, retries=2)
    assert attempts[episodes[1].episode_id] == 3
    assert len(folder.episodes_file.read_text().splitlines()) == 3  # once each
    assert folder.records[episodes[1].episode_id]["attempts"] == 3
    assert stats["errors"] == 0 and stats["SR"] == whole["SR"] and stats["SPL"] == whole["SPL"]


def test_a_fault_that_persists_is_recorded_as_error_after_its_retries(tmp_path, services, episodes):
    run = {**RUN, "episodes": [episodes[0].episode_id]}
    tries = []

    def broken(services_, cfg, ep, **kw):
        tries.append(ep.episode_id)
        return _fault(ep)

    folder = RunFolder(tmp_path, run, False)
    stats = evaluate(services, episodes[:1], folder, CFG, runner=broken, retries=1)
    assert len(tries) == 2 and stats["errors"] == 1
    assert folder.records[episodes[0].episode_id]["attempts"] == 2


def test_ctrl_c_abandons_the_episode_it_broke_instead_of_recording_a_false_error(
    tmp_path, services, episodes
):
    import _thread
    import signal
    import time

    run = {**RUN, "episodes": [e.episode_id for e in episodes[:2]]}

    def interrupted(services_, cfg, ep, **kw):
        if ep.episode_id == episodes[1].episode_id:
            _thread.interrupt_main()  # Ctrl-C reaches the main thread; the services it started die with it
            time.sleep(1.0)
            return _fault(ep)
        return run_episode(services_, cfg, ep, **kw)

    folder = RunFolder(tmp_path, run, False)
    before = signal.signal(signal.SIGINT, signal.default_int_handler)  # what `tsnav eval` runs with
    try:
        with pytest.raises(KeyboardInterrupt):
            evaluate(services, episodes[:2], folder, CFG, runner=interrupted)
    finally:
        signal.signal(signal.SIGINT, before)
    assert set(RunFolder(tmp_path, run, resume=True).records) == {episodes[0].episode_id}


def test_the_calls_of_an_attempt_a_fault_cut_short_are_paid_for_and_counted(tmp_path, services, episodes):
    """The retried attempt's calls count in the budget and in the run's `_spent` figures; the method's
    own figures (`_total`, `_per_episode`) stay those of the attempts that count."""
    run = {**RUN, "episodes": [e.episode_id for e in episodes[:2]]}
    attempts: dict[str, int] = {}
    m = {k: 0.0 for k in ("TL", "NE", "nDTW", "OSR", "SR", "SPL", "SDTW")}

    def paid(_services, _cfg, ep, worker=0, sink=None, **kw):
        attempts[ep.episode_id] = attempts.get(ep.episode_id, 0) + 1
        if ep.episode_id == episodes[0].episode_id and attempts[ep.episode_id] == 1:
            cut, _ = _fault(ep, worker)
            return {**cut, "calls": 2, "model_calls": 2, "input_tokens": 100, "cost_usd": 0.02}, None
        record = {"episode_id": ep.episode_id, "status": "ok", "metrics": m, "decisions": 3}
        return {**record, "calls": 3, "model_calls": 3, "input_tokens": 150, "cost_usd": 0.03}, None

    budget = Budget(max_cost_usd=1.0)
    folder = RunFolder(tmp_path, run, False)
    stats = evaluate(services, episodes[:2], folder, CFG, runner=paid, budget=budget)
    hit = folder.records[episodes[0].episode_id]
    assert hit["attempts"] == 2 and hit["retried_usage"]["model_calls"] == 2
    assert hit["retried_usage"]["cost_usd"] == pytest.approx(0.02)
    assert stats["model_calls_total"] == 6 and stats["model_calls_spent"] == 8
    assert stats["input_tokens_spent"] == 400 and stats["cost_usd_spent"] == pytest.approx(0.08)
    assert budget.calls == 8 and budget.cost_usd == pytest.approx(0.08)

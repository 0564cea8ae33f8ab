"""The navigator over real Zenoh: every service its own process, meeting at a router.

Parallel episodes on two sim workers, events on `tsnav/<ns>/episode/<id>/events`, a service that
vanishes mid-episode (that episode ends as `error`, the run goes on once it is back), and the checks a
running system gets before a run."""

from __future__ import annotations

import json
import subprocess
import sys
import threading
import time

import pytest

from tsnav.dataset.episodes import load_split
from tsnav.evaluation.evaluate import RunFolder, evaluate
from tsnav.kernel import protocol
from tsnav.kernel.bus import open_session
from tsnav.kernel.config import load
from tsnav.kernel.errors import UserError
from tsnav.navigator.client import ServiceGone, SystemClient
from tsnav.navigator.config import NavConfig
from tsnav.ops.run_system import system_for_run

pytestmark = pytest.mark.slow
CFG = NavConfig(max_steps=5)


@pytest.fixture(scope="module")
def system(bus_system):
    return bus_system(
        [("sim", ["--workers", "2"]), ("perception", []), ("planner", []), ("judge", [])], "navsys"
    )


@pytest.fixture(scope="module")
def client(system):
    c = SystemClient(system.session, system.namespace, 30.0)
    assert not c.wait_for(["sim", "perception", "planner", "judge"], 10)
    yield c
    c.close()


def run_of(episodes):
    return {"split": "val_unseen", "episodes": [e.episode_id for e in episodes]}


def test_parallel_episodes_over_zenoh_publish_their_events(system, client, tmp_path):
    episodes = load_split("val_unseen")[:2]
    seen: list[dict] = []
    sub = system.session.declare_subscriber(
        f"tsnav/{system.namespace}/episode/*/events",
        lambda s: seen.append(protocol.decode(s.payload.to_bytes())),
    )
    try:
        folder = RunFolder(tmp_path, run_of(episodes), False)
        stats = evaluate(client, episodes, folder, CFG, parallel=2, publish=client.publish)
        time.sleep(0.5)
    finally:
        sub.undeclare()
    assert stats["episodes"] == 2 and stats["errors"] == 0
    assert {r["worker"] for r in folder.records.values()} == {0, 1}
    assert {e["episode_id"] for e in seen} == {e.episode_id for e in episodes}
    for ep in episodes:
        kinds = [e["type"] for e in seen if e["episode_id"] == ep.episode_id]
        assert kinds[:3] == ["start", "candidates", "plan"] and kinds[-1] == "result"
        assert "decision" in kinds
        logged = (tmp_path / "logs" / f"{ep.episode_id}.jsonl").read_text().splitlines()
        assert len(logged) == len(kinds)


def kill_perception_once(system, client, episode_id: str):
    """An event hook that kill -9s perception at the episode's first move, then starts a new one 1 s
    later (as `tsnav up` would)."""
    done: list[bool] = []

    def hook(eid: str, event: dict) -> None:
        if event["type"] != "move" or done or eid != episode_id:
            return
        done.append(True)
        victim = system.procs["perception1"]
        victim.kill()
        victim.wait()
        while client.alive("perception"):
            time.sleep(0.01)

        def restart():
            time.sleep(1.0)
            system.procs["perception1"] = subprocess.Popen(  # stopped with the system
                [sys.executable, "-m", "tsnav.services.perception", "--connect", system.endpoint],
                env=system.env,
                stdout=subprocess.DEVNULL,
                stderr=subprocess.DEVNULL,
            )

        threading.Thread(target=restart, daemon=True).start()

    return hook


def test_without_retries_a_service_vanishing_mid_episode_ends_it_as_error_and_the_run_goes_on(
    system, client, tmp_path
):
    episodes = load_split("val_unseen")[2:4]
    hook = kill_perception_once(system, client, episodes[0].episode_id)
    folder = RunFolder(tmp_path, run_of(episodes), False)
    stats = evaluate(client, episodes, folder, CFG, publish=hook, wait_back_s=60, retries=0)
    first, second = (folder.records[e.episode_id] for e in episodes)
    assert first["status"] == "error" and "perception" in first["error"] and "metrics" not in first
    assert first["fault"] == "ServiceGone" and second["status"] == "ok"
    assert stats["episodes"] == 1 and stats["errors"] == 1


def test_an_episode_a_killed_service_cut_short_is_run_again_and_the_stats_are_undisturbed(
    system, client, tmp_path
):
    episodes = load_split("val_unseen")[2:4]
    calm = evaluate(client, episodes, RunFolder(tmp_path / "calm", run_of(episodes), False), CFG)
    hook = kill_perception_once(system, client, episodes[0].episode_id)
    folder = RunFolder(tmp_path / "hit", run_of(episodes), False)
    stats = evaluate(client, episodes, folder, CFG, publish=hook, wait_back_s=60)
    lines = folder.episodes_file.read_text().splitlines()
    assert len(lines) == 2  # each episode exactly once: the cut attempt left no record
    assert folder.records[episodes[0].episode_id]["attempts"] == 2
    assert stats["errors"] == 0
    same = ("episodes", "SR", "SPL", "nDTW", "TL", "NE", "decisions_per_episode")
    assert {k: stats[k] for k in same} == {k: calm[k] for k in same}
    log = (tmp_path / "hit" / "logs" / f"{episodes[0].episode_id}.jsonl").read_text()
    assert '"type": "retry"' in log


def test_a_request_to_a_service_with_no_live_instance_fails_at_once(system):
    c = SystemClient(system.session, "nobody-here", 30.0)
    try:
        t = time.monotonic()
        with pytest.raises(ServiceGone, match=r"perception service is not running.*tsnav up"):
            c.candidates({})
        assert time.monotonic() - t < 5
    finally:
        c.close()


def cfg_for(system, **flags):
    return load(flags={"bus.connect": (system.endpoint,), "bus.namespace": system.namespace, **flags}, env={})


def test_a_running_system_is_used_and_checked_for_workers(system):
    said: list[str] = []
    with system_for_run(cfg_for(system), 2, said.append) as c:
        assert c.alive("sim") and c.worker_ids == [0, 1]
    assert said == [f"using the running tsnav system at {system.endpoint} (sim workers 0, 1)"]
    with system_for_run(cfg_for(system), None, said.append) as c:
        assert c.worker_ids == [0, 1]  # every worker, when the run does not say how many
    with (
        pytest.raises(
            UserError, match=r"--parallel 3 needs 3 sim workers, but .* has 2 \(0, 1\).*--workers 3"
        ),
        system_for_run(cfg_for(system), 3, said.append),
    ):
        pass


def test_a_running_system_lacking_a_service_names_it(system):
    cfg = load(flags={"bus.connect": (system.endpoint,), "bus.namespace": "lonely"}, env={})
    with (
        pytest.raises(UserError, match=r"has no sim, perception, planner, judge service.*tsnav up"),
        system_for_run(cfg, 1, lambda _: None),
    ):
        pass


def test_a_service_setting_given_to_a_client_of_a_running_system_is_refused(system, tmp_path):
    out = tmp_path / "run"
    args = [
        sys.executable, "-m", "tsnav", "eval", "--split", "val_unseen", "--episodes", "1", "--out", str(out),
        "--set", f'bus.connect=["{system.endpoint}"]', "--set", f"bus.namespace={system.namespace}",
        "--set", "nav.max_steps=3", "--set", "sim.jpeg=true",
    ]  # fmt: skip
    proc = subprocess.run(args, env=system.env, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2, proc.stdout + proc.stderr
    assert "sim.jpeg: a setting of the sim service, which runs already" in proc.stderr
    assert "tsnav up --set sim.jpeg" in proc.stderr
    assert not out.exists()  # a refused run leaves nothing behind
    with (
        pytest.raises(UserError, match=r"perception\.describer: .*the describer of a run is nav\.describer"),
        system_for_run(cfg_for(system), 1, lambda _: None, service_keys=["perception.describer"]),
    ):
        pass


def test_only_what_a_client_applies_itself_passes_to_a_running_system():
    from tsnav.ops.run_system import service_only

    given = ["nav.max_steps", "bus.namespace", "eval.views", "planner.now_backend", "judge.backend",
             "llm.prices.gpt", "sim.jpeg", "perception.threads", "llm.cache", " planner.concurrency"]  # fmt: skip
    assert service_only(given) == ["sim.jpeg", "perception.threads", "llm.cache", "planner.concurrency"]


CALM: dict[str, dict] = {}  # undisturbed stats, by the test that measured them


@pytest.mark.parametrize("mode", ["peer", "client"])
def test_a_router_killed_mid_evaluation_costs_no_result(system, client, tmp_path, mode):
    """A peer keeps its direct links to the services and does not notice; a client's every request
    goes through the router, so its episode ends with RouterLost and is run again once all are back."""
    episodes = load_split("val_unseen")[4:6]
    if "router" not in CALM:  # one undisturbed run serves both modes
        CALM["router"] = evaluate(
            client, episodes, RunFolder(tmp_path / "calm", run_of(episodes), False), CFG
        )
    calm = CALM["router"]
    cfg = load(flags={"bus.connect": (system.endpoint,), "bus.namespace": system.namespace}, env={})
    session = open_session(cfg.bus, mode=mode, listen=[] if mode == "client" else None)
    through = SystemClient(session, system.namespace, 30.0)
    assert not through.wait_for(["sim", "perception", "planner", "judge"], 10)
    done: list[bool] = []

    def kill_router(eid: str, event: dict) -> None:
        if event["type"] != "move" or done or eid != episodes[0].episode_id:
            return
        done.append(True)
        router = system.procs["router"]
        router.kill()
        router.wait()

        def restart():
            time.sleep(1.0)
            system.procs["router"] = subprocess.Popen(  # the same endpoint: everyone reconnects
                [sys.executable, "-m", "tsnav.kernel.router", "--listen", system.endpoint],
                env=system.env,
                stdout=subprocess.DEVNULL,
                stderr=subprocess.DEVNULL,
            )

        threading.Thread(target=restart, daemon=True).start()

    try:
        folder = RunFolder(tmp_path / "hit", run_of(episodes), False)
        stats = evaluate(through, episodes, folder, CFG, publish=kill_router, wait_back_s=60)
        assert not through.wait_for(["sim", "perception", "planner", "judge"], 30)  # all back on the bus
    finally:
        through.close()
        session.close()
    assert done and len(folder.episodes_file.read_text().splitlines()) == 2
    assert stats["errors"] == 0
    same = ("episodes", "SR", "SPL", "nDTW", "TL", "NE", "decisions_per_episode")
    assert {k: stats[k] for k in same} == {k: calm[k] for k in same}
    if mode == "client":
        assert folder.records[episodes[0].episode_id]["attempts"] == 2
        log = (tmp_path / "hit" / "logs" / f"{episodes[0].episode_id}.jsonl").read_text()
        assert '"type": "retry"' in log


def test_a_system_started_for_the_run_restarts_a_service_that_dies(tmp_path, live_tokens):
    import os
    import signal

    from tsnav.ops.local import free_port

    cfg = load(flags={"bus.connect": (f"tcp/127.0.0.1:{free_port()}",)}, env={})  # nobody there
    said: list[str] = []
    with system_for_run(cfg, 1, said.append, log_dir=tmp_path) as c:
        assert said[0].startswith("no tsnav system answers")
        pid = _sim_pid(c, live_tokens)
        os.kill(pid, signal.SIGKILL)  # as a Mesa crash would end it
        deadline = time.monotonic() + 20
        while c.alive("sim") and time.monotonic() < deadline:
            time.sleep(0.05)
        assert not c.wait_for(["sim"], 60), "the sim did not come back"
        assert _sim_pid(c, live_tokens) != pid
        assert c.reset(0, {"scene": 2003}, panorama=False)["step"] == 0
    assert any("sim0 exited with code -9: restarted it (restart 1 of 3)" in m for m in said), said
    assert (tmp_path / "sim0.log").exists()


def _sim_pid(client: SystemClient, live_tokens) -> int:
    """The pid in the sim's liveliness token."""
    keys = live_tokens(
        client.session, protocol.live_selector(client.ns), lambda k: any("/sim/" in x for x in k)
    )
    pids = [i.pid for i in map(protocol.LiveInfo.parse, keys) if i.service == "sim"]
    assert pids, f"no sim token among {keys}"
    return pids[0]


def test_an_evaluation_killed_at_five_random_points_resumes_to_the_same_stats(system, tmp_path):
    import random

    args = [
        sys.executable, "-m", "tsnav", "eval", "--split", "val_unseen", "--episodes", "6", "--parallel", "1",
        "--set", "nav.max_steps=3",
        "--set", f'bus.connect=["{system.endpoint}"]',
        "--set", f"bus.namespace={system.namespace}",
    ]  # fmt: skip

    def written(out) -> int:  # bytes of records and episode logs: grows as soon as an episode moves on
        return sum(f.stat().st_size for f in [*out.glob("episodes.jsonl"), *out.glob("logs/*.jsonl")])

    def run(out, resume=False, kill_at=None):
        """Runs the evaluation; with `kill_at` (0..1), kills it -9 that share of an episode's time after
        it first writes anything, wherever it is then: mid-episode, mid-write. A share, not seconds, so
        that the kill lands in an episode whether this machine runs fast or slow."""
        before = written(out)
        began = time.monotonic()
        proc = subprocess.Popen(
            [*args, "--out", str(out), *(["--resume"] if resume else [])],
            env=system.env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
        )  # fmt: skip
        if kill_at is None:
            _, err = proc.communicate(timeout=600)
            assert proc.returncode == 0, err.decode()[-2000:]
            return time.monotonic() - began
        while proc.poll() is None and written(out) == before:
            time.sleep(0.02)
        try:
            proc.wait(kill_at * per_episode)  # it may finish first
        except subprocess.TimeoutExpired:
            proc.kill()
            kills.append(kill_at)
        proc.communicate(timeout=60)
        return None

    kills: list[float] = []
    per_episode = run(tmp_path / "whole") / 6  # an upper bound: the run's start-up is in it too
    rng = random.Random(19)
    cut = tmp_path / "cut"
    run(cut, kill_at=rng.random())
    for _ in range(4):
        run(cut, resume=True, kill_at=rng.random())
    run(cut, resume=True)
    assert len(kills) >= 3, kills  # most kills landed while it ran
    whole, resumed = (json.loads((d / "stats.json").read_text()) for d in (tmp_path / "whole", cut))
    timing = ("wall_s_per_episode", "wall_s_per_step", "latency_ms_per_episode")
    assert {k: v for k, v in resumed.items() if k not in timing} == {
        k: v for k, v in whole.items() if k not in timing
    }
    ids = [json.loads(line)["episode_id"] for line in (cut / "episodes.jsonl").read_text().splitlines()]
    assert sorted(set(ids)) == sorted(json.loads((tmp_path / "whole" / "run.json").read_text())["episodes"])

"""Faults during an evaluation of a real `tsnav up`, end to end, in one run: kill -9 the sim, then the
planner, then the judge, each in the middle of an episode, then SIGSTOP the planner for 40 s (the
watchdog kills what stays frozen, `up` restarts it). The evaluation must finish by itself, hold every
episode exactly once, and give the stats of an undisturbed run of the same episodes."""

from __future__ import annotations

import contextlib
import json
import os
import re
import signal
import subprocess
import sys
import threading
import time
import uuid
from pathlib import Path

import pytest

from tsnav.ops.local import free_port

pytestmark = pytest.mark.slow
PY = sys.executable
EPISODES = 6  # 4 faults, each on an episode of its own
FAULTS = [
    ("sim", signal.SIGKILL),
    ("planner", signal.SIGKILL),
    ("judge", signal.SIGKILL),
    ("planner", signal.SIGSTOP),
]
FROZEN_S = 40.0
TIMING = ("wall_s_per_episode", "wall_s_per_step", "latency_ms_per_episode")


def _wait_line(path: Path, text: str, proc: subprocess.Popen, timeout: float) -> None:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if text in path.read_text(errors="replace"):
            return
        assert proc.poll() is None, path.read_text(errors="replace")[-3000:]
        time.sleep(0.1)
    raise AssertionError(f"no {text!r} in {timeout} s:\n{path.read_text(errors='replace')[-3000:]}")


def _moving(logs: Path, spared: set[str]) -> str | None:
    """An episode not hit yet that has moved at least once (so the fault lands mid-episode)."""
    for log in sorted(logs.glob("*.jsonl")):
        if log.stem not in spared and '"type": "move"' in log.read_text(errors="replace"):
            return log.stem
    return None


def test_kills_and_a_frozen_planner_under_tsnav_up_cost_no_result(tmp_path):
    ns, port = f"f{uuid.uuid4().hex[:8]}", free_port()
    endpoint = f"tcp/127.0.0.1:{port}"
    env = {k: v for k, v in os.environ.items() if not k.upper().startswith("TSNAV")}
    env.update(XDG_RUNTIME_DIR=str(tmp_path), PYTHONUNBUFFERED="1", COLUMNS="200")
    env.setdefault("MUJOCO_GL", "egl")
    sets = ["--set", f"bus.namespace={ns}", "--set", f'bus.router_listen=["{endpoint}"]',
            "--set", f'bus.connect=["{endpoint}"]']  # fmt: skip
    conf = tmp_path / "lab.toml"
    conf.write_text("[up]\nrestart_limit = 5\nwatchdog_s = 10\n")
    up_log = tmp_path / "up.log"
    up = subprocess.Popen(
        [PY, "-m", "tsnav", "up", "--workers", "1", "--config", str(conf), *sets],
        stdout=up_log.open("w"), stderr=subprocess.STDOUT, env=env,
    )  # fmt: skip
    state_file = tmp_path / "tsnav" / "run" / f"{ns}.json"
    evaluation = [PY, "-m", "tsnav", "eval", "--split", "val_unseen", "--episodes", str(EPISODES),
                  "--set", "nav.max_steps=3", *sets]  # fmt: skip
    frozen: list[int] = []
    try:
        _wait_line(up_log, "service(s) up in", up, 180)
        calm = subprocess.run([*evaluation, "--out", str(tmp_path / "calm")], env=env, capture_output=True, text=True,
                              timeout=600)  # fmt: skip
        assert calm.returncode == 0, calm.stdout[-2000:] + calm.stderr[-2000:]
        hit_dir = tmp_path / "hit"
        hit = subprocess.Popen(
            [*evaluation, "--out", str(hit_dir)],
            env=env,
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
        )
        landed: list[tuple[str, str]] = []
        hit_episodes: set[str] = set()
        for service, sig in FAULTS:
            deadline = time.monotonic() + 240
            while hit.poll() is None and time.monotonic() < deadline:
                victim = _moving(hit_dir / "logs", hit_episodes)
                if victim is not None:
                    break
                time.sleep(0.05)
            else:
                break  # the evaluation ended (or stalled) before this fault could land
            pid = json.loads(state_file.read_text())["children"][service]["pid"]
            os.kill(pid, sig)
            hit_episodes.add(victim)
            landed.append((service, victim))
            if sig == signal.SIGSTOP:
                frozen.append(pid)
                threading.Timer(FROZEN_S, lambda p=pid: _cont(p)).start()
        out, _ = hit.communicate(timeout=600)
        assert hit.returncode == 0, out[-3000:]
    finally:
        for pid in frozen:
            _cont(pid)
        up.terminate()
        with contextlib.suppress(subprocess.TimeoutExpired):
            up.wait(60)
    assert len(landed) == len(FAULTS), (landed, up_log.read_text()[-3000:])
    ids = [json.loads(line)["episode_id"] for line in (hit_dir / "episodes.jsonl").read_text().splitlines()]
    assert len(ids) == len(set(ids)) == EPISODES  # every episode exactly once
    whole, disturbed = (json.loads((d / "stats.json").read_text()) for d in (tmp_path / "calm", hit_dir))
    assert disturbed["errors"] == 0
    assert {k: v for k, v in disturbed.items() if k not in TIMING} == {
        k: v for k, v in whole.items() if k not in TIMING
    }
    records = [json.loads(line) for line in (hit_dir / "episodes.jsonl").read_text().splitlines()]
    again = [r for r in records if r.get("attempts", 1) > 1]
    assert len(again) >= 2  # the sim's and a planner's victims ran again
    assert all(r["retried_usage"]["calls"] >= 1 for r in again)  # the cut attempts' calls are counted
    said = up_log.read_text()
    for service in ("sim", "planner", "judge"):
        assert re.search(rf"{service} \(pid \d+\) exited with code -9", said), said[-3000:]
        assert f"{service} restarted as pid" in said
    assert "has had no liveliness token" in said  # the watchdog found the frozen planner


def _cont(pid: int) -> None:
    with contextlib.suppress(ProcessLookupError):
        os.kill(pid, signal.SIGCONT)

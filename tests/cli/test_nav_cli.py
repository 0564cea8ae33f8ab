"""`tsnav nav`, `tsnav eval` and `tsnav report` as a user runs them: their own processes, a system
brought up for the run (nothing answers at the configured router), clear errors for bad input."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
from pathlib import Path

import pytest

from tsnav.ops.local import free_port


def tsnav(*args: str, timeout: float = 600) -> subprocess.CompletedProcess:
    env = {**os.environ, "TSNAV__BUS__CONNECT": f'["tcp/127.0.0.1:{free_port()}"]'}  # no system there
    return subprocess.run(
        [sys.executable, "-m", "tsnav", *args], capture_output=True, text=True, timeout=timeout, env=env
    )


@pytest.mark.parametrize("command", [["eval", "--split", "val_unseen"], ["nav", "--episode", "val_unseen:0"]])
def test_a_router_named_with_connect_that_does_not_answer_is_an_error_and_leaves_no_run(command, tmp_path):
    dead = f"tcp/127.0.0.1:{free_port()}"
    out = tsnav(*command, "--connect", dead, "--out", str(tmp_path / "run"), timeout=60)
    assert out.returncode == 2, out.stdout + out.stderr
    assert f"no tsnav router answers at {dead} (bus.connect, --connect)" in out.stderr
    assert "starting one on this machine" not in out.stdout  # no local system instead
    assert not (tmp_path / "run" / "run.json").exists() and not (tmp_path / "run" / "episodes.jsonl").exists()


def test_a_router_on_another_host_named_in_a_config_file_must_answer_too(tmp_path):
    """The operator's file of deploy/ names the router: with nobody there, no system starts here."""
    # not a loopback name, yet refused at once (0.0.0.0 reaches this machine): no network needed
    there = f"tcp/0.0.0.0:{free_port()}"
    conf = tmp_path / "operator.toml"
    conf.write_text(f'[bus]\nmode = "client"\nconnect = ["{there}"]\n')
    env = {k: v for k, v in os.environ.items() if not k.startswith("TSNAV")}  # the file's router only
    command = ["eval", "--split", "val_unseen", "--config", str(conf), "--out", str(tmp_path / "run")]
    out = subprocess.run(
        [sys.executable, "-m", "tsnav", *command],
        capture_output=True,
        text=True,
        timeout=120,
        env=env,
    )
    assert out.returncode == 2, out.stdout + out.stderr
    assert f"no tsnav router answers at {there}" in out.stderr
    assert "starting one on this machine" not in out.stdout
    assert not (tmp_path / "run" / "run.json").exists()


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["eval", "--split", "val_nowhere"], "unknown split 'val_nowhere'"),
        (["eval", "--split", "val_unseen", "--stages", "forward,backward"], "must include now"),
        (["eval", "--split", "val_unseen", "--agent", "psychic"], "unknown agent 'psychic'"),
        (["eval", "--split", "val_unseen", "--backend", "gpt"], "unknown backend 'gpt'"),
        (["nav", "--episode", "val_unseen:999"], "val_unseen"),
        (["nav", "Walk into the kitchen."], "--scene"),
        (["nav"], "give an instruction"),
        (["report", "/no/such/run"], "not a finished tsnav eval folder"),
    ],
)
def test_bad_input_is_one_line_and_exit_2(args, message):
    out = tsnav(*args, timeout=60)
    assert out.returncode == 2, out.stderr
    assert message in out.stderr and "Traceback" not in out.stderr
    assert len(out.stderr.strip().splitlines()) <= 2


@pytest.mark.slow
def test_eval_brings_a_system_up_writes_results_refuses_reuse_and_resumes(tmp_path):
    out_dir = tmp_path / "run"
    first = tsnav(
        "eval", "--split", "val_unseen", "--episodes", "2", "--out", str(out_dir), "--set", "nav.max_steps=4"
    )
    assert first.returncode == 0, first.stderr + first.stdout
    assert "starting one on this machine" in first.stdout and "stopped the system" in first.stdout
    stats = json.loads((out_dir / "stats.json").read_text())
    assert stats["episodes"] == 2 and stats["errors"] == 0
    assert set(stats) >= {"TL", "NE", "nDTW", "OSR", "SR", "SPL", "SDTW", "calls_per_episode"}
    assert all(0 <= stats[k] <= 1 for k in ("nDTW", "OSR", "SR", "SPL", "SDTW"))
    lines = (out_dir / "episodes.jsonl").read_text().splitlines()
    assert [json.loads(x)["episode_id"] for x in lines] == ["val_unseen_0000", "val_unseen_0001"]
    run = json.loads((out_dir / "run.json").read_text())
    assert run["dataset"].startswith("tsnav-r2r-1.0/val_unseen@") and run["backends"]["backward"] == "rules"

    again = tsnav(
        "eval", "--split", "val_unseen", "--episodes", "2", "--out", str(out_dir), "--set", "nav.max_steps=4"
    )
    assert again.returncode == 2 and "--resume" in again.stderr
    other = tsnav("eval", "--split", "val_unseen", "--episodes", "2", "--out", str(out_dir), "--resume")
    assert other.returncode == 2 and "differs in nav" in other.stderr
    resumed = tsnav(
        "eval",
        "--split",
        "val_unseen",
        "--episodes",
        "2",
        "--out",
        str(out_dir),
        "--resume",
        "--set",
        "nav.max_steps=4",
    )
    assert resumed.returncode == 0, resumed.stderr
    assert "(2 done)" in resumed.stdout
    assert json.loads((out_dir / "stats.json").read_text())["SR"] == stats["SR"]
    assert len((out_dir / "episodes.jsonl").read_text().splitlines()) == 2  # nothing run twice

    report = tsnav("report", str(out_dir), "--plot", str(tmp_path / "chart.png"))
    assert report.returncode == 0, report.stderr
    # the default describer sees pixels only, and the row says so
    assert "| forward,now,backward (rules, segmenter: pixels-only) | val_unseen | 2 |" in report.stdout
    assert (tmp_path / "chart.png").stat().st_size > 1000


def _children(pid: int) -> set[int]:
    """The processes whose parent is `pid` (from /proc)."""
    out = set()
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(fields[1]) == pid:
            out.add(int(stat.parent.name))
    return out


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"


@pytest.mark.slow
@pytest.mark.skipif(not Path("/proc").is_dir(), reason="reads the process table from /proc")
def test_a_terminated_eval_takes_its_system_down_and_resumes(tmp_path):
    out_dir = tmp_path / "run"
    env = {**os.environ, "TSNAV__BUS__CONNECT": f'["tcp/127.0.0.1:{free_port()}"]'}
    args = [sys.executable, "-m", "tsnav", "eval", "--split", "val_unseen", "--episodes", "3"]
    args += ["--out", str(out_dir), "--set", "nav.max_steps=4"]
    proc = subprocess.Popen(args, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=env)
    seen = ""
    for line in proc.stdout:  # wait until the run's own system is up
        seen += line
        if "system up" in line:
            break
    services = _children(proc.pid)
    assert len(services) >= 5, seen  # the router and the four services
    proc.send_signal(signal.SIGTERM)
    rest, _ = proc.communicate(timeout=120)
    assert proc.returncode != 0
    assert "stopped the system started for this run" in seen + rest
    assert not [p for p in services if _alive(p)], "services left running after SIGTERM"
    resumed = tsnav(*args[3:], "--resume")
    assert resumed.returncode == 0, resumed.stderr
    stats = json.loads((out_dir / "stats.json").read_text())
    assert stats["episodes"] == 3 and stats["errors"] == 0  # an episode cut off is run again, once


@pytest.mark.slow
def test_nav_narrates_an_episode_and_writes_its_files(tmp_path):
    out = tsnav("nav", "--episode", "val_unseen:3", "--out", str(tmp_path), "--set", "nav.max_steps=3")
    assert out.returncode == 0, out.stderr + out.stdout
    assert "plan" in out.stdout and "now sub-goal 1" in out.stdout and "SPL" in out.stdout
    record = json.loads((tmp_path / "record.json").read_text())
    assert set(record["metrics"]) == {"TL", "NE", "nDTW", "OSR", "SR", "SPL", "SDTW"}
    events = [json.loads(x) for x in (tmp_path / "events.jsonl").read_text().splitlines()]
    assert events[0]["type"] == "start" and events[-1]["type"] == "result"
    assert "plan" in {e["type"] for e in events}
    assert (tmp_path / "map.png").stat().st_size > 1000
    frames = {e["frame"] for e in events if e["type"] == "candidates"}
    assert frames and {int(p.stem) for p in (tmp_path / "views" / "val_unseen_0003").glob("*.jpg")} == frames
    viewed = tsnav("view", str(tmp_path))  # the folder is a run of one episode to the viewer
    assert viewed.returncode == 0, viewed.stderr
    assert (tmp_path / "view" / "index.html").stat().st_size > 1000


@pytest.mark.slow
def test_nav_follows_a_free_instruction_in_a_house_file_from_its_default_spot(tmp_path):
    from tsnav.world.generator import generate_house

    house = tmp_path / "my-house.json"  # read by the client and sent inline: the sim opens no paths
    house.write_text(json.dumps(generate_house(2003).to_dict()))
    out = tsnav(
        "nav",
        "Walk into the kitchen and stop at the fridge.",
        "--scene",
        str(house),
        "--out",
        str(tmp_path),
        "--set",
        "nav.max_steps=3",
    )
    assert out.returncode == 0, out.stderr + out.stdout
    record = json.loads((tmp_path / "record.json").read_text())
    assert "metrics" not in record  # no goal to score against
    assert record["end"] in ("stopped", "step budget", "no way")
    assert (tmp_path / "map.png").stat().st_size > 1000

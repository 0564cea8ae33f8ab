"""`tsnav eval --ids-from FILE`: exactly the listed episodes of a split, in the file's order; and the
human-written split evaluates like any other."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest

from tsnav.ops.local import free_port


def tsnav(*args: str, timeout: float = 600) -> subprocess.CompletedProcess:
    env = {**os.environ, "TSNAV__BUS__CONNECT": f'["tcp/127.0.0.1:{free_port()}"]'}  # no system there
    return subprocess.run(
        [sys.executable, "-m", "tsnav", *args], capture_output=True, text=True, timeout=timeout, env=env
    )


@pytest.mark.parametrize(
    ("lines", "message"),
    [
        ("val_seen_0003\nval_seen_9999\n", "split val_seen has no episode 'val_seen_9999'"),
        ("val_seen_0003\nval_seen_0003\n", "listed more than once"),
        ("# only a comment\n", "lists no episode ids"),
    ],
)
def test_bad_id_files_are_one_line_errors_before_anything_starts(tmp_path, lines, message):
    ids = tmp_path / "ids.txt"
    ids.write_text(lines)
    out = tsnav(
        "eval", "--split", "val_seen", "--ids-from", str(ids), "--out", str(tmp_path / "run"), timeout=60
    )
    assert out.returncode == 2, out.stderr
    assert message in out.stderr and "Traceback" not in out.stderr
    assert not (tmp_path / "run").exists()


def test_the_split_option_names_every_split():
    out = tsnav("eval", "--help", timeout=60)
    assert out.returncode == 0
    flat = " ".join(out.stdout.split())
    assert "human_dev" in flat and "--ids-from" in flat


@pytest.mark.slow
def test_eval_runs_exactly_the_listed_episodes_in_order(tmp_path):
    ids = tmp_path / "ids.txt"
    ids.write_text("train_0305\ntrain_0027  # a comment\n")
    out_dir = tmp_path / "run"
    out = tsnav(
        "eval", "--split", "train", "--ids-from", str(ids), "--out", str(out_dir), "--set", "nav.max_steps=3"
    )
    assert out.returncode == 0, out.stderr + out.stdout
    run = json.loads((out_dir / "run.json").read_text())
    assert run["episodes"] == ["train_0305", "train_0027"] and run["split"] == "train"
    assert run["segmenter"] == {"mirror": True, "groups": True}  # as the perception service reads
    done = [json.loads(x)["episode_id"] for x in (out_dir / "episodes.jsonl").read_text().splitlines()]
    assert sorted(done) == ["train_0027", "train_0305"]
    assert json.loads((out_dir / "stats.json").read_text())["episodes"] == 2


@pytest.mark.slow
def test_eval_on_the_human_split(tmp_path):
    out_dir = tmp_path / "human"
    out = tsnav(
        "eval",
        "--split",
        "human_dev",
        "--episodes",
        "1",
        "--out",
        str(out_dir),
        "--set",
        "nav.max_steps=3",
        "--set",
        "perception.segmenter_groups=false",
    )
    assert out.returncode == 0, out.stderr + out.stdout
    run = json.loads((out_dir / "run.json").read_text())
    assert run["segmenter"] == {"mirror": True, "groups": False}
    assert run["dataset"].startswith("tsnav-r2r-1.0/human_dev@") and run["episodes"] == ["human_dev_0000"]
    assert json.loads((out_dir / "stats.json").read_text())["episodes"] == 1

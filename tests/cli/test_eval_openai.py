"""`tsnav eval --backend openai`: the whole method through a REAL model server (llama.cpp serving Gemma 3
270M), over real processes, as a user runs it; then the same run replayed from the response cache.

A 270M model navigates badly, and that is fine: what is tested is that the path works. Every stage's
answer must come back schema-valid and be used (0 fallbacks), and the replay must reproduce the
records and every pose with 0 model calls and no server.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from tsnav.bench.llm import BUDGETS  # two audited decisions an episode: every stage, in minutes
from tsnav.ops.local import free_port

pytestmark = pytest.mark.slow
EPISODES = 1  # it plans, decides and is audited (BUDGETS): every stage; more only adds model time
# what differs between a run and its replay by definition: time, calls answered vs replayed, and what
# they cost (a replay spends nothing; the recording's price is unknown for a model without one)
BOOKKEEPING = ("wall_s", "latency_ms", "model_calls", "cache_hits", "cost_usd")


def tsnav_eval(out: Path, *args: str) -> subprocess.CompletedProcess:
    cmd = [sys.executable, "-m", "tsnav", "eval", "--split", "val_unseen", "--episodes", str(EPISODES)]
    cmd += ["--backend", "openai", "--out", str(out), *args]
    for item in BUDGETS:
        cmd += ["--set", item]
    env = {**os.environ, "TSNAV__BUS__CONNECT": f'["tcp/127.0.0.1:{free_port()}"]'}  # bring up its own
    return subprocess.run(cmd, capture_output=True, text=True, timeout=1200, env=env)


def records(out: Path) -> dict[str, dict]:
    return {r["episode_id"]: r for r in map(json.loads, (out / "episodes.jsonl").read_text().splitlines())}


def events(out: Path, episode: str) -> list[dict]:
    return [json.loads(line) for line in (out / "logs" / f"{episode}.jsonl").read_text().splitlines()]


def test_the_full_protocol_runs_on_a_real_model_and_replays_exactly(llama_server, tmp_path):
    cache = tmp_path / "cache"
    model = [f"llm.base_url={llama_server.url}", f"llm.model={llama_server.model}", f"llm.cache_dir={cache}"]
    run = tsnav_eval(tmp_path / "run", "--cache", "record", *(a for m in model for a in ("--set", m)))
    assert run.returncode == 0, run.stdout[-3000:] + run.stderr[-3000:]
    recorded = records(tmp_path / "run")
    assert len(recorded) == EPISODES and all(r["status"] == "ok" for r in recorded.values())
    manifest = json.loads((tmp_path / "run" / "run.json").read_text())
    assert {s: v["structured"] for s, v in manifest["llm"].items()} == dict.fromkeys(
        ("forward", "now", "backward"), "json_object"
    )  # probed once: llama-cpp-python's schema-constrained JSON
    stages = set()
    for episode, rec in recorded.items():
        assert rec["fallbacks"] == 0 and rec["model_calls"] >= 3 and rec["input_tokens"] > 0
        calls = [e["call"] for e in events(tmp_path / "run", episode) if e.get("call")]
        assert calls and all(not c["fallback"] and c["structured"] == "json_object" for c in calls)
        stages |= {c["stage"] for c in calls}
    assert stages == {"forward", "now", "backward"}  # every stage answered by the model, and used
    stats = json.loads((tmp_path / "run" / "stats.json").read_text())
    assert stats["model_calls_total"] == sum(r["model_calls"] for r in recorded.values())
    assert stats["cost_usd_total"] is None  # Gemma has no price in [llm.prices]: unknown, not made up

    nobody = [f"llm.base_url=http://127.0.0.1:{free_port()}/v1"]  # no server: every answer is replayed
    again = tsnav_eval(
        tmp_path / "replay", "--cache", "replay", *(a for m in [*model, *nobody] for a in ("--set", m))
    )
    assert again.returncode == 0, again.stdout[-3000:] + again.stderr[-3000:]
    replayed = records(tmp_path / "replay")
    for episode, rec in recorded.items():
        twin = replayed[episode]
        assert twin["model_calls"] == 0 and twin["cache_hits"] == rec["model_calls"] and twin["cost_usd"] == 0
        assert {k: v for k, v in twin.items() if k not in BOOKKEEPING} == {
            k: v for k, v in rec.items() if k not in BOOKKEEPING
        }
        poses = [e["pose"] for e in events(tmp_path / "run", episode) if e["type"] == "move"]
        assert poses == [e["pose"] for e in events(tmp_path / "replay", episode) if e["type"] == "move"]

"""`tsnav bench llm`: episodes per minute of the whole method through a real local model, against the
number of requests served at once.

For each concurrency level c, a local llama.cpp server is started as the `llm` service with c engines
(`llm.server.parallel`), a system is brought up with c sim workers and a planner and judge serving c
requests each, and the same episodes run c at a time. Level 1 is the baseline, measured in the same
run. On a machine with few cores the engines share them, so what c buys there is the overlap of one
episode's rendering and perception with another's model call; on a GPU server it is the server's
batching.
"""

from __future__ import annotations

import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from tsnav.dataset.episodes import load_split
from tsnav.evaluation.evaluate import RunFolder, evaluate
from tsnav.kernel.config import load
from tsnav.ops import local
from tsnav.ops.run_system import system_for_run

ALIAS = "gemma-3-270m"
BUDGETS = (  # short episodes that still plan, decide and audit (as the CI test of this path)
    "nav.max_steps=2",
    "nav.steps_per_sub_goal=0",
    "nav.max_subgoal_steps=1",
    "nav.max_subgoal_decisions=2",
    "nav.max_look_arounds=1",
    "nav.max_backtracks=1",
    "nav.max_stays=1",
)


def _level(c: int, episodes: list, gguf: str, say: Callable[[str], None]) -> dict[str, Any]:
    """One concurrency level's row: the episodes timed running `c` at a time, on a fresh local model server
    with `c` engines and a system of its own."""
    port = local.free_port()
    server = [f"llm.server.port={port}", f"llm.server.parallel={c}", f"llm.server.alias={ALIAS}"]
    if gguf:
        server.append(f"llm.server.gguf={gguf}")
    model = local.start([("llm", [a for s in server for a in ("--set", s)])], "benchllm", timeout=300)
    try:
        overrides = [
            *BUDGETS,
            "planner.forward_backend=openai",
            "planner.now_backend=openai",
            "judge.backend=openai",
            f"planner.concurrency={c}",
            f"judge.concurrency={c}",
            f"llm.base_url=http://127.0.0.1:{port}/v1",
            f"llm.model={ALIAS}",
            f'bus.connect=["tcp/127.0.0.1:{local.free_port()}"]',  # nobody there: a system of its own
        ]
        cfg = load(overrides=overrides, env={})
        with tempfile.TemporaryDirectory(prefix="tsnav-bench-llm-") as tmp:
            folder = RunFolder(Path(tmp), {"bench": "llm", "concurrency": c}, resume=False)
            with system_for_run(cfg, c, say) as client:
                client.preflight()
                t0 = time.perf_counter()
                stats = evaluate(client, episodes, folder, cfg.nav, c)
                wall = time.perf_counter() - t0
    finally:
        local.stop(model)
    done = stats.get("episodes", 0)
    return {
        "concurrency": c,
        "episodes": done,
        "errors": stats.get("errors", 0),
        "wall_s": round(wall, 2),
        "episodes_per_min": round(60 * done / wall, 3) if wall > 0 else 0.0,
        "model_calls": stats.get("model_calls_total", 0),
        "fallbacks": stats.get("fallbacks_total", 0),
    }


def run_llm_bench(
    levels: tuple[int, ...] = (1, 2, 4),
    episodes: int = 4,
    split: str = "val_seen",
    gguf: str = "",
    say: Callable[[str], None] = lambda _text: None,
) -> dict[str, Any]:
    """Episodes per minute at each concurrency level, and each as a ratio to level 1 of this run."""
    eps = load_split(split)[:episodes]
    rows = []
    for c in levels:
        say(f"concurrency {c}")
        rows.append(_level(c, eps, gguf, say))
    base = next((r["episodes_per_min"] for r in rows if r["concurrency"] == 1), None)
    for r in rows:
        r["vs_concurrency_1"] = round(r["episodes_per_min"] / base, 3) if base else None
    return {"split": split, "episodes": [e.episode_id for e in eps], "model": gguf or ALIAS, "levels": rows}

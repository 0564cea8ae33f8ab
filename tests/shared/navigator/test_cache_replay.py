"""`--cache replay`: an episode reasoned by a real model (llama.cpp serving Gemma 3 270M) reruns from the
response cache with zero model calls and the same result, down to every low-level position."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from tsnav.config import TsnavConfig
from tsnav.dataset.episodes import find_episode
from tsnav.local import free_port
from tsnav.navigator.config import NavConfig
from tsnav.navigator.episode import run_episode
from tsnav.navigator.inprocess import InProcessServices
from tsnav.services.planner.config import JudgeConfig, LLMConfig, PlannerConfig

pytestmark = pytest.mark.slow
TIMING = ("wall_s", "latency_ms")


def run(cfg: TsnavConfig):
    services = InProcessServices(cfg)
    try:
        return run_episode(
            services, NavConfig(max_steps=2, max_subgoal_steps=1), find_episode("val_unseen:3")
        )
    finally:
        services.close()


def test_an_episode_replays_exactly_from_the_cache(llama_server, tmp_path):
    llm = LLMConfig(
        model=llama_server.model,
        base_url=llama_server.url,
        max_tokens=64,
        timeout_s=120,
        cache="record",
        cache_dir=str(tmp_path / "cache"),
    )
    cfg = TsnavConfig(
        planner=PlannerConfig(forward_backend="openai", now_backend="openai"),
        judge=JudgeConfig(backend="openai"),
        llm=llm,
    )
    recorded, path = run(cfg)
    assert recorded["status"] == "ok" and recorded["calls"] >= 3
    assert recorded["backends"] == {"forward": "openai", "now": "openai", "backward": "openai"}
    assert recorded["input_tokens"] > 0  # the model really answered

    nobody = f"http://127.0.0.1:{free_port()}/v1"  # the server is not asked: nothing listens here
    replayed, again = run(replace(cfg, llm=replace(llm, cache="replay", base_url=nobody)))
    assert {k: v for k, v in replayed.items() if k not in TIMING} == {
        k: v for k, v in recorded.items() if k not in TIMING
    }
    assert np.array_equal(path, again)

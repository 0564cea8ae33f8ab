"""Planner settings: the `[planner]` section of the configuration."""

from __future__ import annotations

from dataclasses import dataclass

from tsnav.kernel.fields import setting


@dataclass(frozen=True)
class PlannerConfig:
    forward_backend: str = setting(
        "reasoner for look forward: rules (offline, deterministic) or openai", "rules"
    )
    now_backend: str = setting("reasoner for look now: rules or openai", "rules")
    max_candidates: int = setting("candidates a look-now request may carry; more is a bad request", 12)
    max_instruction_words: int = setting("longer instructions are refused with a bad_request error", 5000)
    concurrency: int = setting(
        "requests served at once; 0: llm.concurrency when a stage uses openai, else 1", 0
    )
    inbox: int = setting("requests waiting beyond those being served; more are answered busy at once", 64)

"""Planner and judge settings: the `[planner]` and `[judge]` sections of the configuration."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any


def _help(text: str, default: Any) -> Any:
    return field(default=default, metadata={"help": text})


@dataclass(frozen=True)
class PlannerConfig:
    forward_backend: str = _help("reasoner for look forward: rules (offline, deterministic)", "rules")
    now_backend: str = _help("reasoner for look now: rules (offline, deterministic)", "rules")
    max_candidates: int = _help("candidates a look-now request may carry; more is a bad request", 12)
    max_instruction_words: int = _help("longer instructions are refused with a bad_request error", 5000)


@dataclass(frozen=True)
class JudgeConfig:
    backend: str = _help("reasoner for look backward: rules (offline, deterministic)", "rules")
    max_replay: int = _help("replay steps kept (the most recent); older ones are dropped and counted", 200)

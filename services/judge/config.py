"""Judge settings: the `[judge]` section of the configuration."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any


def _help(text: str, default: Any) -> Any:
    return field(default=default, metadata={"help": text})


@dataclass(frozen=True)
class JudgeConfig:
    backend: str = _help("reasoner for look backward: rules (offline, deterministic) or openai", "rules")
    max_replay: int = _help("replay steps kept (the most recent); older ones are dropped and counted", 200)
    concurrency: int = _help("audits served at once; 0: llm.concurrency with openai, else 1", 0)
    inbox: int = _help("audits waiting beyond those being served; more are answered busy at once", 64)

"""Judge settings: the `[judge]` section of the configuration."""

from __future__ import annotations

from dataclasses import dataclass

from tsnav.kernel.fields import setting


@dataclass(frozen=True)
class JudgeConfig:
    backend: str = setting("reasoner for look backward: rules (offline, deterministic) or openai", "rules")
    max_replay: int = setting("replay steps kept (the most recent); older ones are dropped and counted", 200)
    concurrency: int = setting("audits served at once; 0: llm.concurrency with openai, else 1", 0)
    inbox: int = setting("audits waiting beyond those being served; more are answered busy at once", 64)

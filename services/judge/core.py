"""The judge core, no Zenoh in it: an audit request map in, a verdict map out (look backward).

The backend audits the replay within the request's deadline; one that fails, answers outside the
schema or runs out of time gets the deterministic, logged fallback: look_around with confidence 0 (it
gathers evidence without committing to anything).
"""

from __future__ import annotations

import logging
from typing import Any

from tsnav.llm import wire
from tsnav.llm.calls import call_stage
from tsnav.llm.config import LLMConfig
from tsnav.llm.schemas import BackwardAnswer
from tsnav.llm.stages import make_backend, model_backed, stages_info
from tsnav.services.judge.config import JudgeConfig

log = logging.getLogger("tsnav.judge")


class Judge:
    def __init__(self, cfg: JudgeConfig | None = None, llm: LLMConfig | None = None):
        self.cfg = cfg or JudgeConfig()
        self.llm = llm or LLMConfig()
        self.backend = make_backend(self.cfg.backend, self.llm)

    def concurrency(self) -> int:
        """Audits served at once: judge.concurrency when set, else llm.concurrency if model-backed, else 1."""
        if self.cfg.concurrency > 0:
            return self.cfg.concurrency
        return self.llm.concurrency if model_backed(self.backend) else 1

    def info(self, msg: dict[str, Any], deadline: float | None = None) -> dict[str, Any]:
        """The `judge/info` reply: what answers look backward, with its budget (the endpoint is checked)."""
        stages = stages_info({"backward": self.backend}, self.llm)
        return {"service": "judge", "stages": stages, "concurrency": self.concurrency()}

    def backward(self, msg: dict[str, Any], deadline: float | None = None) -> dict[str, Any]:
        """The audit's verdict map with its call record and how many old replay steps were dropped; a failed
        backend gets the look_around fallback."""
        req, dropped = wire.backward_request(msg, self.cfg.max_replay)
        if dropped:
            log.info(
                "judge: kept the last %d replay steps, dropped %d older ones", self.cfg.max_replay, dropped
            )

        def fallback(error: str) -> BackwardAnswer:
            return BackwardAnswer("unknown", "unknown", "look_around", 0, f"fallback ({error})")

        backend = self.backend
        answer, record = call_stage(
            "backward", backend, lambda call: backend.backward(req, call), fallback, deadline, log
        )
        return {**wire.answer_map(answer), "call": record, "replay_dropped": dropped}

"""The planner and judge cores, no Zenoh in them: a stage request map in, an answer map out.

Each call runs its stage's backend, checks the answer against the stage's schema, and records the call
(backend, model, prompt version, latency, tokens). A backend that fails or answers outside the schema
gets a deterministic, logged fallback — never a random choice, never a crash:
- forward: the `rules` decomposition of the instruction;
- now: the candidate most straight ahead, not complete, the landmark assumed 5 m away;
- backward: look_around with confidence 0 (it gathers evidence without committing to anything).
Backends that can retry with the validation error shown to the model (the OpenAI-compatible one) do
so themselves before giving up.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable
from typing import Any

from tsnav.services.planner import wire
from tsnav.services.planner.backends.base import Backend
from tsnav.services.planner.config import JudgeConfig, LLMConfig, PlannerConfig
from tsnav.services.planner.schemas import (
    HERE,
    BackwardAnswer,
    ForwardAnswer,
    NowAnswer,
    SchemaError,
    SubGoal,
)

log = logging.getLogger("tsnav.planner")


def make_backend(name: str, llm: LLMConfig | None = None) -> Backend:
    if name == "rules":
        from tsnav.services.planner.backends.rules import RulesBackend

        return RulesBackend()
    if name == "openai":
        import os
        from pathlib import Path

        from tsnav.services.planner.backends.cache import ResponseCache
        from tsnav.services.planner.backends.openai_backend import OpenAIBackend

        llm = llm or LLMConfig()
        cache = None if llm.cache == "off" else ResponseCache(Path(llm.cache_dir).expanduser(), llm.cache)
        return OpenAIBackend(
            llm.model or None,
            llm.base_url or None,
            os.environ.get(llm.api_key_env),
            timeout=llm.timeout_s,
            max_retries=llm.max_retries,
            json_mode=llm.json_mode,
            images=llm.images,
            image_size=llm.image_size,
            image_detail=llm.image_detail,
            max_tokens=llm.max_tokens,
            temperature=llm.temperature,
            cache=cache,
        )
    raise ValueError(f"unknown backend {name!r} (rules, openai)")


def call_stage(
    stage: str,
    backend: Backend,
    run: Callable[[], Any],
    fallback: Callable[[str], Any],
    logger: logging.Logger = log,
) -> tuple[Any, dict]:
    """(answer, call record): run() timed and recorded, or fallback(error) when the backend fails.

    Shared with the perception service's captions, so every model call is recorded the same way.
    """
    t = time.perf_counter()
    error = None
    try:
        answer = run()
    except (SchemaError, ValueError, RuntimeError, TimeoutError) as exc:
        error = f"{type(exc).__name__}: {exc}"
        logger.warning("%s backend %s failed (%s); using the fallback", stage, backend.name, error)
        answer = fallback(error)
    record = {
        "stage": stage,
        "backend": backend.name,
        "model": getattr(backend, "model", None),
        "prompt": getattr(backend, "prompt_id", lambda s: None)(stage),
        "latency_ms": round((time.perf_counter() - t) * 1000, 3),
        "input_tokens": getattr(backend, "last_input_tokens", 0),
        "output_tokens": getattr(backend, "last_output_tokens", 0),
        "fallback": error is not None,
        "error": error,
    }
    return answer, record


class Planner:
    def __init__(self, cfg: PlannerConfig | None = None, llm: LLMConfig | None = None):
        self.cfg = cfg or PlannerConfig()
        self.forward_backend = make_backend(self.cfg.forward_backend, llm)
        self.now_backend = make_backend(self.cfg.now_backend, llm)

    def forward(self, msg: dict[str, Any]) -> dict[str, Any]:
        req = wire.forward_request(msg, self.cfg.max_instruction_words)

        def fallback(_error: str) -> ForwardAnswer:
            from tsnav.services.planner.backends.rules_forward import split_instruction

            return ForwardAnswer(
                tuple(SubGoal(s.text, s.landmarks) for s in split_instruction(req.instruction))
            )

        answer, record = call_stage(
            "forward", self.forward_backend, lambda: self.forward_backend.forward(req), fallback
        )
        return {**wire.answer_map(answer), "call": record}

    def now(self, msg: dict[str, Any]) -> dict[str, Any]:
        req = wire.now_request(msg, self.cfg.max_candidates)

        def fallback(error: str) -> NowAnswer:
            ahead = min(req.candidates, key=lambda c: (abs(c.heading), c.index))
            return NowAnswer(
                f"fallback ({error}): the candidate most straight ahead",
                5.0,
                req.candidates.index(ahead),
                False,
            )

        answer, record = call_stage("now", self.now_backend, lambda: self.now_backend.now(req), fallback)
        bad = None  # a backend bug must not reach the sim
        if not HERE <= answer.choice < len(req.candidates):
            bad = "choice out of range"
        elif answer.choice == HERE and not answer.complete:
            bad = "stays without completing"
        if bad:
            answer, record["fallback"], record["error"] = fallback(bad), True, bad
        return {**wire.answer_map(answer), "call": record}


class Judge:
    def __init__(self, cfg: JudgeConfig | None = None, llm: LLMConfig | None = None):
        self.cfg = cfg or JudgeConfig()
        self.backend = make_backend(self.cfg.backend, llm)

    def backward(self, msg: dict[str, Any]) -> dict[str, Any]:
        req, dropped = wire.backward_request(msg, self.cfg.max_replay)
        if dropped:
            log.info(
                "judge: kept the last %d replay steps, dropped %d older ones", self.cfg.max_replay, dropped
            )

        def fallback(error: str) -> BackwardAnswer:
            return BackwardAnswer("unknown", "unknown", "look_around", 0, f"fallback ({error})")

        answer, record = call_stage("backward", self.backend, lambda: self.backend.backward(req), fallback)
        return {**wire.answer_map(answer), "call": record, "replay_dropped": dropped}

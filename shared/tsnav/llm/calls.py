"""One stage answer's deadline and bill, and the record every reasoner call leaves (planner, judge, describer).

A `Call` travels with one stage answer: the monotonic time it is due by (from the request's
`deadline_s`), and what it cost — model calls made, cache hits, tokens, dollars (None when the model has
no price), the structured-output mode used. `call_stage` runs a backend with it and turns the outcome
into the call record the navigator keeps, or into the stage's deterministic fallback when the backend
fails (transport, schema, deadline), saying why.
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from tsnav.llm.schemas import SchemaError

log = logging.getLogger("tsnav.llm")


class DeadlineExpired(TimeoutError):
    """The stage's budget is spent: no further model call may start."""


@dataclass
class Call:
    deadline: float | None = None  # time.monotonic() the answer is due by; None: no deadline
    tries: int = 0  # requests sent, failed ones included (at most llm.attempts)
    model_calls: int = 0  # requests answered (cache hits excluded)
    cache_hits: int = 0
    input_tokens: int = 0
    output_tokens: int = 0
    cost_usd: float | None = 0.0  # None once a call had no known price
    structured: str | None = None  # the structured-output mode the answer was asked in

    def remaining(self) -> float:
        """Seconds left before the deadline (negative once it has passed; inf without one)."""
        return math.inf if self.deadline is None else self.deadline - time.monotonic()

    def bill(self, input_tokens: int, output_tokens: int, price: tuple[float, float] | None) -> None:
        """Adds one model call's usage; its price is USD per million input and output tokens."""
        self.model_calls += 1
        self.input_tokens += input_tokens
        self.output_tokens += output_tokens
        if price is None or self.cost_usd is None:
            self.cost_usd = None
        else:
            self.cost_usd += (input_tokens * price[0] + output_tokens * price[1]) / 1e6

    def replayed(self, input_tokens: int, output_tokens: int) -> None:
        """A cache hit: its tokens are recorded (the answer saw them), but nothing was paid."""
        self.cache_hits += 1
        self.input_tokens += input_tokens
        self.output_tokens += output_tokens


def call_stage(
    stage: str,
    backend: Any,
    run: Callable[[Call], Any],
    fallback: Callable[[str], Any],
    deadline: float | None = None,
    logger: logging.Logger = log,
) -> tuple[Any, dict[str, Any]]:
    """(answer, call record): run(call) timed and billed, or fallback(error) when the backend fails."""
    call = Call(deadline)
    t = time.perf_counter()
    error, timed_out = None, False
    try:
        answer = run(call)
    except (SchemaError, ValueError, RuntimeError, TimeoutError) as exc:
        error, timed_out = f"{type(exc).__name__}: {exc}", isinstance(exc, TimeoutError)
        logger.warning("%s backend %s failed (%s); using the fallback", stage, backend.name, error)
        answer = fallback(error)
    latency = time.perf_counter() - t
    record = {
        "stage": stage,
        "backend": backend.name,
        "model": getattr(backend, "model", None),
        "prompt": backend.prompt_id(stage),
        "structured": call.structured,
        "latency_ms": round(latency * 1000, 3),
        "model_calls": call.model_calls,
        "cache_hits": call.cache_hits,
        "input_tokens": call.input_tokens,
        "output_tokens": call.output_tokens,
        "cost_usd": None if call.cost_usd is None else round(call.cost_usd, 8),
        "fallback": error is not None,
        "error": error,
        "timed_out": timed_out,
    }
    return answer, record

"""The planner core, no Zenoh in it: a stage request map in, an answer map out (look forward, look now).

Each call runs its stage's backend within the request's deadline, checks the answer against the stage's
schema, and records the call (backend, model, prompt version, latency, tokens, cost). A backend that
fails, answers outside the schema or runs out of time gets a deterministic, logged fallback — never a
random choice, never a crash:
- forward: the `rules` decomposition of the instruction;
- now: the candidate most straight ahead, not complete, the landmark assumed 5 m away.
Backends that can retry with the validation error shown to the model (the OpenAI-compatible one) do
so themselves before giving up.
"""

from __future__ import annotations

from typing import Any

from tsnav.llm import wire
from tsnav.llm.calls import call_stage
from tsnav.llm.config import LLMConfig
from tsnav.llm.schemas import HERE, ForwardAnswer, NowAnswer, SubGoal
from tsnav.llm.stages import Backend, make_backend, model_backed, stages_info
from tsnav.services.planner.config import PlannerConfig


class Planner:
    def __init__(self, cfg: PlannerConfig | None = None, llm: LLMConfig | None = None):
        self.cfg = cfg or PlannerConfig()
        self.llm = llm or LLMConfig()
        self.forward_backend = make_backend(self.cfg.forward_backend, self.llm)
        self.now_backend: Backend = (
            self.forward_backend
            if self.cfg.now_backend == self.cfg.forward_backend
            else make_backend(self.cfg.now_backend, self.llm)
        )

    def concurrency(self) -> int:
        """Requests served at once: planner.concurrency when set, else llm.concurrency when either stage's
        reasoner is model-backed, else 1."""
        if self.cfg.concurrency > 0:
            return self.cfg.concurrency
        backed = model_backed(self.forward_backend) or model_backed(self.now_backend)
        return self.llm.concurrency if backed else 1

    def info(self, msg: dict[str, Any], deadline: float | None = None) -> dict[str, Any]:
        """What answers each stage, with its budget; the endpoint is checked (the first call probes it)."""
        stages = stages_info({"forward": self.forward_backend, "now": self.now_backend}, self.llm)
        return {"service": "planner", "stages": stages, "concurrency": self.concurrency()}

    def forward(self, msg: dict[str, Any], deadline: float | None = None) -> dict[str, Any]:
        """The look-forward answer map (sub-instructions) with its call record; a failed backend gets the
        `rules` decomposition."""
        req = wire.forward_request(msg, self.cfg.max_instruction_words)

        def fallback(_error: str) -> ForwardAnswer:
            from tsnav.services.planner.backends.rules_forward import split_instruction

            return ForwardAnswer(
                tuple(SubGoal(s.text, s.landmarks) for s in split_instruction(req.instruction))
            )

        backend = self.forward_backend
        answer, record = call_stage(
            "forward", backend, lambda call: backend.forward(req, call), fallback, deadline
        )
        return {**wire.answer_map(answer), "call": record}

    def now(self, msg: dict[str, Any], deadline: float | None = None) -> dict[str, Any]:
        """The look-now answer map with its call record; a failed backend or an invalid choice falls back to
        the candidate most straight ahead."""
        req = wire.now_request(msg, self.cfg.max_candidates)

        def fallback(error: str) -> NowAnswer:
            ahead = min(req.candidates, key=lambda c: (abs(c.heading), c.index))
            return NowAnswer(
                f"fallback ({error}): the candidate most straight ahead",
                5.0,
                req.candidates.index(ahead),
                False,
            )

        backend = self.now_backend
        answer, record = call_stage("now", backend, lambda call: backend.now(req, call), fallback, deadline)
        bad = None  # a backend bug must not reach the sim
        if not HERE <= answer.choice < len(req.candidates):
            bad = "choice out of range"
        elif answer.choice == HERE and not answer.complete:
            bad = "stays without completing"
        if bad:
            answer, record["fallback"], record["error"] = fallback(bad), True, bad
        return {**wire.answer_map(answer), "call": record}

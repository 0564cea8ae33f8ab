"""The `rules` backend: a transparent, deterministic reasoner for offline runs and tests, not an LLM.

Look forward splits the instruction with ``rules_forward.split_instruction``; look now scores the candidates
with ``rules_now.decide_now``; look backward audits the replay with ``rules_backward.decide_backward``. Every
input is what an MLLM would see (``base.py``): no simulator ground truth.
"""

from __future__ import annotations

from tsnav.llm.calls import Call
from tsnav.llm.schemas import (
    BackwardAnswer,
    ForwardAnswer,
    NowAnswer,
    SchemaError,
    SubGoal,
)
from tsnav.llm.stages import Backend, BackwardRequest, ForwardRequest, NowRequest
from tsnav.services.planner.backends.rules_backward import decide_backward
from tsnav.services.planner.backends.rules_forward import split_instruction
from tsnav.services.planner.backends.rules_now import Similarity, decide_now, lexical_similarity


class RulesBackend(Backend):
    name = "rules"

    def __init__(self, similarity: Similarity = lexical_similarity) -> None:
        self.similarity = similarity

    def forward(self, request: ForwardRequest, call: Call | None = None) -> ForwardAnswer:
        """The instruction split into sub-instructions; SchemaError for an empty one."""
        try:
            subs = split_instruction(request.instruction)
        except ValueError as e:
            raise SchemaError(str(e)) from e
        return ForwardAnswer(tuple(SubGoal(s.text, s.landmarks) for s in subs))

    def now(self, request: NowRequest, call: Call | None = None) -> NowAnswer:
        """The look-now answer of ``rules_now.decide_now``."""
        return decide_now(request, similarity=self.similarity)

    def backward(self, request: BackwardRequest, call: Call | None = None) -> BackwardAnswer:
        """The look-backward audit of ``rules_backward.decide_backward``."""
        return decide_backward(request, similarity=self.similarity)

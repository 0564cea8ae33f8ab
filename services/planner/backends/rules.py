"""The `rules` backend: a transparent, deterministic reasoner for offline runs and tests, not an LLM.

Look forward splits the instruction with ``rules_forward.split_instruction`` and joins each sub-instruction
that is only a turn to the next (``group_bare_turns``); look now scores the candidates
with ``rules_now.decide_now``; look backward audits the replay with ``rules_backward.decide_backward``. Every
input is what an MLLM would see (``base.py``): no simulator ground truth.
"""

from __future__ import annotations

import re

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
from tsnav.services.planner.backends.rules_forward import SubInstruction, split_instruction
from tsnav.services.planner.backends.rules_now import Similarity, decide_now, direction_of, lexical_similarity


def group_bare_turns(subs: list[SubInstruction]) -> list[SubInstruction]:
    """A sub-instruction that is only a direction ("Turn right.") joined to the next one that names
    something: one step can make the turn and head for it, where two would each cost a step."""
    out: list[SubInstruction] = []
    i = 0
    while i < len(subs):
        s = subs[i]
        d = direction_of(s.text)
        if not s.landmarks and d is not None and d.bare and i + 1 < len(subs) and subs[i + 1].landmarks:
            nxt = subs[i + 1]
            rest = re.sub(r"^(?:and then|and|then)\b,?\s*", "", nxt.text, flags=re.IGNORECASE)
            joined = f"{s.text.rstrip(' .,;')}, then {rest[:1].lower()}{rest[1:]}"
            out.append(SubInstruction(joined, nxt.landmarks))
            i += 2
        else:
            out.append(s)
            i += 1
    return out


def plan(instruction: str) -> ForwardAnswer:
    """Look forward without a model: the split, with each bare turn joined to what follows it."""
    return ForwardAnswer(
        tuple(SubGoal(s.text, s.landmarks) for s in group_bare_turns(split_instruction(instruction)))
    )


class RulesBackend(Backend):
    name = "rules"

    def __init__(self, similarity: Similarity = lexical_similarity) -> None:
        self.similarity = similarity

    def forward(self, request: ForwardRequest, call: Call | None = None) -> ForwardAnswer:
        try:
            return plan(request.instruction)
        except ValueError as e:
            raise SchemaError(str(e)) from e

    def now(self, request: NowRequest, call: Call | None = None) -> NowAnswer:
        return decide_now(request, similarity=self.similarity)

    def backward(self, request: BackwardRequest, call: Call | None = None) -> BackwardAnswer:
        return decide_backward(request, similarity=self.similarity)

"""What every planner/judge backend answers, from what the agent can know.

The requests carry only what an MLLM would see: the instruction, the candidates' views and
descriptions, the textual history and replay. Nothing here can hold the simulator's ground truth
(goal, reference path, geodesics), so swapping the offline `rules` reasoner for GPT-5 changes nothing
the agent can know.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass, field
from importlib.metadata import entry_points
from typing import TYPE_CHECKING

import numpy as np

from tsnav.llm.calls import Call
from tsnav.llm.schemas import BackwardAnswer, ForwardAnswer, NowAnswer

if TYPE_CHECKING:
    from tsnav.llm.config import LLMConfig

REASONERS = "tsnav.reasoners"  # the entry-point group backends register in (pyproject.toml)


@dataclass(frozen=True)
class SeenObject:
    name: str  # "white refrigerator"
    heading: float  # radians clockwise-positive from the agent
    distance: float  # metres


@dataclass(frozen=True)
class Candidate:
    index: int
    heading: float  # radians clockwise-positive from the agent's heading
    heading_word: str  # "slightly left"
    distance: float  # metres to the waypoint
    description: str
    objects: tuple[SeenObject, ...] = ()
    room: str | None = None  # the room the agent is in, as the describer saw it
    leads_to: str | None = None  # the room this candidate leads into, if another
    image: np.ndarray | None = field(default=None, compare=False, repr=False)  # (H, W, 3) uint8


@dataclass(frozen=True)
class ForwardRequest:
    instruction: str
    initial_candidates: tuple[Candidate, ...] = ()


@dataclass(frozen=True)
class NowRequest:
    sub_instruction: str
    landmarks: tuple[str, ...]
    candidates: tuple[Candidate, ...]
    history: tuple[str, ...] = ()  # one line per earlier decision, oldest first
    next_sub_instruction: str | None = None


@dataclass(frozen=True)
class ReplayStep:
    """One visited viewpoint of the trajectory, as the judge sees it."""

    seen: str  # what was described there (the chosen candidate's description)
    room: str | None
    distance_m: float  # walked to get there
    turn_deg: float  # turned before walking, clockwise-positive
    objects: tuple[str, ...] = ()
    sub_goal: int | None = None  # which sub-instruction (0-based) the agent was following there


@dataclass(frozen=True)
class BackwardRequest:
    finished: tuple[str, ...]
    current: str
    current_landmarks: tuple[str, ...]
    replay: tuple[ReplayStep, ...]


class Backend(ABC):
    """A reasoner for the three stages. Answers must be valid (schemas.py) or raise SchemaError; each
    stage gets the `Call` it answers within (its deadline) and bills what it spends to it."""

    name: str = "backend"
    model: str | None = None

    @classmethod
    def from_config(cls, llm: LLMConfig) -> Backend:
        """The backend for the `[llm]` settings (ones that need none ignore them)."""
        return cls()

    def prompt_id(self, stage: str) -> str | None:
        """The prompt template a stage's answers come from (None: the reasoner uses no prompt)."""
        return None

    def preflight(self) -> dict:
        """What the reasoner will answer with, checked before any episode (raises when it cannot)."""
        return {}

    @abstractmethod
    def forward(self, request: ForwardRequest, call: Call) -> ForwardAnswer:
        """The instruction split into sub-instructions with their landmarks (look forward)."""
        ...

    @abstractmethod
    def now(self, request: NowRequest, call: Call) -> NowAnswer:
        """Which candidate to go to, and whether the sub-goal is complete (look now)."""
        ...

    @abstractmethod
    def backward(self, request: BackwardRequest, call: Call) -> BackwardAnswer:
        """The audit of the trajectory so far, and what to do next (look backward)."""
        ...


def reasoner_names() -> list[str]:
    """The names backends are registered under, sorted."""
    return sorted(ep.name for ep in entry_points(group=REASONERS))


def make_backend(name: str, llm: LLMConfig) -> Backend:
    """The reasoner registered under `name` (rules, openai, ...), built from the `[llm]` settings."""
    found = [ep for ep in entry_points(group=REASONERS) if ep.name == name]
    if not found:
        raise ValueError(f"unknown backend {name!r} ({', '.join(reasoner_names())})")
    return found[0].load().from_config(llm)


def model_backed(backend: Backend) -> bool:
    """Whether answers cost model calls (and so get the model's budget and concurrency)."""
    return backend.model is not None


def stages_info(backends: dict[str, Backend], llm: LLMConfig) -> dict[str, dict]:
    """{stage: what answers it}, each checked once per distinct backend (its endpoint reached, its
    structured-output mode found): a service's `info` reply, read by the navigator before any episode."""
    checked: dict[int, dict] = {}
    out: dict[str, dict] = {}
    for stage, backend in backends.items():
        if id(backend) not in checked:
            try:
                checked[id(backend)] = {"ok": True, **backend.preflight()}
            except (RuntimeError, ValueError, TimeoutError, LookupError) as exc:
                checked[id(backend)] = {"ok": False, "error": str(exc)}
        out[stage] = {
            "backend": backend.name,
            "model": backend.model,
            "budget_s": llm.budget_s(stage) if model_backed(backend) else None,
            **checked[id(backend)],
        }
    return out

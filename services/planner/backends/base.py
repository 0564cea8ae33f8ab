"""What every planner/judge backend answers, from what the agent can know.

The requests carry only what an MLLM would see: the instruction, the candidates' views and
descriptions, the textual history and replay. Nothing here can hold the simulator's ground truth
(goal, reference path, geodesics), so swapping the offline `rules` reasoner for GPT-5 changes nothing
the agent can know.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass, field

import numpy as np

from tsnav.services.planner.schemas import BackwardAnswer, ForwardAnswer, NowAnswer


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
    """A reasoner for the three stages. Answers must be valid (schemas.py) or raise SchemaError."""

    name: str = "backend"

    @abstractmethod
    def forward(self, request: ForwardRequest) -> ForwardAnswer: ...

    @abstractmethod
    def now(self, request: NowRequest) -> NowAnswer: ...

    @abstractmethod
    def backward(self, request: BackwardRequest) -> BackwardAnswer: ...

"""Baselines that frame the method's numbers; both are named in every result they produce.

- `random`: a seeded random walk over the predicted candidates (seeded by the episode id, so reruns
  agree), 3 to 8 decisions, then STOP. It reads no ground truth.
- `oracle`: an upper bound for the candidates perception predicts. At each pose it takes the candidate
  whose waypoint is geodesically closest to the goal and stops when none gets closer by 0.25 m or the
  goal is within 1 m. It READS GROUND TRUTH (the goal, through the sim's geodesic distances).
"""

from __future__ import annotations

import math
import random
from typing import Any

import numpy as np

from tsnav.navigator.config import NavConfig
from tsnav.navigator.loop import EpisodeSpec, EventSink, FrameSink, Navigator, NavResult

AGENTS = ("three-step", "random", "oracle")
RANDOM_DECISIONS = (3, 8)
ORACLE_GAIN_M = 0.25
ORACLE_STOP_M = 1.0


class _Baseline:
    def __init__(self, services, cfg: NavConfig, worker: int, sink: EventSink | None):
        self.s, self.cfg, self.worker, self.sink = services, cfg, worker, sink

    def _emit(self, kind: str, **fields: Any) -> None:
        if self.sink is not None:
            self.sink({"type": kind, "episode_id": self._ep, **fields})

    def _stop(self, result: NavResult) -> NavResult:
        self.s.action(self.worker, "STOP")
        result.stopped, result.end = True, "stopped"
        self._emit("result", stopped=True, end=result.end, decisions=result.decisions)
        return result


class RandomAgent(_Baseline):
    def run(self, spec: EpisodeSpec) -> NavResult:
        """One episode of 3 to 8 seeded random moves among the predicted candidates, then STOP."""
        self._ep = spec.episode_id
        rng = random.Random(spec.episode_id)
        result = NavResult(spec.episode_id, stopped=False, end="step budget")
        obs = self.s.reset(self.worker, spec.reset_map())
        for _ in range(rng.randint(*RANDOM_DECISIONS)):
            cands = self.s.candidates(obs["panorama"], "none")
            if not cands:
                break
            c = rng.choice(cands)
            result.decisions += 1
            self._emit("decision", sub_goal=0, choice=c["index"], thought="random")
            obs = self.s.move_to(self.worker, c["heading"], c["distance"])
        return self._stop(result)


class OracleAgent(_Baseline):
    def __init__(self, services, cfg: NavConfig, worker: int, sink: EventSink | None, goal):
        super().__init__(services, cfg, worker, sink)
        self.goal = (float(goal[0]), float(goal[1]))

    def run(self, spec: EpisodeSpec) -> NavResult:
        """One episode of moves to the candidate geodesically closest to the goal, until none gets
        ORACLE_GAIN_M closer or the goal is within ORACLE_STOP_M."""
        self._ep = spec.episode_id
        result = NavResult(spec.episode_id, stopped=False, end="step budget")
        obs = self.s.reset(self.worker, spec.reset_map())
        while result.decisions < self.cfg.max_steps:
            p = obs["pose"]
            here = float(self.s.geodesic(self.worker, self.goal, np.array([[p["x"], p["y"]]]))[0])
            cands = self.s.candidates(obs["panorama"], "none")
            if here < ORACLE_STOP_M or not cands:
                return self._stop(result)
            yaw = [p["heading"] - c["heading"] for c in cands]  # clockwise-positive relative -> world
            ends = np.array(
                [
                    [p["x"] + c["distance"] * math.cos(a), p["y"] + c["distance"] * math.sin(a)]
                    for c, a in zip(cands, yaw, strict=True)
                ]
            )
            geo = self.s.geodesic(self.worker, self.goal, ends)
            k = int(np.argmin(geo))
            if geo[k] > here - ORACLE_GAIN_M:
                return self._stop(result)
            result.decisions += 1
            self._emit(
                "decision", sub_goal=0, choice=k, thought=f"oracle: {geo[k]:.2f} m to the goal from there"
            )
            obs = self.s.move_to(self.worker, cands[k]["heading"], cands[k]["distance"])
        self._emit("result", stopped=False, end=result.end, decisions=result.decisions)
        return result


def make_agent(
    name: str,
    services,
    cfg: NavConfig,
    worker: int,
    sink: EventSink | None,
    goal=None,
    frames: FrameSink | None = None,
):
    """The agent called `name` (three-step, random or oracle) on one sim worker; the oracle needs `goal`.
    Only the method perceives, so only it gives `frames` its panoramas."""
    if name == "three-step":
        return Navigator(services, cfg, worker, sink, frames)
    if name == "random":
        return RandomAgent(services, cfg, worker, sink)
    if name == "oracle":
        return OracleAgent(services, cfg, worker, sink, goal)
    raise ValueError(f"unknown agent {name!r} ({', '.join(AGENTS)})")

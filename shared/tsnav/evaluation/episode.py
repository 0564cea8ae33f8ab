"""One benchmark episode end to end: navigate with the loop, then score the executed path.

Scoring is the evaluator's, not the agent's: after the navigator has finished, the executed path
(every low-level position, backtracking and looking around included) is fetched from the sim worker
and scored against the episode's goal and reference path with the sim's geodesic distances.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from tsnav.dataset.episodes import Episode
from tsnav.evaluation import metrics
from tsnav.navigator.baselines import make_agent
from tsnav.navigator.client import NoReply, RemoteError, ServiceGone
from tsnav.navigator.config import NavConfig
from tsnav.navigator.loop import EpisodeSpec, EventSink, FrameSink, usage_of

# what ends an episode as `error` (a fault of the system, not a failure of the method)
FAULTS = (ServiceGone, NoReply, RemoteError)


def spec_of(ep: Episode) -> EpisodeSpec:
    """What the navigator may know of an episode: start and instruction, never the goal."""
    return EpisodeSpec(ep.episode_id, ep.scene, ep.start_position, ep.start_heading, ep.instruction)


def score(services, worker: int, ep: Episode, stopped: bool) -> tuple[dict[str, float], np.ndarray]:
    """The VLN-CE metrics of the worker's executed path, and the path."""
    path = np.asarray(services.trajectory(worker)["positions"], dtype=np.float64)
    m = metrics.score_episode(
        path,
        np.asarray(ep.reference_path),
        lambda pts: services.geodesic(worker, ep.goal_position, pts),
        stopped=stopped,
        shortest_distance=ep.geodesic_distance,
    )
    return m.as_dict(), path


def run_episode(
    services,
    cfg: NavConfig,
    ep: Episode,
    worker: int = 0,
    sink: EventSink | None = None,
    agent: str = "three-step",
    frames: FrameSink | None = None,
) -> tuple[dict[str, Any], np.ndarray | None]:
    """The episode's record for episodes.jsonl (status ok or error), and its executed path."""
    t0 = time.perf_counter()
    record: dict[str, Any] = {"episode_id": ep.episode_id, "scene": ep.scene, "worker": worker}
    nav = make_agent(agent, services, cfg, worker, sink, ep.goal_position, frames)
    try:
        result = nav.run(spec_of(ep))
        scored, path = score(services, worker, ep, result.stopped)
    except FAULTS as exc:
        record.update(status="error", error=f"{type(exc).__name__}: {exc}", fault=type(exc).__name__)
        record.update(usage_of(getattr(nav, "calls", [])))  # what it spent before the fault is spent
        if sink is not None:  # the episode's log says what failed: which service, stage and wait
            sink({"type": "error", "episode_id": ep.episode_id, "error": record["error"]})
        record["wall_s"] = round(time.perf_counter() - t0, 2)
        return record, None
    record.update(
        status="ok",
        metrics={k: round(v, 6) for k, v in scored.items()},
        end=result.end,
        decisions=result.decisions,
        low_level_steps=int(len(path) - 1),
        sub_goals=result.sub_goals,
        sub_goals_done=result.sub_goals_done,
        stays=result.stays,
        backtracks=result.backtracks,
        look_arounds=result.look_arounds,
        **result.usage(),
        backends={c["stage"]: c["backend"] for c in result.calls},
        wall_s=round(time.perf_counter() - t0, 2),
    )
    return record, path

"""tsnav.navigator.baselines on real in-process cores (MuJoCo sim, learned waypoints): make_agent for each
name and an unknown one; the random walk seeded by the episode id that reads no ground truth; and the
oracle moving to the candidate geodesically nearest the goal until it gains too little or is there."""

from __future__ import annotations

import dataclasses
import itertools
import math

import numpy as np
import pytest

from tsnav.dataset.episodes import find_episode
from tsnav.evaluation.episode import spec_of
from tsnav.navigator.baselines import (
    AGENTS,
    ORACLE_GAIN_M,
    ORACLE_STOP_M,
    RANDOM_DECISIONS,
    OracleAgent,
    RandomAgent,
    make_agent,
)
from tsnav.navigator.config import NavConfig
from tsnav.navigator.loop import Navigator
from tsnav.ops.inprocess import InProcessServices

EPISODE = "val_unseen:val_unseen_0003"


class Recorder:
    """Real in-process services that log every call (its name, arguments and answer) and pass it on."""

    def __init__(self, services: InProcessServices):
        self.inner = services
        self.log: list[tuple[str, tuple, dict, object]] = []

    def __getattr__(self, name):
        attr = getattr(self.inner, name)
        if not callable(attr):
            return attr

        def call(*args, **kwargs):
            out = attr(*args, **kwargs)
            self.log.append((name, args, kwargs, out))
            return out

        return call

    def names(self) -> set[str]:
        return {name for name, *_ in self.log}

    def moves(self) -> list[tuple[float, float]]:
        return [(args[1], args[2]) for name, args, _, _ in self.log if name == "move_to"]


@pytest.fixture(scope="module")
def episode():
    return find_episode(EPISODE)


def run(services, agent: str, spec, goal=None, **cfg):
    rec = Recorder(services)
    events: list[dict] = []
    result = make_agent(agent, rec, NavConfig(**cfg), 0, events.append, goal).run(spec)
    return rec, result, events


# ------------------------------------------------------------------------------------------ make_agent
@pytest.mark.parametrize(
    ("name", "kind"), [("three-step", Navigator), ("random", RandomAgent), ("oracle", OracleAgent)]
)
def test_each_agent_name_makes_its_agent_on_the_worker_given(services, name, kind):
    events: list[dict] = []
    agent = make_agent(name, services, NavConfig(), 0, events.append, (0.4, 2.6))
    assert type(agent) is kind
    assert (agent.s, agent.worker, agent.sink) == (services, 0, events.append)


def test_the_agents_are_the_method_and_its_two_baselines():
    assert AGENTS == ("three-step", "random", "oracle")


def test_an_unknown_agent_is_refused_with_the_names_there_are(services):
    with pytest.raises(ValueError, match=r"unknown agent 'greedy' \(three-step, random, oracle\)"):
        make_agent("greedy", services, NavConfig(), 0, None)


def test_the_oracle_cannot_be_made_without_a_goal(services):
    with pytest.raises(TypeError):
        make_agent("oracle", services, NavConfig(), 0, None)
    oracle = make_agent("oracle", services, NavConfig(), 0, None, np.array([1, 2]))
    assert oracle.goal == (1.0, 2.0) and all(type(v) is float for v in oracle.goal)


# ------------------------------------------------------------------------------------------ random
@pytest.fixture(scope="module")
def random_runs(services, episode):
    """The random agent on one episode twice under its own id (the second time handed the goal, which it
    must not use), and once under another id."""
    spec = spec_of(episode)
    first = run(services, "random", spec)
    again = run(services, "random", spec, goal=episode.goal_position)
    other = run(services, "random", dataclasses.replace(spec, episode_id=f"{episode.episode_id}-other"))
    return first, again, other


@pytest.mark.slow
def test_the_random_agent_makes_three_to_eight_moves_among_the_candidates_then_stops(random_runs):
    rec, result, events = random_runs[0]
    moves = rec.moves()
    assert RANDOM_DECISIONS[0] <= result.decisions == len(moves) <= RANDOM_DECISIONS[1]
    offered = [out for name, _, _, out in rec.log if name == "candidates"]
    for move, cands in zip(moves, offered, strict=False):  # each move is one of the ways offered there
        assert move in {(c["heading"], c["distance"]) for c in cands}
    assert result.stopped and result.end == "stopped"
    assert [name for name, *_ in rec.log][-1] == "action" and rec.log[-1][1][1] == "STOP"
    assert [e["type"] for e in events] == ["decision"] * len(moves) + ["result"]
    assert all(e["thought"] == "random" and e["episode_id"] == result.episode_id for e in events[:-1])


@pytest.mark.slow
def test_the_random_agent_repeats_itself_for_the_same_episode_id_and_not_for_another(random_runs):
    (first, _, _), (again, _, _), (other, _, _) = random_runs
    assert first.moves() == again.moves()
    assert first.moves() != other.moves()


@pytest.mark.slow
def test_the_random_agent_reads_no_ground_truth(random_runs):
    (first, _, _), (with_goal, _, _), _ = random_runs
    for rec in (first, with_goal):
        assert rec.names() <= {"reset", "candidates", "move_to", "action"}  # no geodesic, no trajectory
        resets = [args[1] for name, args, _, _ in rec.log if name == "reset"]
        assert len(resets) == 1
        assert set(resets[0]) == {"scene", "start_heading", "episode_id", "start_position"}
    assert with_goal.moves() == first.moves()  # the goal at hand changed nothing


# ------------------------------------------------------------------------------------------ oracle
@pytest.mark.slow
def test_the_oracle_moves_to_the_candidate_nearest_the_goal_until_it_gains_too_little(services, episode):
    goal = episode.goal_position
    rec, result, events = run(services, "oracle", spec_of(episode), goal)
    assert result.decisions >= 1 and result.stopped and result.end == "stopped"
    geodesics = [(args, out) for name, args, _, out in rec.log if name == "geodesic"]
    assert all(tuple(args[1]) == tuple(goal) for args, _ in geodesics)  # the only ground truth it reads
    # at each pose: the distance from here, the ways offered, then the distance from each one's waypoint
    heres, offered, options = [], [], []
    for name, _, _, out in rec.log:
        if name == "geodesic":
            (options if len(options) < len(offered) else heres).append(np.asarray(out, dtype=float))
        elif name == "candidates":
            offered.append(out)
    heres = [float(h[0]) for h in heres]
    moves = rec.moves()
    assert len(moves) == result.decisions == len(heres) - 1
    for k, (move, geo, cands) in enumerate(zip(moves, options, offered, strict=False)):
        best = int(np.argmin(geo))
        assert move == (cands[best]["heading"], cands[best]["distance"])  # the nearest of those offered
        assert geo[best] <= heres[k] - ORACLE_GAIN_M
        # the waypoint it aimed at is where it got to: the candidate's heading was turned the right way
        assert heres[k + 1] == pytest.approx(geo[best], abs=0.3)
    # every move brought it nearer, and it stopped when there or when no way gained enough
    assert all(b < a for a, b in itertools.pairwise(heres))
    last = heres[-1]
    gained_too_little = len(options) == len(moves) + 1 and options[-1].min() > last - ORACLE_GAIN_M
    assert last < ORACLE_STOP_M or gained_too_little
    assert last < ORACLE_STOP_M  # on this episode it gets there: an upper bound for the candidates
    assert rec.log[-1][0] == "action" and rec.log[-1][1][1] == "STOP"
    decisions = [e for e in events if e["type"] == "decision"]
    said = [f"oracle: {g.min():.2f} m to the goal from there" for g in options[: len(moves)]]
    assert [e["thought"] for e in decisions] == said
    assert events[-1] == {
        "type": "result",
        "episode_id": episode.episode_id,
        "stopped": True,
        "end": "stopped",
        "decisions": result.decisions,
    }


def test_the_oracle_stops_at_once_when_the_goal_is_within_a_metre(services, episode):
    sx, sy = episode.start_position
    rec, result, events = run(services, "oracle", spec_of(episode), (sx + 0.3, sy))
    assert result.decisions == 0 and result.stopped and not rec.moves()
    assert [e["type"] for e in events] == ["result"]
    p = services.trajectory(0)["positions"]
    assert math.hypot(p[-1][0] - sx, p[-1][1] - sy) < 0.05  # it never left the start

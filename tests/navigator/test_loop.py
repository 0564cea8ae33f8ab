"""The three-step loop on real cores (MuJoCo sim, learned waypoints, rules planner): each meta-skill's
driving, the stage switches, and the information boundary of what the navigator sends."""

from __future__ import annotations

import math

import numpy as np
import pytest

from tsnav.dataset.episodes import find_episode
from tsnav.evaluation.episode import run_episode, spec_of
from tsnav.kernel.history import STAYED, TRIED, VISITED, tried, tries, visited, visits
from tsnav.kernel.protocol import HERE, MAX_MOVE_M
from tsnav.navigator.config import NavConfig
from tsnav.navigator.loop import SAME_SPOT_M, EpisodeSpec, Navigator, NavResult, Visit, way_back
from tsnav.ops.inprocess import InProcessServices

EPISODE = "val_unseen:val_unseen_0003"


class Recording:
    """Real in-process services that record every request; `verdicts` scripts the judge (a test double
    for the judge only, so a meta-skill can be forced): each backward call pops the next decision."""

    def __init__(
        self, services: InProcessServices, verdicts: list[str] | None = None, nows: list[dict] | None = None
    ):
        self.inner = services
        self.verdicts = list(verdicts) if verdicts is not None else None
        self.nows = list(nows or [])  # look-now answers to give instead of the planner's, in order
        self.log: list[tuple[str, dict]] = []

    def __getattr__(self, name):
        return getattr(self.inner, name)

    def reset(self, worker, episode, panorama=True):
        self.log.append(("reset", {"episode": episode}))
        return self.inner.reset(worker, episode, panorama)

    def move_to(self, worker, heading, distance, panorama=True):
        self.log.append(("move_to", {"heading": heading, "distance": distance}))
        return self.inner.move_to(worker, heading, distance, panorama)

    def forward(self, instruction, candidates=None):
        self.log.append(("forward", {"instruction": instruction}))
        return self.inner.forward(instruction, candidates)

    def now(self, **fields):
        self.log.append(("now", fields))
        answer = self.inner.now(**fields)
        return {**answer, **self.nows.pop(0)} if self.nows else answer

    def backward(self, **fields):
        self.log.append(("backward", fields))
        answer = self.inner.backward(**fields)
        if self.verdicts:  # a decision, or (decision, confidence)
            scripted = self.verdicts.pop(0)
            decision, confidence = scripted if isinstance(scripted, tuple) else (scripted, 9)
            answer = {**answer, "decision": decision, "confidence": confidence}
        return answer

    def pose(self) -> np.ndarray:
        p = self.inner.sims[0].world.pose
        return np.array([p.x, p.y])

    def calls(self, op: str) -> list[dict]:
        return [f for o, f in self.log if o == op]


@pytest.fixture(scope="module")
def episode():
    return find_episode(EPISODE)


def run(services, episode, verdicts=None, nows=None, **cfg):
    rec = Recording(services, verdicts, nows)
    events: list[dict] = []
    result = Navigator(rec, NavConfig(**cfg), 0, events.append).run(spec_of(episode))
    return rec, result, events


def test_the_full_protocol_plans_decides_audits_and_stops(services, episode):
    rec, result, events = run(services, episode)
    kinds = [e["type"] for e in events]
    assert kinds[:3] == ["start", "candidates", "plan"] and kinds[-1] == "result"
    assert {"decision", "verdict", "move", "skill"} <= set(kinds)
    assert len(rec.calls("forward")) == 1 and rec.calls("backward")
    assert result.stopped == services.sims[0].world.stopped
    assert result.decisions == len(rec.calls("now")) <= NavConfig().max_steps
    assert all(e["episode_id"] == episode.episode_id for e in events)


def test_each_perception_is_announced_with_its_frame_and_no_pixels(services, episode):
    frames: list[tuple[str, int, dict]] = []
    events: list[dict] = []
    nav = Navigator(services, NavConfig(max_steps=3), 0, events.append, lambda *f: frames.append(f))
    nav.run(spec_of(episode))
    start = events[0]
    assert start["type"] == "start" and start["scene"] == episode.scene
    assert start["instruction"] == episode.instruction and "goal" not in str(start)
    shown = [e for e in events if e["type"] == "candidates"]
    assert [e["frame"] for e in shown] == [f[1] for f in frames] == list(range(len(frames)))
    assert {f[0] for f in frames} == {episode.episode_id}
    assert all(f[2]["rgb"].shape[0] == 12 for f in frames)  # the panorama the agent perceived
    for e in shown:
        assert e["candidates"] and set(e["pose"]) == {"x", "y", "heading"}
        for c in e["candidates"]:
            assert {"index", "heading", "distance", "description"} <= set(c)
            assert "view" not in c and "view_jpeg" not in c


def test_requests_carry_nothing_of_the_goal_or_reference_path(services, episode):
    rec, _, _ = run(services, episode, max_steps=4)

    def keys(value):
        if isinstance(value, dict):
            for k, v in value.items():
                yield k
                yield from keys(v)
        elif isinstance(value, list | tuple):
            for v in value:
                yield from keys(v)

    sent = set(keys([fields for _, fields in rec.log]))
    assert not sent & {"goal", "goal_position", "reference_path", "geodesic_distance", "route", "distances"}
    assert "start_position" in sent  # the reset is the only place positions go
    gx, gy = episode.goal_position
    assert f"{gx:.2f}" not in repr(rec.log) or f"{gy:.2f}" not in repr(rec.log)


def test_now_only_treats_the_instruction_as_one_sub_goal_without_audit(services, episode):
    rec, result, events = run(services, episode, stages="now")
    assert not rec.calls("forward") and not rec.calls("backward")
    assert {c["sub_instruction"] for c in rec.calls("now")} == {episode.instruction}
    plan = next(e for e in events if e["type"] == "plan")
    assert result.sub_goals == 1 and plan["sub_instructions"][0]["text"] == episode.instruction


def test_forward_now_advances_on_the_completion_estimate_without_audit(services, episode):
    rec, result, _ = run(services, episode, stages="forward,now")
    assert rec.calls("forward") and not rec.calls("backward")
    assert (
        len({c["sub_instruction"] for c in rec.calls("now")}) == result.sub_goals_done or not result.stopped
    )


def test_unknown_or_impossible_stages_are_refused():
    for bad in ("sideways,now", "forward", "now,backward"):
        with pytest.raises(ValueError):
            NavConfig(stages=bad).stage_set()


def test_stay_requeries_at_the_same_pose_and_escalates_after_its_budget(services, episode):
    rec, result, events = run(services, episode, verdicts=["stay"] * 3, max_stays=2, max_steps=12)
    # after each stay, the next look-now request is made before any move
    ops = [o for o, _ in rec.log if o in ("backward", "now", "move_to")]
    first = ops.index("backward")
    assert ops[first + 1] == "now"
    esc = next(k for k, e in enumerate(events) if e["type"] == "escalation" and e["skill"] == "stay")
    assert sum(e["type"] == "skill" and e["skill"] == "stay" for e in events[:esc]) == 2  # max_stays
    assert result.stays >= 2


def test_a_sub_goal_searched_for_its_decision_budget_is_let_go(services, episode):
    cfg = {"max_subgoal_steps": 2, "max_subgoal_decisions": 4, "max_stays": 20, "max_steps": 12}
    _, _, events = run(services, episode, verdicts=["stay"] * 20, **cfg)
    verdicts = [e for e in events if e["type"] == "verdict"]
    assert verdicts[0]["sub_goal"] == 0 and verdicts[0]["applied"] == "stay"
    esc = next(e for e in events if e["type"] == "escalation")
    assert (esc["skill"], esc["to"]) == ("stay", "continue")
    first = [e for e in events if e["type"] == "decision" and e["sub_goal"] == 0]
    # let go at the first audit once 4 are spent (audits come at most max_subgoal_steps apart)
    assert 4 <= len(first) < 4 + cfg["max_subgoal_steps"]
    assert any(e["type"] == "decision" and e["sub_goal"] == 1 for e in events)
    # without the budget the same stays keep the agent on the first sub-goal
    _, _, events = run(services, episode, verdicts=["stay"] * 20, **{**cfg, "max_subgoal_decisions": 99})
    decisions = [e for e in events if e["type"] == "decision"]
    # more than the budget that let the sub-goal go above, all still on the first sub-goal
    assert len(decisions) > cfg["max_subgoal_decisions"] and all(e["sub_goal"] == 0 for e in decisions)


def test_backtrack_drives_back_to_the_last_reliable_waypoint_and_truncates(services, episode):
    rec, result, events = run(services, episode, verdicts=["continue", "backtrack"], max_steps=14)
    assert result.backtracks == 1
    confirmed = next(k for k, e in enumerate(events) if e["type"] == "skill" and e["skill"] == "continue")
    x_r = [e for e in events[:confirmed] if e["type"] == "move"][-1]["pose"]
    k = next(k for k, e in enumerate(events) if e["type"] == "skill" and e["skill"] == "backtrack")
    backward = rec.calls("backward")
    assert events[k]["to"] == len(backward[0]["replay"])  # r: the steps of tau when x_r was confirmed
    retrace = [e for e in events[confirmed:k] if e["type"] == "move" and "to" in e]
    assert retrace, "backtracking is driven, step by step"
    pose = events[k]["pose"]  # within a forward step of x_r after turns and 0.25 m steps
    assert math.hypot(pose["x"] - x_r["x"], pose["y"] - x_r["y"]) < 0.3
    # and facing as it did there, so the sub-goal's turns mean what they meant
    assert abs(math.remainder(pose["heading"] - x_r["heading"], 2 * math.pi)) <= math.radians(8)
    assert any(
        h.startswith("began sub-instruction") and " again: " in h
        for c in rec.calls("now")
        for h in c["history"]
    )
    assert any("went back" in h for c in rec.calls("now") for h in c["history"])
    # back at x_r, look now is told which way was tried and abandoned
    again = next(c for c in rec.calls("now") if " again: " in c["history"][-1])
    assert any(TRIED in c["description"] for c in again["candidates"])
    if len(backward) >= 3:  # the audit after backtracking sees tau[0:r] plus what followed
        assert len(backward[2]["replay"]) < len(backward[1]["replay"]) + result.decisions


def test_the_way_back_cuts_out_a_loop_walked_on_the_way_out():
    out = [(0, 0), (2, 0), (2, 2), (0, 2), (2.1, 0.1), (4, 0)]  # x_r, then round a square and on
    way = way_back([Visit(x, y, 0.0) for x, y in out])
    # from (4, 0) back to where the loop closed, then straight to x_r: the square is not walked again
    assert [(v.x, v.y) for v in way] == [(2.1, 0.1), (2, 0), (0, 0)]
    # with no spot stood at twice it is the way walked, reversed
    line = [Visit(float(x), 0.0, 0.0) for x in range(4)]
    assert way_back(line) == line[-2::-1]
    assert way_back(line[:1]) == []


def test_look_around_visits_candidates_returns_and_tells_look_now(services, episode):
    rec, result, events = run(services, episode, verdicts=["look_around"], max_steps=6)
    assert result.look_arounds == 1
    i = next(k for k, e in enumerate(events) if e["type"] == "skill" and e["skill"] == "look_around")
    verdict = max(k for k in range(i) if events[k]["type"] == "verdict")
    home = [e for e in events[:verdict] if e["type"] == "move"][-1]["pose"]
    visits = [e for e in events[verdict:i] if e["type"] == "move" and "look_around" in e]
    back = [e for e in events[verdict:i] if e["type"] == "move" and "to" in e]
    assert visits and len(back) == len(visits) <= NavConfig().look_around_candidates
    for v in visits:  # each visit really went somewhere
        assert math.hypot(v["pose"]["x"] - home["x"], v["pose"]["y"] - home["y"]) > 0.5
    last = back[-1]["pose"]
    assert math.hypot(last["x"] - home["x"], last["y"] - home["y"]) < 0.3
    nows = rec.calls("now")
    asked = sum(e["type"] == "decision" for e in events[:i])  # the look-now requests before it
    assert len(nows) > asked
    later = nows[asked]
    assert any("beyond it:" in c["description"] for c in later["candidates"])
    assert any(h.startswith("looked around") for h in later["history"])


def test_a_doubtful_continue_looks_around_once_then_takes_a_few_steps_and_goes_on(services, episode):
    cfg = NavConfig()
    walk_on = {"choice": 0, "complete": False, "distance_m": 5.0}
    done = {**walk_on, "complete": True}
    _, result, events = run(
        services,
        episode,
        verdicts=[("continue", 1), ("continue", 1)],
        nows=[done] + [walk_on] * (cfg.look_around_steps + 4),
        max_steps=12,
    )
    verdicts = [e for e in events if e["type"] == "verdict"]
    assert [v["applied"] for v in verdicts[:2]] == ["look_around", "continue"]  # once per sub-goal
    assert verdicts[0]["sub_goal"] == verdicts[1]["sub_goal"] == 0 and result.look_arounds == 1
    looked = next(i for i, e in enumerate(events) if e.get("skill") == "look_around")
    second = events.index(verdicts[1])
    between = [e for e in events[looked:second] if e["type"] == "decision"]
    assert len(between) == cfg.look_around_steps  # the way it showed, not a second search


def test_a_second_look_around_from_the_same_spot_goes_on_instead(services, episode):
    # look now holds the sub-goal done where the agent stands, so it never moves: the judge's second
    # look-around would see what the first saw, and only add its round trips to the path
    here = {"choice": HERE, "complete": True, "distance_m": 0.0}
    _, result, events = run(services, episode, verdicts=["look_around"] * 2, nows=[here] * 2, max_steps=4)
    verdicts = [e for e in events if e["type"] == "verdict"]
    assert [v["decision"] for v in verdicts[:2]] == ["look_around", "look_around"]
    assert result.look_arounds == 1
    assert any(e["type"] == "escalation" and e.get("why") == "looked from here" for e in events)
    assert verdicts[1]["sub_goal"] == 0 and any(
        e["type"] == "skill" and e["skill"] == "continue" and e["sub_goal"] == 0 for e in events
    )


def test_backtracking_and_looking_around_count_in_the_path_length(services, episode):
    plain, _ = run_episode(services, NavConfig(max_steps=6, stages="forward,now"), episode)
    rec = Recording(services, ["look_around"])
    looked, _ = run_episode(rec, NavConfig(max_steps=6), episode)
    steps = services.trajectory(0)["positions"]
    assert looked["look_arounds"] == 1 and looked["low_level_steps"] == len(steps) - 1
    assert looked["metrics"]["TL"] > plain["metrics"]["TL"] or looked["decisions"] < plain["decisions"]


def test_the_history_says_where_each_sub_goal_began_and_how_the_agent_turned(services, episode):
    rec, _, _ = run(services, episode, stages="forward,now", max_steps=5)
    nows = rec.calls("now")
    assert nows[0]["history"][0].startswith("began sub-instruction 1: '")
    steps = [h for h in nows[-1]["history"] if h.startswith("step ")]
    assert steps and all(("turned " in h and "° " in h) or "went straight" in h for h in steps)


def test_look_now_is_told_of_loops_and_of_doorways_out_of_view():
    nav = Navigator(None, NavConfig())  # the notes need no services: only the agent's own odometry
    nav._pose = {"x": 0.0, "y": 0.0, "heading": 0.0}
    cands = [  # clockwise-positive headings: 0 ahead (+x), -pi/2 left (+y)
        {"heading": 0.0, "distance": 2.0, "room": "hallway", "leads_to": None},
        {"heading": -math.pi / 2, "distance": 2.0, "room": "hallway", "leads_to": None},
    ]
    notes = nav._revisits(cands, [Visit(2.1, 0.2, 0.0)], [])
    assert notes == {0: VISITED}
    # stood there three times (each walk from it is one), and once 2 m to the left
    notes = nav._revisits(cands, [], [(2.0, 0.1), (1.9, -0.1), (2.2, 0.0), (0.0, 2.0)])
    assert notes == {0: visited(3), 1: VISITED} and visits(notes[0]) == 3
    # the bathroom's doorway was described from 4 m to the left; the hallway is where the agent is
    nav._places, nav._links = [(0.0, 4.0), (0.0, 0.0)], {}
    nav._doors = [("bathroom", 0.1, 4.5), ("hallway", 3.0, 0.0)]
    nav._sightings = [(0, 0), (1, 0)]
    notes = nav._door_notes(cands)
    assert list(notes) == [1] and "doorway into a bathroom seen before, 4.5 m" in notes[1]
    nav._remember_doors(
        [{**cands[0], "leads_to": "kitchen", "description": "a doorway into a kitchen 1.5 m ahead"}]
    )
    assert nav._doors[-1] == ("kitchen", 1.5, 0.0) and nav._sightings[-1] == (2, 1)
    assert nav._links == {"hallway": {"kitchen"}, "kitchen": {"hallway"}}


def test_a_remembered_doorway_is_reached_by_the_way_walked_not_through_the_wall():
    nav = Navigator(None, NavConfig())
    # out along +x, left to (3, 3) where the kitchen's doorway was described at (5, 3), and back
    nav._places = [(0.0, 0.0), (3.0, 0.0), (3.0, 3.0), (3.0, 0.1), (0.1, 0.0)]
    nav._doors, nav._sightings, nav._links = [("kitchen", 5.0, 3.0)], [(0, 2)], {}
    nav._pose = {"x": 0.1, "y": 0.0, "heading": 0.0}
    cands = [
        {"heading": 0.0, "distance": 2.0, "room": "hallway", "leads_to": None},
        {"heading": -0.54, "distance": 2.0, "room": "hallway", "leads_to": None},  # straight at it
    ]
    notes = nav._door_notes(cands)
    assert list(notes) == [0] and "kitchen seen before, 7.8 m" in notes[0]


def test_a_room_seen_off_another_is_reached_through_the_one_in_view():
    nav = Navigator(None, NavConfig())
    nav._places = [(0.0, 0.0), (0.0, -6.0), (0.0, 0.0)]  # a walk out to the right and back
    nav._doors, nav._sightings = [("kitchen", 0.0, -8.0)], [(0, 1)]
    nav._links = {
        "hallway": {"dining room"},
        "dining room": {"hallway", "kitchen"},
        "kitchen": {"dining room"},
    }
    nav._pose = {"x": 0.0, "y": 0.0, "heading": 0.0}
    cands = [
        {"heading": 0.0, "distance": 2.0, "room": "hallway", "leads_to": "dining room"},
        {"heading": math.pi / 2, "distance": 2.0, "room": "hallway", "leads_to": None},
    ]
    notes = nav._door_notes(cands)
    assert notes == {0: "towards the doorway into a kitchen seen before, through the dining room"}


def test_doorways_walked_by_are_told_by_side_nearest_first():
    nav = Navigator(None, NavConfig())
    nav._doors = [  # the walk goes from (0, 0) to (4, 0), along +x: +y is on the left
        ("bedroom", 3.0, 1.0),
        ("office", 1.0, 1.2),
        ("bathroom", 2.0, -0.9),
        ("kitchen", 4.1, 0.1),  # the one walked up to, not by
        ("laundry", 6.0, 1.0),  # still ahead
        ("living room", 2.0, 5.0),  # across a room, not beside the walk
    ]
    nav._pose = {"x": 4.0, "y": 0.0, "heading": 0.0}
    passed = nav._doors_passed({"x": 0.0, "y": 0.0, "heading": 0.0})
    assert passed == [("left", "office"), ("right", "bathroom"), ("left", "bedroom")]
    assert nav._doors_passed({"x": 3.8, "y": 0.0, "heading": 0.0}) == []  # hardly a walk


STAY_HERE = {"choice": HERE, "complete": True, "thought": "the goal is where the agent stands"}


def test_a_here_answer_ends_the_sub_goal_without_a_step(services, episode):
    rec, result, _ = run(services, episode, nows=[STAY_HERE], stages="now")
    assert result.stopped and result.decisions == 1 and not rec.calls("move_to")
    assert len(set(services.sims[0].world.trajectory)) == 1  # the start (and STOP there): nothing walked
    # with a plan: the judge audits it, and the next sub-goal's look now reads that the agent stayed
    rec, result, events = run(services, episode, verdicts=["continue"], nows=[STAY_HERE], max_steps=3)
    assert rec.calls("backward") and not any(e["type"] == "move" for e in events[:3])
    second = rec.calls("now")[1]["history"]
    assert any(line.startswith(f"{STAYED} 1:") for line in second)


def test_a_way_a_backtrack_abandoned_is_remembered_with_how_often(services):
    nav = Navigator(services, NavConfig())
    nav._tried = [(1.0, 2.0, 0.0), (1.1, 2.0, 0.1)]  # twice back to (1, 2), each time off towards yaw 0
    ways = [{"heading": 0.0}, {"heading": math.pi / 2}]
    nav._pose = {"x": 1.0, "y": 2.1, "heading": 0.0}
    assert nav._tried_notes(ways) == {0: tried(2)} and tries(tried(2)) == 2
    nav._pose = {"x": 4.0, "y": 2.0, "heading": 0.0}
    assert nav._tried_notes(ways) == {}


def test_a_blocked_way_stays_blocked_whenever_the_agent_is_back_at_that_spot(services):
    nav = Navigator(services, NavConfig())
    nav._blocked = [(1.0, 2.0, 0.0)]  # from (1, 2) the way towards world yaw 0 did not move
    ways = [{"heading": 0.0}, {"heading": math.pi / 2}]
    nav._pose = {"x": 1.2, "y": 2.1, "heading": 0.0}
    assert nav._blocked_notes(ways) == {0: "blocked: not this way"}
    nav._pose = {"x": 3.0, "y": 2.0, "heading": 0.0}  # elsewhere: the same heading is open
    assert nav._blocked_notes(ways) == {}
    nav._pose = {"x": 1.0, "y": 2.2, "heading": math.pi / 2}  # back, facing +y: yaw 0 is on its right
    assert nav._blocked_notes(ways) == {1: "blocked: not this way"}


def test_an_agent_whose_every_way_is_blocked_walks_back_to_a_viewpoint_elsewhere(services, episode):
    nav = Navigator(services, NavConfig())
    nav._start_map()
    nav._ep, nav._tried, nav._calls = episode.episode_id, [], []
    nav._pose = start = services.reset(0, spec_of(episode).reset_map())["pose"]
    way = max(nav._perceive(services.move_to(0, 0.0, 0.0)), key=lambda c: c["distance"])
    nav._pose = here = services.move_to(0, way["heading"], way["distance"])["pose"]
    assert math.hypot(here["x"] - start["x"], here["y"] - start["y"]) > 0.5
    # wedged: every world yaw from here was tried and did not move, and the newest visit is this spot
    nav._blocked = [(here["x"], here["y"], 2 * math.pi * j / 12) for j in range(12)]
    tau = [Visit(start["x"], start["y"], start["heading"])] + [
        Visit(here["x"], here["y"], here["heading"])
    ] * 2
    assert nav._open(nav._perceive(services.move_to(0, 0.0, 0.0))) == []
    history: list[str] = []
    cands = nav._dead_end(0, tau, history, NavResult(episode.episode_id, stopped=False, end="step budget"))
    assert cands and history[-1].endswith("walked back to the previous viewpoint")
    assert math.hypot(nav._pose["x"] - start["x"], nav._pose["y"] - start["y"]) < 0.3


def test_an_agent_with_no_open_way_and_no_viewpoint_elsewhere_steps_off_the_spot(services, episode):
    """A corner where the predictor proposes only a way found blocked, and no other viewpoint to walk
    back to (the episode's start, or a backtrack's end): a short step to a side gets the agent off it."""
    nav = Navigator(services, NavConfig())
    nav._start_map()
    nav._ep, nav._tried, nav._calls = episode.episode_id, [], []
    nav._pose = here = services.reset(0, spec_of(episode).reset_map())["pose"]
    nav._blocked = [(here["x"], here["y"], 2 * math.pi * j / 12) for j in range(12)]
    assert nav._open(nav._perceive(services.move_to(0, 0.0, 0.0))) == []
    history: list[str] = []
    tau = [Visit(here["x"], here["y"], here["heading"])]
    cands = nav._dead_end(0, tau, history, NavResult(episode.episode_id, stopped=False, end="step budget"))
    assert cands and history[-1].endswith("then stepped off that spot")
    assert math.hypot(nav._pose["x"] - here["x"], nav._pose["y"] - here["y"]) >= SAME_SPOT_M
    assert nav._open(cands) == cands  # none of them is a way found blocked


def test_a_way_blocked_in_its_first_stretch_is_tried_again_at_a_small_angle(services):
    """In house 1000 the straight line from this spot into the bedroom doorway catches the door frame
    at once (found by human_dev_0020); 20 degrees to one side of its end point it goes through."""
    reset = {"scene": 1000, "start_position": [9.924, 3.772], "start_heading": 4.0618, "episode_id": "nudge"}
    way = {"heading": math.radians(15), "distance": 1.8, "description": "a doorway into a bedroom"}
    start = services.reset(0, reset)["pose"]
    plain = services.move_to(0, way["heading"], way["distance"], panorama=False)
    assert (
        plain["collided"]
        and math.dist((start["x"], start["y"]), (plain["pose"]["x"], plain["pose"]["y"])) < 0.9
    )
    nav = Navigator(services, NavConfig())
    nav._start_map()
    nav._ep, nav._tried, nav._calls, nav._blocked = "nudge", [], [], []
    nav._pose = services.reset(0, reset)["pose"]
    tau = [Visit(start["x"], start["y"], start["heading"])]
    nav._walk(way, 0, tau, [], [], NavResult("nudge", stopped=False, end="step budget"))
    assert math.dist((start["x"], start["y"]), (nav._pose["x"], nav._pose["y"])) >= 0.9
    assert nav._blocked == [] and tau[-1].distance_m >= 0.9


def test_a_drive_farther_than_the_sims_longest_move_goes_in_pieces(services, episode):
    """A backtrack can join viewpoints more than MAX_MOVE_M apart (the walks of a dead end are not in
    tau); the sim refuses such a move_to, so the drive goes in pieces and ends where it is blocked."""
    nav = Navigator(services, NavConfig())
    nav._start_map()
    nav._pose = start = services.reset(0, spec_of(episode).reset_map())["pose"]
    yaw = start["heading"]
    far = (start["x"] + 1.5 * MAX_MOVE_M * math.cos(yaw), start["y"] + 1.5 * MAX_MOVE_M * math.sin(yaw))
    obs = nav._drive_to(*far, panorama=True)
    assert "panorama" in obs and nav._pose == obs["pose"]


class WallWay(Recording):
    """The real services, with one more way offered at the first look: 30 degrees left from this spot in
    house 1000, where a wall stops the agent at once (also 20 degrees either side, so the nudge fails)."""

    def candidates(self, panorama, describer="", calls=None, views=True):
        cands = self.inner.candidates(panorama, describer, calls, views)
        if not self.calls("move_to"):
            wall = {**cands[0], "index": len(cands), "heading": math.radians(-30), "distance": 2.0}
            cands = [
                *cands,
                {**wall, "description": "2.0 m slightly left; a grey wardrobe 1.5 m slightly left"},
            ]
        return cands


def test_a_sub_goal_judged_done_along_a_way_found_blocked_goes_on(services):
    """The waypoint judged to complete the sub-goal was never reached: the agent looks again instead of
    taking the next sub-goal (here there is none, so it would stop where the wall stopped it)."""
    spec = EpisodeSpec("wall", 1000, (9.924, 3.772), 4.0618, "Walk to the wardrobe and stop.")
    offered = services.candidates(services.reset(0, spec.reset_map())["panorama"])
    rec = WallWay(services, nows=[{"choice": len(offered), "complete": True, "distance_m": 0.0}])
    events: list[dict] = []
    nav = Navigator(rec, NavConfig(stages="forward,now", max_steps=4), 0, events.append)
    nav.run(spec)
    moves = [e for e in events if e["type"] == "move"]
    assert moves[0]["collided"] and nav._blocked  # the wall: found blocked, nudge and all
    decisions = [e for e in events if e["type"] == "decision"]
    assert len(decisions) >= 2 and decisions[1]["sub_goal"] == decisions[0]["sub_goal"] == 0


@pytest.mark.parametrize(("describer", "seen"), [("", False), ("segmenter", False), ("semantic", True)])
def test_a_pixels_only_describer_gets_panoramas_without_the_segmentation(services, episode, describer, seen):
    frames: list[dict] = []
    nav = Navigator(
        services, NavConfig(max_steps=2, describer=describer), 0, None, lambda *f: frames.append(f[2])
    )
    nav.run(spec_of(episode))  # "": the service's own describer, the pixels-only segmenter here
    assert frames and all(("objects" in f) == seen for f in frames)
    assert services.segmentation is (None if seen else False)

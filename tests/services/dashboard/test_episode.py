"""EpisodeView: an episode's events (PROTOCOL.md, "episode events") folded into the snapshot a page
draws, and `steps`, the snapshots the static viewer steps through. Hand-made events, shaped as the
navigator emits them (tsnav.navigator.loop)."""

from __future__ import annotations

import json
import math

import pytest

from tsnav.services.dashboard.episode import MAX_VERDICTS, EpisodeView, steps
from tsnav.world.topdown import strip_place

EID = "val_seen_0007"


def ev(kind: str, t: float = 1.0, **fields) -> dict:
    return {"type": kind, "episode_id": EID, "t": t, **fields}


def pose(x: float, y: float, heading: float = 0.0) -> dict:
    return {"x": x, "y": y, "heading": heading}


PLAN = ev(
    "plan",
    sub_instructions=[
        {"text": "Leave the bedroom.", "landmarks": ["bedroom"]},
        {"text": "Walk down the hall.", "landmarks": ["hall"]},
        {"text": "Stop at the fridge.", "landmarks": ["fridge"]},
    ],
    call=None,
)


def cand(index: int, heading: float, **more) -> dict:
    return {
        "index": index,
        "heading": heading,
        "heading_word": "ahead",
        "distance": 1.5,
        "description": f"way {index}",
        "room": "hall",
        "leads_to": None,
        **more,
    }


def decision(sub_goal: int, choice: int = 0, t: float = 2.0) -> dict:
    return ev(
        "decision",
        t=t,
        sub_goal=sub_goal,
        choice=choice,
        thought="the hall is ahead",
        distance_m=2.0,
        complete=False,
        heading=0.1,
        call=None,
    )


def verdict(sub_goal: int = 0, applied: str = "continue") -> dict:
    return ev(
        "verdict",
        sub_goal=sub_goal,
        decision=applied,
        applied=applied,
        confidence=7,
        followed_in_order="yes",
        missed="nothing",
        reasoning="fine",
        call=None,
    )


def fold(*events: dict) -> EpisodeView:
    view = EpisodeView(EID)
    for e in events:
        view.apply(e)
    return view


def states(view: EpisodeView) -> list[str]:
    return [s["state"] for s in view.snapshot()["plan"]]


# ------------------------------------------------------------------------------------ sub-goal progress
def test_a_decision_sets_the_active_sub_goal_and_continue_finishes_it():
    view = fold(PLAN)
    assert states(view) == ["active", "todo", "todo"]
    view.apply(decision(1))
    assert states(view) == ["done", "active", "todo"]
    view.apply(ev("skill", skill="continue", sub_goal=1))
    assert states(view) == ["done", "done", "active"]
    assert view.snapshot()["plan"][0] == {
        "text": "Leave the bedroom.",
        "landmarks": ["bedroom"],
        "state": "done",
    }


def test_a_stopped_result_ticks_every_sub_goal_and_a_step_budget_end_does_not():
    stopped = fold(PLAN, decision(0), ev("result", stopped=True, end="stopped", decisions=1))
    assert states(stopped) == ["done", "done", "done"]
    assert stopped.snapshot()["result"] == {"stopped": True, "end": "stopped", "decisions": 1}
    budget = fold(PLAN, decision(1), ev("result", stopped=False, end="step budget", decisions=1))
    assert states(budget) == ["done", "active", "todo"]
    assert budget.status() == "ended"  # no evaluator has scored it


# -------------------------------------------------------------------------------------------------- path
def test_the_path_grows_from_start_and_moves_with_the_sub_goal_pursued():
    view = fold(ev("start", scene=1000, instruction="go", pose=pose(1.0, 2.0, 0.5), worker=3), PLAN)
    assert view.snapshot()["path"] == [[1.0, 2.0, 0]]
    assert (view.scene, view.instruction, view.worker) == (1000, "go", 3)
    view.apply(ev("candidates", frame=0, pose=pose(1.0, 2.0), candidates=[cand(0, 0.0)]))
    assert len(view.path) == 1  # a perception is no waypoint
    view.apply(decision(1))
    view.apply(ev("move", pose=pose(3.123456, 4.0, 1.0), collided=False, steps=9))
    view.apply(ev("move", pose=pose(3.123456, 4.0, 2.0), collided=False, steps=3))  # turned on the spot
    view.apply(ev("skill", skill="continue", sub_goal=1))
    view.apply(ev("move", pose=pose(5.0, 4.0), collided=True, steps=2))
    snap = view.snapshot()
    assert snap["path"] == [[1.0, 2.0, 0], [3.123, 4.0, 1], [5.0, 4.0, 2]]
    assert snap["pose"] == {"x": 5.0, "y": 4.0, "heading": 0.0}


def test_a_meta_skill_is_marked_where_the_agent_stood_when_the_judge_spoke():
    view = fold(ev("start", pose=pose(0.0, 0.0)), PLAN)
    view.apply(ev("skill", skill="stay"))  # no verdict yet: nowhere to mark it
    assert view.marks == []
    for n, kind in enumerate(("stay", "backtrack", "look_around"), 1):
        view.apply(ev("move", pose=pose(float(n), 1.0)))
        view.apply(verdict(0, kind))
        view.apply(ev("move", pose=pose(float(n), 5.0)))  # the skill's own driving comes after
        view.apply(ev("skill", skill=kind, to=0, pose=pose(0.0, 0.0)))
    view.apply(verdict(0, "continue"))
    view.apply(ev("skill", skill="continue", sub_goal=0))
    assert view.snapshot()["marks"] == [
        {"x": 1.0, "y": 1.0, "kind": "stay"},
        {"x": 2.0, "y": 1.0, "kind": "backtrack"},
        {"x": 3.0, "y": 1.0, "kind": "look_around"},
    ]


def test_verdicts_and_escalations_are_listed_and_capped():
    view = fold(PLAN)
    view.apply(ev("escalation", skill="backtrack", to="continue"))
    assert view.verdicts == [{"escalation": "backtrack budget spent: continue"}]
    for k in range(MAX_VERDICTS + 5):
        view.apply(verdict(k % 3))
    assert len(view.verdicts) == MAX_VERDICTS
    assert view.verdicts[-1]["sub_goal"] == (MAX_VERDICTS + 4) % 3
    assert "call" not in view.verdicts[-1]  # the reasoner's call record is not the page's


# ------------------------------------------------------------------------------------------------- retry
def test_retry_resets_the_view_to_a_fresh_attempt():
    view = fold(
        ev("start", scene=1000, instruction="go", pose=pose(1.0, 1.0), worker=0),
        PLAN,
        ev("candidates", frame=4, pose=pose(1.0, 1.0), candidates=[cand(0, 0.0)]),
        decision(1),
        ev("move", pose=pose(2.0, 2.0)),
        verdict(1, "stay"),
        ev("skill", skill="stay"),
        ev("teleport"),
    )
    view.apply(ev("retry", attempt=2))
    snap = view.snapshot()
    assert snap["plan"] == [] and snap["path"] == [] and snap["marks"] == []
    assert snap["candidates"] == [] and snap["frame"] is None and snap["decision"] is None
    assert snap["decisions"] == 0 and snap["verdicts"] == [] and snap["result"] is None
    assert snap["episode_id"] == EID
    assert snap["notes"] == ["attempt 2: the last one ended by a fault of the system"]
    view.apply(ev("start", scene=1000, instruction="go", pose=pose(1.0, 1.0), worker=1))
    assert view.snapshot()["path"] == [[1.0, 1.0, 0]] and view.worker == 1


def test_a_retried_episode_running_again_is_running():
    view = fold(ev("start", pose=pose(1.0, 1.0)), PLAN, ev("retry", attempt=2))
    view.apply(ev("start", pose=pose(1.0, 1.0)))
    view.apply(PLAN)
    assert view.status() == "running"


# ------------------------------------------------------------------------------- unknown and malformed
def test_unknown_event_types_are_counted_in_the_notes():
    view = fold(PLAN, ev("teleport"), ev("teleport"), {"episode_id": EID, "t": 1.0}, ev("dance"))
    assert view.events == 5
    assert view.snapshot()["notes"] == [
        "1 event(s) of unknown type 'None', not shown",
        "1 event(s) of unknown type 'dance', not shown",
        "2 event(s) of unknown type 'teleport', not shown",
    ]
    assert states(view) == ["active", "todo", "todo"]  # the known one still folded in


MALFORMED = {
    "move without pose": ev("move", collided=False, steps=3),
    "move with a NaN pose": ev("move", pose=pose(math.nan, 1.0)),
    "move with an infinite pose": ev("move", pose=pose(1.0, math.inf)),
    "move with a pose that is a list": ev("move", pose=[1.0, 2.0, 0.0]),
    "move with a pose lacking heading": ev("move", pose={"x": 1.0, "y": 2.0}),
    "start without pose": ev("start", scene=1000, instruction="go"),
    "plan without sub_instructions": ev("plan"),
    "plan of strings": ev("plan", sub_instructions=["go"]),
    "candidates without candidates": ev("candidates", frame=1, pose=pose(1.0, 1.0)),
    "candidates with a NaN heading": ev(
        "candidates", frame=1, pose=pose(1.0, 1.0), candidates=[cand(0, math.nan)]
    ),
    "candidates with a word for a heading": ev(
        "candidates", frame=1, pose=pose(1.0, 1.0), candidates=[cand(0, "left")]
    ),
    "decision with a word for sub_goal": ev("decision", sub_goal="two", choice=0),
    "skill without skill": ev("skill", sub_goal=0),
    "escalation without to": ev("escalation", skill="stay"),
}


@pytest.mark.parametrize("event", MALFORMED.values(), ids=MALFORMED.keys())
def test_a_malformed_event_becomes_a_note_and_never_raises(event):
    view = fold(ev("start", pose=pose(1.0, 1.0)), PLAN)
    before = view.snapshot()
    view.apply(event)  # must not raise
    snap = view.snapshot()
    assert len(snap["notes"]) == 1 and snap["notes"][0].startswith(f"a {event['type']} event")
    assert snap["path"] == before["path"] and snap["pose"] == before["pose"]
    assert snap["status"] != "success"
    view.apply(ev("move", pose=pose(2.0, 2.0)))  # and the view goes on
    assert view.path[-1][:2] == [2.0, 2.0]
    json.dumps(snap, allow_nan=False)  # still what a page can be sent


STILL_RAISING = {
    "t that is a word": ev("move", t="soon", pose=pose(2.0, 2.0)),
    "t that is a list": ev("move", t=[1], pose=pose(2.0, 2.0)),
    "decision with an infinite sub_goal": ev("decision", sub_goal=math.inf, choice=0),
    "candidates with an infinite heading": ev(
        "candidates", frame=1, pose=pose(1.0, 1.0), candidates=[cand(0, math.inf)]
    ),
}


@pytest.mark.parametrize("event", STILL_RAISING.values(), ids=STILL_RAISING.keys())
def test_a_malformed_time_or_an_infinite_number_is_a_note_too(event):
    view = fold(ev("start", pose=pose(1.0, 1.0)), PLAN)
    view.apply(event)
    assert len(view.notes()) == 1


def test_text_where_the_page_expects_a_number_is_not_passed_on():
    payload = "<img src=x onerror=alert(1)>"
    view = fold(
        ev("candidates", frame=0, pose=pose(1.0, 1.0), candidates=[cand(payload, 0.0)]),
        {**verdict(0), "sub_goal": payload},
    )
    snap = view.snapshot()
    # the page writes these fields as numbers; the notes that quote the payload it writes escaped
    assert payload not in json.dumps([snap["candidates"], snap["verdicts"]])
    assert len(snap["notes"]) == 2


# -------------------------------------------------------------------------------------------- the outcome
OUTCOME = {
    "episode_id": EID,
    "status": "ok",
    "metrics": {"SR": 1.0, "SPL": 0.8},
    "goal": [7.5, 1.25],
    "reference_path": [[1.0, 1.0], [4.0, 1.0], [7.5, 1.25]],
}


def episode_events() -> list[dict]:
    return [
        ev("start", t=1.0, scene=1000, instruction="go to the fridge", pose=pose(1.0, 1.0), worker=0),
        ev("candidates", t=1.1, frame=0, pose=pose(1.0, 1.0), candidates=[cand(0, 0.0), cand(1, 1.5)]),
        {**PLAN, "t": 1.2},
        decision(0, choice=0, t=1.3),
        ev("candidates", t=1.4, frame=1, pose=pose(2.5, 1.0), candidates=[cand(0, 0.3)]),
        ev("move", t=1.4, pose=pose(2.5, 1.0), collided=False, steps=10),
        decision(0, choice=0, t=1.5),
        ev("candidates", t=1.6, frame=2, pose=pose(4.0, 1.0), candidates=[cand(0, -0.3)]),
        ev("move", t=1.6, pose=pose(4.0, 1.0), collided=False, steps=10),
        verdict(0, "continue"),
        ev("skill", t=1.7, skill="continue", sub_goal=0),
        decision(1, choice=-1, t=1.8),
        ev("result", t=1.9, stopped=True, end="stopped", decisions=3),
    ]


def test_the_snapshot_holds_no_goal_or_reference_path_before_the_episode_ends():
    events = episode_events()
    # a careless sender's extra fields do not leak through either
    events = [{**e, "goal": [7.5, 1.25], "reference_path": [[0.0, 0.0]]} for e in events]
    view = EpisodeView(EID)
    for e in events[:-1]:
        view.apply(e)
        snap = view.snapshot()
        assert snap["outcome"] is None
        text = json.dumps(snap)
        assert '"goal"' not in text and "reference_path" not in text and "7.5" not in text
    view.apply(events[-1])
    assert view.snapshot()["outcome"] is None  # ended: nothing of the evaluator's came yet
    view.outcome = OUTCOME
    assert view.snapshot()["outcome"]["reference_path"] == OUTCOME["reference_path"]
    assert view.status() == "success"


def test_steps_give_a_snapshot_after_the_plan_one_per_decision_and_the_outcome_only_on_the_last():
    snaps = steps(episode_events(), EID, OUTCOME)
    assert len(snaps) == 1 + 3 + 1
    assert [s["decisions"] for s in snaps] == [0, 1, 2, 3, 3]
    assert [s["outcome"] for s in snaps[:-1]] == [None] * 4
    assert snaps[-1]["outcome"] == OUTCOME and snaps[-1]["status"] == "success"
    assert [s["frame"] for s in snaps] == [0, 0, 1, 2, 2]
    # each snapshot is the episode as it stood then: the path grows step by step
    assert [len(s["path"]) for s in snaps] == [1, 1, 2, 3, 3]
    assert [[p[2] for p in s["path"]] for s in snaps][-1] == [0, 0, 0]
    assert [s["decision"]["choice"] if s["decision"] else None for s in snaps] == [None, 0, 0, -1, -1]
    assert [[p["state"] for p in s["plan"]] for s in (snaps[0], snaps[-2], snaps[-1])] == [
        ["active", "todo", "todo"],
        ["done", "active", "todo"],
        ["done", "done", "done"],
    ]
    for s in snaps:
        json.dumps(s, allow_nan=False)


def test_steps_without_an_outcome_or_events_still_end_with_one_snapshot():
    snaps = steps(episode_events(), EID)
    assert snaps[-1]["outcome"] is None and snaps[-1]["status"] == "ended"
    empty = steps([], EID, OUTCOME)
    assert len(empty) == 1 and empty[0]["outcome"] == OUTCOME and empty[0]["path"] == []


# ---------------------------------------------------------------------------------------------- candidates
HEADINGS = [0.0, 0.2, -0.2, math.pi / 6, 1.0, -2.5, math.pi, -math.pi, 3 * math.pi, 0.785, -0.785]


def test_candidates_are_placed_in_the_strip_as_strip_place_says():
    view = fold(
        ev(
            "candidates",
            frame=3,
            pose=pose(1.0, 2.0, 0.5),
            candidates=[cand(i, h) for i, h in enumerate(HEADINGS)],
        )
    )
    got = view.snapshot()["candidates"]
    assert [c["index"] for c in got] == list(range(len(HEADINGS)))
    for c, heading in zip(got, HEADINGS, strict=True):
        slot, across = strip_place(heading)
        assert (c["slot"], c["across"]) == (slot, round(across, 4))
        assert c["heading"] == heading and 0 <= c["slot"] < 12 and 0.0 <= c["across"] <= 1.0
        assert c["description"] == f"way {c['index']}" and c["room"] == "hall"
    by_heading = dict(zip(HEADINGS, got, strict=True))
    # straight ahead is the middle of view 0, which panorama_strip puts in slot 5; right of it is right
    assert (by_heading[0.0]["slot"], by_heading[0.0]["across"]) == (5, 0.5)
    assert by_heading[0.2]["slot"] == 5 and by_heading[0.2]["across"] > 0.5 > by_heading[-0.2]["across"]
    assert by_heading[math.pi / 6]["slot"] == 6 and by_heading[math.pi / 6]["across"] == 0.5
    assert (
        by_heading[math.pi]["slot"] == by_heading[-math.pi]["slot"] == by_heading[3 * math.pi]["slot"] == 11
    )


def test_a_new_perception_replaces_the_candidates_and_clears_the_decision():
    view = fold(
        ev("candidates", frame=0, pose=pose(1.0, 1.0), candidates=[cand(0, 0.0), cand(1, 1.0)]),
        decision(0),
    )
    assert view.snapshot()["decision"]["choice"] == 0
    view.apply(ev("candidates", frame=1, pose=pose(2.0, 1.0, 0.3), candidates=[cand(0, -1.0, extra="x")]))
    snap = view.snapshot()
    assert snap["frame"] == 1 and snap["decision"] is None
    assert [c["heading"] for c in snap["candidates"]] == [-1.0] and "extra" not in snap["candidates"][0]
    assert snap["pose"] == {"x": 2.0, "y": 1.0, "heading": 0.3}

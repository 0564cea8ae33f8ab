"""The history grammar the navigator writes and the rules reasoner reads back."""

from __future__ import annotations

import math

import pytest

from tsnav.kernel.history import (
    LOOKED_AROUND,
    STAYED,
    Step,
    began,
    doorways_passed,
    last_step,
    passed_doorway,
    recent_steps,
    steps_since_began,
    sub_instructions_begun,
    turn_phrase,
    turns_since_began,
)


def test_moves_read_with_their_turn() -> None:
    assert turn_phrase(math.radians(4)) == "went straight"
    assert turn_phrase(math.radians(90)) == "turned 90° right and went"
    assert turn_phrase(math.radians(-35)) == "turned 35° left and went"


def test_turns_count_from_the_last_began_line() -> None:
    history = [
        began(1, "Turn left."),
        "step 1: turned 90° left and went 1.5 m towards 1.5 m left",
        began(2, "Turn right and stop at the sink."),
        "step 2: went straight 2.0 m towards 2.0 m ahead",
        "step 3: turned 45° right and went 1.5 m towards a sink 1.0 m",
        "step 4: no way on; turned 180° around",
    ]
    assert turns_since_began(history) == pytest.approx([0.0, math.radians(45), math.pi])
    assert turns_since_began(history[:3]) == []
    assert turns_since_began(history[3:]) is None  # the began line was cut off: unknown
    assert began(2, "Go.", again=True) == "began sub-instruction 2 again: 'Go.'"
    assert sub_instructions_begun([*history, began(2, "Go.", again=True)]) == [
        "Turn left.",
        "Turn right and stop at the sink.",
        "Go.",
    ]


def test_the_last_step_is_where_the_agent_stands() -> None:
    walk = "step 2: turned 90° left and went 3.0 m towards 3.0 m left; a silver painting 3.9 m left"
    step = last_step([walk, began(2, "Turn left at the painting."), f"{LOOKED_AROUND} 2: nothing"])
    assert step == Step(-math.pi / 2, 3.0, "3.0 m left; a silver painting 3.9 m left")
    # staying is no move: the walk before it still says where the agent stands, and turns nothing
    stayed = [began(2, "Stop at the painting."), walk, f"{STAYED} 3: the painting is here"]
    assert last_step(stayed) == step and turns_since_began(stayed) == [-math.pi / 2]
    blocked = last_step(["step 1: went straight 0.4 m towards 2.0 m ahead (blocked on the way)"])
    assert blocked == Step(0.0, 0.4, "2.0 m ahead")
    # a backtrack or a dead end moved the agent elsewhere: the step no longer says where it stands
    assert last_step([walk, "went back to where step 0 ended: the way taken from there was wrong"]) is None
    assert last_step([walk, "step 3: no way on; turned 180° around"]) is None
    assert last_step([began(1, "Go.")]) is None


def test_the_walks_since_the_sub_instruction_began() -> None:
    history = [
        "step 1: went straight 2.0 m towards 2.0 m ahead",
        began(2, "Turn right at the lamp."),
        "step 2: turned 90° right and went 1.5 m towards 1.5 m right; a lamp 1.6 m right",
        "step 3: no way on; turned 180° around",
        f"{STAYED} 4: the lamp is here",
        "step 5: turned 35° left and went 2.0 m towards 2.0 m slightly left",
    ]
    walks = steps_since_began(history)
    assert [round(math.degrees(w.turn)) for w in walks] == [90, -35]
    assert walks[0] == Step(math.radians(90), 1.5, "1.5 m right; a lamp 1.6 m right")
    assert len(steps_since_began(history[:1])) == 1  # no began line: every walk


def test_doorways_walked_by_are_counted_since_the_sub_instruction_began() -> None:
    history = [
        passed_doorway(2, "right", "kitchen"),
        began(2, "Take the second door on the left."),
        "step 3: went straight 2.0 m towards the open way",
        passed_doorway(3, "left", "office"),
        passed_doorway(3, "right", "bathroom"),
        "step 4: went straight 1.5 m towards the open way",
        passed_doorway(4, "left", "Unknown room!"),  # not the grammar: not counted
    ]
    assert history[3] == "passed at step 3: a doorway on the left into an office"
    assert doorways_passed(history) == [("left", "office"), ("right", "bathroom")]
    assert last_step(history[:5]).metres == 2.0  # a passed line leaves the agent where the step ended


def test_recent_steps_cross_sub_goals_but_not_a_way_back():
    history = [
        "began sub-instruction 1: 'Walk down the hall.'",
        "step 1: went straight 2.0 m towards 2.0 m ahead in the hallway",
        "began sub-instruction 2: 'Enter the kitchen.'",
        "step 2: turned 30° left and went 1.5 m towards a doorway into a kitchen 1.0 m slightly left",
    ]
    assert [s.metres for s in recent_steps(history, 4)] == [2.0, 1.5]
    assert [s.metres for s in recent_steps(history, 1)] == [1.5]
    back = [*history, "went back to where step 1 ended: the way taken from there was wrong"]
    assert recent_steps(back, 4) == []

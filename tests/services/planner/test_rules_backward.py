"""The rules look-backward judge, and RulesBackend's three stages giving schema-valid answers."""

from __future__ import annotations

import math

from tsnav.llm.schemas import DECISIONS, BackwardAnswer, parse_backward, parse_forward, parse_now
from tsnav.llm.stages import (
    BackwardRequest,
    Candidate,
    ForwardRequest,
    NowRequest,
    ReplayStep,
    SeenObject,
)
from tsnav.services.planner.backends.rules import RulesBackend
from tsnav.services.planner.backends.rules_backward import WANDER_STEPS, decide_backward


def step(seen, room="hallway", dist=2.0, turn=0.0, objects=()):
    return ReplayStep(seen, room, dist, turn, tuple(objects))


def judge(finished, current, marks, replay) -> BackwardAnswer:
    ans = decide_backward(BackwardRequest(tuple(finished), current, tuple(marks), tuple(replay)))
    assert ans.decision in DECISIONS and 0 <= ans.confidence <= 10
    parse_backward(ans.__dict__)
    return ans


def test_continue_when_landmark_in_last_step() -> None:
    replay = [
        step("2.0 m ahead in the bedroom", room="bedroom"),
        step("a doorway into a hallway 1.0 m ahead", room="bedroom"),
        step(
            "2.0 m ahead in the kitchen; a white refrigerator 1.2 m ahead",
            room="kitchen",
            objects=["white refrigerator"],
        ),
    ]
    ans = judge(["Exit the bedroom."], "Stop next to the fridge.", ["fridge"], replay)
    assert ans.decision == "continue" and ans.confidence >= 7
    assert ans.followed_in_order.startswith("Yes")


def test_look_around_when_never_seen() -> None:
    replay = [step("2.0 m ahead in the hallway"), step("1.5 m slightly left in the hallway", turn=-30)]
    ans = judge([], "Stop by the piano.", ["piano"], replay)
    assert ans.decision == "look_around" and ans.confidence <= 5
    assert "piano" in ans.missed


def test_still_in_the_room_to_leave_backtracks_only_when_the_sub_goal_began_outside_it() -> None:
    # began in the bedroom: going back to where the sub-goal began would leave nothing behind
    replay = [step("2.0 m ahead in the bedroom", room="bedroom") for _ in range(4)]
    ans = judge([], "Exit the bedroom.", ["bedroom"], replay)
    assert ans.decision == "stay" and "still in the bedroom" in ans.missed
    # began in the hallway and walked into the bedroom it was to leave: the way from x_r was wrong
    into = [
        ReplayStep("2.0 m ahead in the hallway", "hallway", 2.0, 0.0, sub_goal=0),
        *(ReplayStep("2.0 m ahead in the bedroom", "bedroom", 2.0, 0.0, sub_goal=1) for _ in range(3)),
    ]
    assert judge(["Walk down the hallway."], "Exit the bedroom.", ["bedroom"], into).decision == "backtrack"


def test_a_turn_the_other_way_is_excused_once_the_room_asked_for_is_reached() -> None:
    text = "Turn right and walk out of the bedroom into the hallway."
    start = step("2.0 m ahead in the bedroom", room="bedroom")
    out = step("a doorway into a hallway 1.5 m behind left", room="hallway", turn=-150)
    assert judge([], text, ["bedroom", "hallway"], [start, out]).decision == "continue"
    inside = step("1.5 m behind left in the bedroom", room="bedroom", turn=-150)
    assert judge([], text, ["bedroom", "hallway"], [start, inside]).decision == "backtrack"


def test_backtrack_walked_past() -> None:
    replay = [step("a red sofa 2.0 m ahead", objects=["red sofa"])] + [step("2.0 m ahead") for _ in range(4)]
    assert judge([], "Stop at the couch.", ["couch"], replay).decision == "backtrack"


def test_backtrack_opposite_turn() -> None:
    replay = [step("2.0 m ahead"), step("2.0 m right", turn=90)]
    assert judge([], "Turn left.", [], replay).decision == "backtrack"
    assert judge([], "Turn right.", [], replay).decision == "continue"


def test_stay_for_far_landmark() -> None:
    replay = [step("2.0 m ahead"), step("1.0 m ahead; a bed 4.5 m ahead", dist=1.0, objects=["bed"])]
    ans = judge([], "Stop next to the bed.", ["bed"], replay)
    assert ans.decision == "stay"


def test_a_landmark_counts_as_seen_by_its_head_noun_as_look_now_scores_it() -> None:
    # look now walked to the side table for "the hall table"; the console table further off is no reason
    # to dispute it
    near = [step("2.0 m ahead", objects=["grey side table 0.7 m", "beige console table 3.9 m"])]
    assert judge([], "Stop next to the hall table.", ["hall table"], near).decision == "continue"
    # a table lamp is a lamp, not a table
    lamp = [step("2.0 m ahead", objects=["black table lamp 0.5 m"]), step("1.5 m ahead")]
    assert "hall table" in judge([], "Stop next to the hall table.", ["hall table"], lamp).missed


def test_a_room_the_route_never_names_is_a_wrong_turn_to_undo() -> None:
    def verdict(current, *rooms):
        replay = [step(f"2.0 m ahead in the {r}", room=r) for r in rooms]
        return judge(["Leave the kitchen."], current, [], replay)

    ans = verdict("Go into the bedroom.", "hallway", "bathroom")
    assert ans.decision == "backtrack" and "walked into the bathroom" in ans.missed
    # still searching from where the sub-goal began, crossing a hall or living room, or in a room the
    # route names: look again from here
    assert verdict("Go into the bedroom.", "hallway", "hallway").decision == "stay"
    assert verdict("Go into the bedroom.", "hallway", "living room").decision == "stay"
    assert verdict("Go through the bathroom into the bedroom.", "hallway", "bathroom").decision != "backtrack"
    assert verdict("Go into the bedroom.", "hallway", "kitchen").decision == "stay"  # the kitchen: named


def test_a_doorway_walked_to_is_a_doorway_seen() -> None:
    replay = [
        step("2.0 m ahead in the hallway"),
        step("a doorway into a bathroom 1.5 m right; a brown mirror 1.1 m right", dist=1.5, turn=90.0),
    ]
    ans = judge([], "Stop in the doorway leading out of the hallway.", ["doorway", "hallway"], replay)
    assert ans.decision == "continue" and ans.missed == "nothing"
    # the doorway is what showed: without the step that walked to it, it is still to look for
    before = judge([], "Stop in the doorway leading out of the hallway.", ["doorway", "hallway"], replay[:1])
    assert before.decision == "look_around" and "doorway" in before.missed
    ans = judge([], "Turn left at the door.", ["door"], replay[:1])
    assert ans.decision != "continue" or ans.confidence < 5  # no door in sight: nothing confirms it


def test_a_landmark_walked_towards_counts_from_where_the_walk_ended() -> None:
    # seen 4.5 m ahead, then 2.0 m walked straight at it: 2.5 m off, near enough
    towards = [step("2.0 m ahead"), step("2.0 m ahead; a bed 4.5 m ahead")]
    assert judge([], "Stop next to the bed.", ["bed"], towards).decision == "continue"
    # seen 4.5 m to the left, and the walk went ahead: still about 4.9 m off
    aside = [step("2.0 m ahead"), step("2.0 m ahead; a bed 4.5 m left")]
    ans = judge([], "Stop next to the bed.", ["bed"], aside)
    assert ans.decision == "stay" and "4.9 m" in ans.reasoning


def test_order_audit() -> None:
    replay = [
        step("a piano 2.0 m ahead", objects=["piano"]),
        step("a sofa 2.0 m ahead", objects=["sofa"]),
        step("a bed 1.0 m ahead", objects=["bed"]),
    ]
    ok = judge(["Walk past the sofa.", "Go past the piano."], "Stop at the bed.", ["bed"], replay)
    assert ok.followed_in_order.startswith("No")
    assert 0 <= ok.confidence <= 10


def test_backend_three_stages() -> None:
    b = RulesBackend()
    assert b.name == "rules"
    fwd = b.forward(ForwardRequest("Exit the bedroom and turn left. Stop next to the fridge."))
    parse_forward(
        {"sub_instructions": [{"text": s.text, "landmarks": list(s.landmarks)} for s in fwd.sub_instructions]}
    )
    assert fwd.sub_instructions[-1].landmarks == ("fridge",)
    cands = (
        Candidate(0, math.radians(-90), "left", 2.0, "2.0 m left in the hallway", (), "hallway"),
        Candidate(
            1,
            0.0,
            "ahead",
            2.0,
            "a white refrigerator 3.0 m ahead",
            (SeenObject("white refrigerator", 0.0, 3.0),),
            "kitchen",
        ),
    )
    now = b.now(NowRequest("Stop next to the fridge.", ("fridge",), cands))
    parse_now(now.__dict__, len(cands))
    assert now.choice == 1
    back = b.backward(
        BackwardRequest(
            ("Exit the bedroom.",),
            "Stop next to the fridge.",
            ("fridge",),
            (step("a white refrigerator 1.0 m ahead", objects=["white refrigerator"]),),
        )
    )
    parse_backward(back.__dict__)
    assert back.decision == "continue"


def test_a_turn_at_a_landmark_is_done_only_with_the_turn() -> None:
    at_lamp = step("a standing lamp 1.0 m ahead", turn=0.0, objects=["standing lamp 1.0 m"])
    ans = judge(["Walk out of the bedroom."], "Turn left at the standing lamp.", ["standing lamp"], [at_lamp])
    assert ans.decision == "stay"  # at the lamp, the turn still to make: the same lamp turned at continues
    turned = step("2.0 m left in the hallway", turn=-90.0, objects=["standing lamp 1.5 m"])
    ans = judge(
        ["Walk out of the bedroom."], "Turn left at the standing lamp.", ["standing lamp"], [at_lamp, turned]
    )
    assert ans.decision == "continue"


def test_a_landmark_never_seen_after_several_steps_goes_on_with_low_confidence() -> None:
    wander = [ReplayStep(f"{2 + k % 2} m ahead", "hallway", 2.0, 0.0, (), 1) for k in range(WANDER_STEPS)]
    ans = judge(["Walk out of the bedroom."], "Stop next to the piano.", ["piano"], wander)
    assert ans.decision == "continue" and "the piano not seen yet" in ans.missed
    assert ans.confidence <= 3
    ans = judge(["Walk out of the bedroom."], "Stop next to the piano.", ["piano"], wander[:-1])
    assert ans.decision == "look_around"


def test_walking_past_counts_only_sightings_on_the_current_sub_goal() -> None:
    earlier = ReplayStep("a black piano 5.0 m ahead", "living room", 2.0, 0.0, ("black piano 5.0 m",), 0)
    later = [ReplayStep("2.0 m ahead", "hallway", 2.0, 0.0, (), 1) for _ in range(3)]
    ans = judge(["Go into the living room."], "Walk to the piano.", ["piano"], [earlier, *later])
    assert ans.decision != "backtrack" and "walked past" not in ans.missed


def test_a_landmark_to_walk_by_is_passed_not_lost() -> None:
    sofa = ReplayStep("2.0 m ahead; a red sofa 1.0 m left", "living room", 2.0, 0.0, ("red sofa 1.0 m",), 1)
    on = [ReplayStep(f"{d} m ahead", "living room", 2.0, 0.0, (), 1) for d in (2, 3, 2)]
    ans = judge(["Enter the living room."], "Head past the red sofa.", ["red sofa"], [sofa, *on])
    assert ans.decision == "continue" and "walked past" not in ans.missed
    ans = judge(["Enter the living room."], "Stop at the red sofa.", ["red sofa"], [sofa, *on])
    assert ans.decision == "backtrack" and "walked past the red sofa" in ans.missed  # to reach, not to pass
    ans = judge(["Enter the living room."], "Stop by the red sofa.", ["red sofa"], [sofa, *on])
    assert ans.decision == "backtrack"  # "stop by" is a stop, not a walk-by
    for text in ("Go straight, pass the red sofa.", "Turn left and pass the red sofa on your right."):
        ans = judge(["Enter the living room."], text, ["red sofa"], [sofa, *on])
        assert ans.decision == "continue" and "walked past" not in ans.missed  # "pass" after a comma, "and"


def test_only_the_current_sub_goals_steps_can_contradict_it() -> None:
    def on(sub_goal: int, room: str, turn: float = 0.0) -> ReplayStep:
        return ReplayStep("2.0 m ahead", room, 2.0, turn, (), sub_goal)

    walked_in = [on(0, "bathroom"), on(0, "bathroom"), on(0, "bathroom", turn=90.0)]
    # the steps that walked into the bathroom are in it, and turned right: neither says "exit the
    # bathroom and turn left" failed, as it has not begun
    ans = judge(["Walk into the bathroom."], "Exit the bathroom and turn left.", ["bathroom"], walked_in)
    assert ans.decision != "backtrack"
    stuck = [*walked_in, on(1, "bathroom"), on(1, "bathroom"), on(1, "bathroom")]
    ans = judge(["Walk into the bathroom."], "Exit the bathroom and turn left.", ["bathroom"], stuck)
    # counted now; it began in the bathroom, so it looks on for the way out rather than going back
    assert ans.decision == "stay" and "still in the bathroom" in ans.missed
    wrong_turns = [*walked_in, on(1, "hallway", turn=90.0), on(1, "hallway", turn=80.0)]
    assert judge(["Walk into the bathroom."], "Turn left.", [], wrong_turns).decision == "backtrack"
    assert judge(["Walk into the bathroom."], "Turn left.", [], walked_in).decision != "backtrack"


def test_a_side_cue_asks_no_turn() -> None:
    rights = [step("2.0 m ahead", turn=90.0), step("a sofa 1.0 m ahead", turn=80.0, objects=["sofa"])]
    assert judge([], "Walk past the sofa on your left.", ["sofa"], rights).decision == "continue"
    assert judge([], "Turn left and walk to the sofa.", ["sofa"], rights).decision == "backtrack"


def test_a_turn_made_at_the_landmark_is_done_however_far_the_walk_after_it_went() -> None:
    up_to = ReplayStep("2.0 m ahead; a grey framed picture 2.5 m ahead", "hallway", 2.0, 0.0, (), 0)
    # turned right with the picture 0.8 m off, then walked 3 m on: it is behind now, 3.8 m away
    turned = ReplayStep(
        "3.0 m right in the hallway; a grey framed picture 0.8 m left", "hallway", 3.0, 90.0, (), 1
    )
    done = ["Leave the bedroom for the hallway."]
    ans = judge(done, "Turn right at the grey framed picture.", ["grey framed picture"], [up_to, turned])
    assert ans.decision == "continue" and ans.missed == "nothing"
    # the same turn made where the picture was 5 m off is no turn at it
    far = [
        ReplayStep("2.0 m ahead; a grey framed picture 9.0 m ahead", "hallway", 2.0, 0.0, (), 0),
        ReplayStep(
            "3.0 m right in the hallway; a grey framed picture 5.0 m left", "hallway", 3.0, 90.0, (), 1
        ),
    ]
    ans = judge(done, "Turn right at the grey framed picture.", ["grey framed picture"], far)
    assert ans.decision != "continue"


def test_back_in_a_room_the_route_left_is_reported_not_undone() -> None:
    left = ReplayStep("a doorway into a hallway 1.0 m ahead", "hallway", 2.0, 0.0, (), 0)
    back = [ReplayStep("1.8 m right in the bedroom", "bedroom", 1.8, 90.0, (), 1) for _ in range(2)]
    ans = judge(["Leave the bedroom for the hallway."], "Turn right.", [], [left, *back])
    assert "back in the bedroom" in ans.missed
    assert ans.decision != "backtrack"


def test_what_was_measured_around_the_viewpoint_beats_the_estimate_from_before_the_walk() -> None:
    # seen 3.8 m left before a 2 m walk slightly left: about 3.1 m off by the estimate; measured 1.9 m there
    arrived = step(
        "2.0 m slightly left in the living room; a teal sofa 3.8 m left",
        room="living room",
        turn=-36.0,
        objects=["orange rug 1.3 m", "teal sofa 1.9 m"],
    )
    ans = judge(["Enter the living room."], "Stop in front of the couch.", ["couch"], [arrived])
    assert ans.decision == "continue"
    unmeasured = step(
        "2.0 m slightly left in the living room; a teal sofa 3.8 m left", "living room", turn=-36.0
    )
    ans = judge(["Enter the living room."], "Stop in front of the couch.", ["couch"], [unmeasured])
    assert ans.decision == "stay" and "3.1 m" in ans.reasoning


def test_a_room_passed_through_is_not_the_room_the_sub_goal_asks_for() -> None:
    text = "Then head through the kitchen into the dining room."
    in_kitchen = step("2.0 m ahead in the kitchen", room="kitchen")
    ans = judge(["Leave the living room."], text, ["kitchen", "dining room"], [in_kitchen])
    assert ans.decision == "stay" and "not in the dining room yet" in ans.missed
    in_dining = step("2.0 m ahead in the dining room", room="dining room")
    ans = judge(["Leave the living room."], text, ["kitchen", "dining room"], [in_kitchen, in_dining])
    assert ans.decision == "continue"


def test_the_other_bedroom_is_not_the_one_the_sub_goal_began_in() -> None:
    text = "Then head through the doorway into the other bedroom."
    here = step("2.0 m ahead in the bedroom", room="bedroom")
    ans = judge(["Turn right."], text, ["doorway", "other bedroom"], [here, here])
    assert ans.decision == "stay" and "other bedroom" in ans.missed
    out, there = (
        step("a doorway into a hallway 1.0 m ahead"),
        step("2.0 m ahead in the bedroom", room="bedroom"),
    )
    assert (
        judge(["Turn right."], text, ["doorway", "other bedroom"], [here, out, there]).decision == "continue"
    )


def test_a_description_is_nothing_to_audit() -> None:
    here = step("2.0 m ahead in the living room", room="living room")
    ans = judge(["Stop by the shelf."], "The beige television stand will be in front of you.", [], [here])
    assert ans.decision == "continue"


def test_a_thing_to_walk_by_never_seen_is_no_reason_to_look_around() -> None:
    walks = [step("2.0 m ahead in the hallway"), step("1.5 m ahead in the hallway")]
    ans = judge([], "Pass the black bookshelf on your right.", ["black bookshelf"], walks)
    assert ans.decision == "continue" and ans.confidence >= 5
    assert judge([], "Stop at the black bookshelf.", ["black bookshelf"], walks).decision == "look_around"


def test_a_lone_turn_let_go_without_a_turn_the_other_way_continues() -> None:
    walked_on = [ReplayStep("2.0 m ahead in the hallway", "hallway", 2.0, 10.0, sub_goal=1)]
    ans = judge(["Walk down the hall."], "Turn right.", [], walked_on)
    assert ans.decision == "continue"
    turned_left = [ReplayStep("2.0 m left in the hallway", "hallway", 2.0, -90.0, sub_goal=1)]
    assert judge(["Walk down the hall."], "Turn right.", [], turned_left).decision == "backtrack"


def test_the_other_bedroom_entered_by_the_step_that_ended_the_sub_goal_before() -> None:
    text = "Go through the door into the other bedroom."
    hall = ReplayStep("1.8 m ahead in the hallway", "hallway", 1.8, 0.0, (), 0)
    into = ReplayStep("a doorway into a bedroom 0.9 m left", "bedroom", 1.5, -75.0, (), 0)
    assert judge(["And turn left."], text, ["door", "other bedroom"], [hall, into]).decision == "continue"
    stayed_in = ReplayStep("1.5 m left in the bedroom", "bedroom", 1.5, -75.0, (), 0)
    began_in = ReplayStep("2.0 m ahead in the bedroom", "bedroom", 2.0, 0.0, (), 0)
    ans = judge(["And turn left."], text, ["door", "other bedroom"], [began_in, stayed_in])
    assert ans.decision == "stay"


def test_a_narrow_hall_crossed_in_one_step_was_entered() -> None:
    # the step walked 2.3 m towards the hall's doorway 1.1 m off, and stands in the bedroom across it
    lounge = ReplayStep("1.5 m right in the living room", "living room", 1.5, 90.0, (), 0)
    across = ReplayStep("a doorway into a hallway 1.1 m behind right", "bedroom", 2.3, 160.0, (), 1)
    ans = judge(["And turn right."], "Head into the hallway.", ["hallway"], [lounge, across])
    assert ans.decision == "continue" and "not in the hallway yet" not in ans.missed
    # a step past the doorway that still stands in the room the sub-goal began in crossed nothing
    still = ReplayStep("a doorway into a hallway 1.1 m behind right", "living room", 2.3, 160.0, (), 1)
    assert (
        judge(["And turn right."], "Head into the hallway.", ["hallway"], [lounge, still]).decision
        != "continue"
    )
    # down the hall is along it: a step out of it into another room is no crossing
    assert (
        judge(["And turn right."], "Go down the hallway.", ["hallway"], [lounge, across]).decision
        != "continue"
    )
    # a step that stopped short of that doorway and stands in another room did not enter the hall
    short = ReplayStep(
        "a doorway into a hallway 3.0 m behind right; 2.0 m in the bedroom", "bedroom", 2.0, 160.0, (), 1
    )
    assert (
        judge(["And turn right."], "Head into the hallway.", ["hallway"], [lounge, short]).decision
        != "continue"
    )


def test_a_turn_at_a_landmark_look_now_let_go_is_not_searched_again() -> None:
    # look now walks a turn at an unseen landmark as many steps as the audit needs to let it go too
    from tsnav.services.planner.backends.rules_now import TURN_SEARCH_STEPS

    walks = [
        ReplayStep("2.0 m ahead in the hallway", "hallway", 2.0, 0.0, (), 0) for _ in range(TURN_SEARCH_STEPS)
    ]
    ans = judge([], "Turn left at the piano.", ["piano"], walks)
    assert ans.decision == "continue" and "the piano not seen yet" in ans.missed
    assert judge([], "Turn left at the piano.", ["piano"], walks[:-1]).decision == "look_around"


def test_a_lone_turn_handed_on_without_a_step_of_its_own_continues() -> None:
    earlier = [
        ReplayStep("2.0 m ahead in the hallway", "hallway", 2.0, 0.0, (), sub_goal=0),
        ReplayStep("2.0 m ahead in the hallway", "hallway", 2.0, 0.0, (), sub_goal=0),
    ]
    ans = judge(["Go down the hall."], "Turn left.", [], earlier)
    assert ans.decision == "continue"  # look now handed the turn on: the next sub-goal's step makes it
    wrong = [*earlier, ReplayStep("2.0 m right in the hallway", "hallway", 2.0, 90.0, (), sub_goal=1)]
    assert judge(["Go down the hall."], "Turn left.", [], wrong).decision != "continue"  # turned right

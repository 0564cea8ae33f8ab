"""The rules look-now reasoner: landmarks with synonyms and colours, directions, rooms, progress, errors."""

from __future__ import annotations

import math

import pytest

from tsnav.kernel.history import BEGAN
from tsnav.kernel.protocol import HERE
from tsnav.llm.schemas import SchemaError, parse_now
from tsnav.llm.stages import Candidate, NowRequest, SeenObject
from tsnav.services.planner.backends.rules_now import (
    _DEFERRED_RE,
    TURN_SEARCH_STEPS,
    after_walking,
    decide_now,
    described_bearings,
    destinations,
    direction_of,
    is_room,
    lexical_similarity,
    named_after,
    room_after,
    room_goals,
    rooms_walked,
    turns_at_landmark,
    turns_first,
    without_emphasis,
)

R = math.radians


def cand(i, deg, dist=2.0, objects=(), room="hallway", leads_to=None, desc=""):
    objs = tuple(SeenObject(n, R(h), d) for n, h, d in objects)
    return Candidate(i, R(deg), "", dist, desc or f"{dist} m", objs, room, leads_to)


def ask(text, cands, landmarks=(), history=(), then=None):
    ans = decide_now(NowRequest(text, tuple(landmarks), tuple(cands), tuple(history), then))
    # schema-valid as a parsed answer
    parse_now(
        {
            "thought": ans.thought,
            "distance_m": ans.distance_m,
            "choice": ans.choice,
            "complete": ans.complete,
        },
        len(cands),
    )
    return ans


def test_synonyms() -> None:
    assert lexical_similarity("fridge", "white refrigerator") == 1.0
    assert lexical_similarity("couch", "blue sofa") == 1.0
    assert lexical_similarity("sitting room", "living room") == 1.0
    assert lexical_similarity("living room", "dining room") == 0.0


def test_lexicon_kinds_parts_and_modifiers() -> None:
    # WordNet's relations, not a table of the benchmark's
    assert lexical_similarity("chair", "armchair") == 1.0  # an armchair is a chair
    assert lexical_similarity("lamp", "floor lamp") == 1.0
    assert lexical_similarity("the TV", "TV stand") == 1.0  # a compound's modifier thing
    assert lexical_similarity("kitchen", "kitchen counter") < 1.0  # a room is no counter in it
    assert lexical_similarity("sofa", "chair") == 0.0  # siblings are not the same thing
    assert lexical_similarity("bed", "dresser") == 0.0
    assert 0.0 < lexical_similarity("mattress", "bed") < 1.0  # a part of the bed
    # WordNet's shower stall is a booth, a kind of room; in a house it is the fixture one stops by
    assert not is_room("grey shower cubicle") and lexical_similarity("shower cubicle", "white shower") == 1.0


def test_typical_rooms_from_wordnet() -> None:
    from tsnav.services.planner.backends.rules_now import typical_rooms

    assert "kitchen.n.01" in typical_rooms("stove")  # a kitchen appliance
    assert "bathroom.n.01" in typical_rooms("bathtub")  # the bathroom's gloss and parts
    assert "bathroom.n.01" in typical_rooms("bathroom sink")  # the compound's room
    assert not typical_rooms("kitchen")


def test_stop_next_to_fridge_synonym_and_complete() -> None:
    cands = [
        cand(0, -60, 2.0, [("wooden chair", -60, 3.0)]),
        cand(1, 10, 2.0, [("white refrigerator", 12, 3.0)], room="kitchen"),
        cand(2, 90, 3.0, [("potted plant", 90, 3.5)]),
    ]
    ans = ask("Stop next to the fridge.", cands, ["fridge"])
    assert ans.choice == 1 and ans.complete
    assert ans.distance_m == pytest.approx(1.0, abs=0.05)
    # the refrigerator is what it stops by: without it nothing in view is the fridge
    assert not ask("Stop next to the fridge.", [cands[0], cands[2]], ["fridge"]).complete
    far = [cand(0, 0, 1.0, [("white refrigerator", 0, 5.0)]), cand(1, 90, 2.0)]
    ans = ask("Stop next to the fridge.", far, ["fridge"])
    assert ans.choice == 0 and not ans.complete
    assert ans.distance_m == pytest.approx(4.0, abs=0.05)


def test_turn_left() -> None:
    cands = [cand(0, 0, 3.0), cand(1, -90, 2.0), cand(2, 90, 2.0)]
    ans = ask("Turn left.", cands)
    assert ans.choice == 1 and ans.complete
    assert ask("Turn right.", cands).choice == 2
    assert ask("Walk straight ahead.", cands).choice == 0


def test_a_lone_turn_with_no_way_that_way_keeps_the_line_then_lets_the_next_sub_goal_lead() -> None:
    # the only ways: straight on, and one that doubles back to the left
    cands = [cand(0, 10, 2.0), cand(1, -140, 2.2)]
    began = ["began sub-instruction 2: 'Turn right.'"]
    first = ask("Turn right.", cands, history=began)
    assert first.choice == 0 and not first.complete  # never against the turn's side nor back
    walked = [*began, "step 4: went straight 2.0 m towards 2.0 m ahead in the hallway"]
    then = ask("Turn right.", cands, history=walked)
    assert then.choice == HERE and then.complete and then.distance_m == 0.0
    # a way that does turn right is taken, and makes the turn
    turned = ask("Turn right.", [*cands, cand(2, 75, 1.5)], history=walked)
    assert turned.choice == 2 and turned.complete
    # a step that went the other way is a turn missed, not a line kept: the search goes on
    went_left = [*began, "step 4: turned 90° left and went 2.0 m towards 2.0 m left in the hallway"]
    assert ask("Turn right.", cands, history=went_left).choice != HERE


def test_a_pass_with_no_way_on_is_done_where_the_agent_stands() -> None:
    # walked through the kitchen door with the fridge 2.0 m to the right: it is beside the agent now,
    # and the ways left lead back through the door or to where the agent has been
    came = "step 9: turned 87° right and went 3.0 m towards a doorway into a kitchen 1.3 m right; a silver refrigerator 2.0 m right"
    history = [came, "began sub-instruction 6: 'Head past the silver refrigerator.'"]
    back = [
        cand(
            0,
            -172,
            1.5,
            room="kitchen",
            leads_to="dining room",
            desc="a doorway into a dining room 2.3 m behind",
        ),
        cand(1, 90, 2.2, room="kitchen", desc="2.2 m right in the kitchen; been here before"),
    ]
    ans = ask("Head past the silver refrigerator.", back, history=history)
    assert (ans.choice, ans.complete, ans.distance_m) == (HERE, True, 0.0)
    # a way on is walked, and does the pass
    on = ask("Head past the silver refrigerator.", [*back, cand(2, 20, 2.0, room="kitchen")], history=history)
    assert on.choice == 2 and on.complete
    # nothing walked yet: the way behind is the way on
    assert ask("Head past the silver refrigerator.", back[:1]).choice == 0


def test_a_turn_at_a_landmark_that_never_comes_into_view_is_let_go() -> None:
    began = "began sub-instruction 4: 'Turn left at the piano.'"
    walks = [
        f"step {k}: went straight 2.0 m towards 2.0 m ahead in the hallway; a bench 3.0 m ahead"
        for k in range(5, 4 + TURN_SEARCH_STEPS)
    ]
    cands = [cand(0, 0, 2.0, [("bench", 0, 1.5)]), cand(1, -90, 2.0)]
    assert ask("Turn left at the piano.", cands, history=[began, *walks]).choice != HERE  # one step short: on
    walks.append(f"step {4 + TURN_SEARCH_STEPS}: went straight 2.0 m towards 2.0 m ahead in the hallway")
    gone = ask("Turn left at the piano.", cands, history=[began, *walks])
    assert (gone.choice, gone.complete, gone.distance_m) == (HERE, True, 0.0)
    # the piano in some view: the search for it goes on
    seen = [cand(0, 0, 2.0, [("black piano", 10, 4.0)]), cand(1, -90, 2.0)]
    assert ask("Turn left at the piano.", seen, history=[began, *walks]).choice != HERE


def test_a_slight_turn_is_not_made_by_a_way_straight_on() -> None:
    cands = [cand(0, 0, 3.0), cand(1, -25, 2.0)]
    assert ask("Take a slight left.", cands).choice == 1 and ask("Take a slight left.", cands).complete
    ahead = ask("Take a slight left.", [cand(0, 0, 3.0)])
    assert ahead.choice == 0 and not ahead.complete


def test_enter_kitchen() -> None:
    cands = [
        cand(0, 0, 3.0, desc="3.0 m ahead in the hallway"),
        cand(1, 45, 2.0, leads_to="kitchen", desc="a doorway into a kitchen 2.1 m slightly right"),
        cand(2, -45, 2.0, leads_to="bedroom", desc="a doorway into a bedroom 2.0 m slightly left"),
    ]
    ans = ask("Go into the kitchen.", cands, ["kitchen"])
    assert ans.choice == 1 and ans.complete
    assert ans.distance_m < 0.5


def test_the_door_into_a_named_room_is_that_rooms_doorway_not_any() -> None:
    office = cand(0, -60, 2.0, leads_to="office", desc="a doorway into an office 1.0 m left")
    on = cand(1, 0, 2.0, desc="2.0 m ahead in the hallway")
    # "the door into the bathroom" names which door: the office's is no better than walking on
    ans = ask("Head through the doorway into the bathroom.", [office, on], ["doorway", "bathroom"])
    assert ans.choice == 1 and not ans.complete
    # with no room named, any doorway is the one
    ans = ask("Go through the doorway.", [office, on], ["doorway"])
    assert ans.choice == 0


def test_a_way_back_into_the_room_asked_for_is_not_shunned_once_the_agent_overshot_it() -> None:
    # the last walks went through the hallway into the living room: the hallway's doorway behind is the
    # way there; a remembered one the agent never stood in may be another hallway: going on wins
    through = (
        "step 1: turned 10° right and went 2.0 m towards a doorway into a hallway 0.9 m ahead",
        "step 2: went straight 2.0 m towards a doorway into a living room 1.0 m ahead",
    )
    back = cand(
        0, 180, 1.5, room="living room", leads_to="hallway", desc="a doorway into a hallway 0.8 m behind"
    )
    on = cand(1, 10, 2.0, room="living room", desc="2.0 m ahead in the living room")
    assert ask("Head down the hallway.", [back, on], ["hallway"], through).choice == 0
    remembered = "1.5 m behind in the bedroom; towards the doorway into a hallway seen before, 2.6 m"
    stood = ("step 4: went straight 1.5 m towards 1.5 m ahead in the hallway",)
    back = cand(0, 180, 1.5, room="bedroom", desc=remembered)
    side = cand(1, 120, 1.1, room="bedroom", desc="1.1 m right in the bedroom")
    assert ask("Then continue along the hallway.", [back, side], ["hallway"], stood).choice == 0
    assert ask("Then continue along the hallway.", [back, side], ["hallway"]).choice == 1
    # a way back into a room nobody asked for still loses to one on
    back = cand(
        0, 180, 1.5, room="living room", leads_to="kitchen", desc="a doorway into a kitchen 0.8 m behind"
    )
    assert ask("Head down the hallway.", [back, on], ["hallway"], through).choice == 1
    assert rooms_walked(through) == ["hallway", "living room"]
    assert rooms_walked(("went back to where step 1 ended: the way taken from there was wrong",)) == []


def test_a_room_named_after_the_thing_passed_is_where_the_sub_goal_ends() -> None:
    fridge = ("black fridge", 70, 1.2)  # beside the agent, as a thing passed is
    by_fridge = cand(0, 0, 2.0, objects=[fridge], room="kitchen", desc="2.0 m ahead in the kitchen")
    door = cand(1, 40, 2.0, room="kitchen", leads_to="dining room", desc="a doorway into a dining room 1.2 m")
    text = "And then walk past the black fridge until you reach the dining area."
    ans = ask(text, [by_fridge, door], ["black fridge", "dining area"])
    assert ans.choice == 1 and ans.complete  # not a stop at the fridge within reach
    # the room first, then the thing: the thing is where it ends
    text = "Walk into the kitchen and stop at the black fridge."
    assert ask(text, [by_fridge, door], ["kitchen", "black fridge"]).choice == HERE
    # the room only says where the thing is: the stop at it, within reach, is done here
    text = "Stop next to the black fridge in the kitchen."
    assert ask(text, [by_fridge, door], ["black fridge", "kitchen"]).choice == HERE
    assert named_after("past the fridge until the dining area", "dining area", "fridge")
    assert not named_after("into the kitchen and stop at the fridge", "kitchen", "fridge")


def test_exit_room() -> None:
    cands = [
        cand(0, 0, 3.0, room="bedroom"),
        cand(1, 60, 2.0, room="bedroom", leads_to="hallway"),
    ]
    assert ask("Exit the bedroom.", cands, ["bedroom"]).choice == 1


def test_a_room_to_leave_that_the_agent_is_out_of_already_is_done_where_it_stands() -> None:
    # out in the hall already: a step through the doorway ahead would carry it on into the living room
    out = [cand(0, 30, 1.5, leads_to="living room"), cand(1, -80, 2.0, room="hallway")]
    ans = ask("Head out of the bedroom.", out, ["bedroom"])
    assert ans.choice == HERE and ans.complete and ans.distance_m == 0.0
    # still inside it, or leaving for a named room, or with a turn to make: the step is still to take
    inside = [cand(0, 0, 3.0, room="bedroom"), cand(1, 60, 2.0, room="bedroom", leads_to="hallway")]
    assert ask("Head out of the bedroom.", inside, ["bedroom"]).choice == 1
    assert ask("Head out of the bedroom into the living room.", out, ["bedroom"]).choice == 0
    assert ask("Head out of the bedroom and turn left.", out, ["bedroom"]).choice != HERE


def test_colour_clash() -> None:
    cands = [
        cand(0, -30, 2.0, [("blue sofa", -30, 2.5)]),
        cand(1, 30, 2.0, [("red sofa", 30, 2.5)]),
    ]
    assert ask("Walk to the red sofa.", cands, ["red sofa"]).choice == 1
    flipped = [cand(0, -30, 2.0, [("red sofa", -30, 2.5)]), cand(1, 30, 2.0, [("blue sofa", 30, 2.5)])]
    assert ask("Walk to the red sofa.", flipped, ["red sofa"]).choice == 0


def test_no_going_back_without_turn_around() -> None:
    cands = [cand(0, 175, 4.0), cand(1, 20, 1.5)]
    assert ask("Walk down the hallway.", cands).choice == 1
    assert ask("Turn around.", cands).choice == 0


def test_single_and_none() -> None:
    ans = ask("Go to the piano.", [cand(3, 170, 1.0)])
    assert ans.choice == 0 and ans.distance_m == 5.0 and not ans.complete
    # a thing to walk by that is nowhere in view: walking on is all it asks, not a search
    ans = ask("Go past the piano.", [cand(3, 170, 1.0)])
    assert ans.choice == 0 and ans.complete
    ans = ask("Go past the piano.", [cand(3, 170, 1.0, objects=[("black piano", 170, 3.0)])])
    assert not ans.complete  # in view: walk on by it first
    with pytest.raises(SchemaError):
        decide_now(NowRequest("Turn left.", (), ()))


def test_deterministic() -> None:
    cands = [cand(0, -30, 2.0), cand(1, 30, 2.0), cand(2, 0, 2.0, [("bed", 0, 3.0)])]
    req = NowRequest("Walk to the bed and stop.", ("bed",), tuple(cands))
    first = decide_now(req)
    assert all(decide_now(req) == first for _ in range(5))
    assert first.choice == 2
    # equal scores: the lower index wins
    assert ask("Go forward.", [cand(0, -5, 2.0), cand(1, 5, 2.0)]).choice == 0


def test_what_the_navigator_learnt_steers_the_choice() -> None:
    blocked = cand(0, 0, 2.5, desc="2.5 m ahead in the hallway; blocked: not this way")
    open_way = cand(1, 60, 1.5)
    assert ask("Walk down the hallway.", [blocked, open_way]).choice == 1
    # a blocked way loses even where it is the one that leads where the text says
    door = "a doorway into a hallway 1.4 m ahead; blocked: not this way"
    blocked_door = cand(0, 0, 2.5, room="bathroom", leads_to="hallway", desc=door)
    other = cand(1, 120, 1.5, room="bathroom")
    assert ask("Head out of the bathroom into the hallway.", [blocked_door, other]).choice == 1
    tried = cand(0, 0, 2.5, desc="2.5 m ahead; tried before and went back: not this way")
    assert ask("Walk down the hallway.", [tried, open_way]).choice == 1
    beyond = cand(0, -70, 1.5, desc="1.5 m left; beyond it: a white toilet 2.0 m ahead")
    assert ask("Stop in front of the toilet.", [cand(1, 0, 2.0), beyond]).choice == 1


def test_turns_that_read_as_turning_around() -> None:
    behind, right = cand(0, 180, 1.5), cand(1, 90, 1.5)
    for text in ("Turn right, turn right.", "Turn to face the opposite direction."):
        ans = ask(text, [right, behind])
        assert ans.choice == 1 and ans.complete


def test_a_turn_at_a_landmark_waits_for_the_landmark_then_turns() -> None:
    lamp_ahead = cand(0, 0, 2.5, objects=[("standing lamp", 0, 3.5)])
    left = cand(1, -90, 2.0)
    first = ask("Turn left at the standing lamp.", [lamp_ahead, left])
    assert first.choice == 0 and not first.complete  # walk to the lamp first
    at_lamp = cand(0, 0, 2.0, objects=[("standing lamp", 10, 1.0)])
    then = ask("Turn left at the standing lamp.", [at_lamp, left])
    assert then.choice == 1 and then.complete and then.distance_m == 0.0


def test_a_colour_clash_is_not_the_landmark() -> None:
    green = cand(0, 0, 2.0, objects=[("green painting", 0, 1.0)])
    ans = ask("Stop in front of the brown painting.", [green, cand(1, 90, 2.0)])
    assert not ans.complete and ans.distance_m == 5.0


def test_a_turn_made_since_the_sub_goal_began_is_not_made_again() -> None:
    text = "Turn right and stop at the washbasin."
    cands = [cand(0, 90, 2.0), cand(1, 0, 2.0)]
    began = "began sub-instruction 3: 'Turn right and stop at the washbasin.'"
    assert ask(text, cands, history=[began]).choice == 0
    made = [began, "step 5: turned 90° right and went 1.5 m towards 1.5 m right in the bathroom"]
    assert ask(text, cands, history=made).choice == 1  # turned already: walk on, not in a circle
    wrong = [began, "step 5: turned 90° left and went 1.5 m towards 1.5 m left in the bathroom"]
    assert ask(text, cands, history=wrong).choice == 0  # the turn is still to make


def test_chained_turns_are_made_one_after_the_other() -> None:
    text = "Turn right, then left into the bathroom."
    cands = [cand(0, 90, 2.0), cand(1, 0, 2.0), cand(2, -90, 2.0)]
    began = "began sub-instruction 2: 'Turn right, then left into the bathroom.'"
    assert ask(text, cands, history=[began]).choice == 0  # the first turn first
    right = [began, "step 5: turned 90° right and went 1.5 m towards 1.5 m right in the hallway"]
    assert ask(text, cands, history=right).choice == 2  # then the second, not on straight
    both = [*right, "step 6: turned 90° left and went 1.5 m towards 1.5 m left in the hallway"]
    assert ask(text, cands, history=both).choice == 1  # both made: walk on
    again = "Go right, and right again into the kitchen."
    assert ask(again, cands, history=[began, right[1]]).choice == 0  # the same side twice
    # "turn left, turn right at the lamp": the first at once, only the last waits for the lamp
    at_lamp = "Turn left, turn right at the lamp."
    assert ask(at_lamp, cands, ["lamp"], history=[began]).choice == 2
    lamp = [cand(0, 90, 2.0), cand(1, 0, 2.0, objects=[("white table lamp", 0, 1.0)]), cand(2, -90, 2.0)]
    left = [began, "step 5: turned 90° left and went 1.5 m towards 1.5 m left in the hallway"]
    ans = ask(at_lamp, lamp, ["lamp"], history=left)
    assert (ans.choice, ans.complete, ans.distance_m) == (0, True, 0.0)  # the right turn, at the lamp


def test_casual_leads_and_fillers_around_turns() -> None:
    for text in (
        "Once you're through the door, it's a right.",
        "At the fridge, right, and through to the dining room.",
        "Beside the lamp, take a left.",
    ):
        assert turns_at_landmark(text), text
    assert direction_of("Then it's a left.").bare  # a turn to make at once
    assert direction_of("Right, so head out of the bedroom.") is None  # "right, so": a filler
    assert room_goals("In you pop.", ["bathroom"])[0] == ["bathroom"]
    assert room_goals("Bedroom's on the right; go on in.", ["bedroom"])[0] == ["bedroom"]
    loo = [cand(0, 0, 2.0, objects=[("white toilet", 0, 1.0)], room="bathroom"), cand(1, 90, 2.0)]
    stop = ask("Stop next to the loo.", loo)
    assert (stop.choice, stop.complete, stop.distance_m) == (HERE, True, 0.0)  # the thing, not the room
    assert room_goals("Nip into the loo.", ["loo"])[0] == ["loo"]  # ... and here the room
    table = [cand(0, 0, 2.0, objects=[("brown dining table", 0, 1.0)]), cand(1, 90, 2.0)]
    for text in ("Pull up at the dining table.", "That's you done at the dining table."):
        assert ask(text, table).choice == HERE, text  # a stop, said as people say it


def test_a_turn_then_a_stop_is_not_a_turn_at_a_landmark() -> None:
    assert _DEFERRED_RE.search("take a right at the brown closet")
    assert _DEFERRED_RE.search("turn left just after the sofa")
    assert not _DEFERRED_RE.search("turn right and stop at the washbasin")


def test_objects_typical_of_the_room_to_enter_point_to_it() -> None:
    cands = [
        cand(0, 0, 2.0, [("green sofa", 0, 2.0)], room="living room"),
        cand(1, -60, 2.0, [("silver stove", -60, 5.0)], room="living room"),
    ]
    ans = ask("Enter the kitchen.", cands)
    assert ans.choice == 1  # WordNet: a stove is a kitchen appliance
    no_stove = [cands[0], cand(1, -60, 2.0, room="living room")]
    assert ask("Enter the kitchen.", no_stove).choice == 0  # the stove is what pointed there
    inside = [cand(0, 0, 2.0, room="kitchen"), cand(1, -60, 2.0, [("white stove", -60, 3.0)], room="kitchen")]
    assert ask("Walk through the kitchen.", inside).choice == 0  # in it: no hint needed, walk on


def test_a_room_to_be_in_that_the_agent_stands_in_is_done_where_it_stands() -> None:
    inside = [cand(0, 0, 2.0, room="kitchen"), cand(1, -60, 2.0, room="kitchen")]
    for text in (
        "Enter the kitchen.",
        "Then continue into the kitchen.",
        "Go to the kitchen.",
    ):
        ans = ask(text, inside)
        assert ans.choice == HERE and ans.complete and ans.distance_m == 0.0, text
    # a room to cross, not to reach: walking along it is what is asked; and a crossing out of one room
    # into it walks too (at a threshold the floor around the agent may already be the kitchen's)
    for text in (
        "Walk along the kitchen.",
        "Proceed through the kitchen into the dining room.",
        "Walk out of the hall into the kitchen.",
    ):
        assert ask(text, inside).choice == 0, text


def test_no_walking_back_into_a_room_the_route_left() -> None:
    cands = [cand(0, 90, 2.0, leads_to="bathroom"), cand(1, 60, 2.0)]
    assert ask("Turn right.", cands).choice == 0
    history = [
        "began sub-instruction 1: 'Leave the bathroom for the hallway.'",
        "step 1: went straight 2.0 m",
    ]
    ans = ask("Turn right.", cands, history=[*history, "began sub-instruction 2: 'Turn right.'"])
    assert ans.choice == 1
    back = [
        "began sub-instruction 1: 'Leave the bathroom.'",
        "began sub-instruction 2: 'Enter the bathroom.'",
    ]
    assert ask("Enter the bathroom.", cands, history=back).choice == 0  # the route goes back in


def test_what_the_agent_remembers_steers_the_choice() -> None:
    cands = [cand(0, 0, 2.0, desc="2.0 m ahead; been here before"), cand(1, 20, 2.0)]
    assert ask("Walk forward.", cands).choice == 1  # a loop back to where it stood loses
    remembered = "2.0 m behind left; towards the doorway into a bathroom seen before, 4.0 m"
    cands = [cand(0, 0, 2.0), cand(1, -150, 2.0, desc=remembered)]
    ans = ask("Go into the bathroom.", cands)
    assert ans.choice == 1
    assert ask("Go into the bathroom.", [cands[0], cand(1, -150, 2.0)]).choice == 0  # no memory: ahead
    # the way back through a room already walked, with a nearer room's note before the one asked for
    via = (
        "a doorway into a dining room 2.0 m left; towards the doorway into a hallway seen before, 3.0 m;"
        " towards the doorway into a kitchen seen before, through the dining room; been here before"
    )
    cands = [
        cand(0, 10, 2.0, desc="2.0 m ahead in the hallway"),
        cand(1, -90, 2.0, leads_to="dining room", desc=via),
    ]
    ans = ask("Go through the door into the kitchen.", cands)
    assert ans.choice == 1
    # the kitchen's note is what leads: with only the nearer room's note the way back is no better
    hallway_only = (
        "a doorway into a dining room 2.0 m left; towards the doorway into a hallway seen before, 3.0 m;"
        " been here before"
    )
    cands[1] = cand(1, -90, 2.0, leads_to="dining room", desc=hallway_only)
    assert ask("Go through the door into the kitchen.", cands).choice == 0


def test_a_landmark_walked_up_to_is_where_the_agent_stands() -> None:
    # the painting was 3.9 m ahead and the agent walked 3.0 m at it: it stands at the painting though
    # no candidate's view shows it now, so the turn is due
    walked = ["step 1: went straight 3.0 m towards 3.0 m ahead; a silver painting 3.9 m ahead"]
    cands = [cand(0, -90, 1.5), cand(1, 180, 2.0)]
    ans = ask("Turn left at the silver painting.", cands, history=walked)
    assert ans.choice == 0 and ans.complete and ans.distance_m == 0.0
    # walked the other way, the painting is still far: no turn yet
    aside = ["step 1: turned 90° right and went 3.0 m towards 3.0 m right; a silver painting 3.9 m ahead"]
    assert not ask("Turn left at the silver painting.", cands, history=aside).complete


def test_a_turn_at_a_landmark_reached_and_made_is_done() -> None:
    began = "began sub-instruction 2: 'Turn right at the grey painting.'"
    # the step that walked up to the painting turned right on the way: nothing is left to do
    walked = [
        began,
        "step 3: turned 90° right and went 1.8 m towards 1.8 m right; a grey painting 1.9 m right",
    ]
    cands = [cand(0, 0, 2.0), cand(1, 180, 2.0)]
    ans = ask("Turn right at the grey painting.", cands, history=walked)
    assert ans.choice == HERE and ans.complete
    # walked straight up to it: the turn is due, and a way straight back is no right turn
    straight = [began, "step 3: went straight 1.8 m towards 1.8 m ahead; a grey painting 1.9 m ahead"]
    ans = ask("Turn right at the grey painting.", [cand(0, 180, 2.0), cand(1, 20, 2.0)], history=straight)
    assert ans.choice == 1 and not ans.complete  # no way right yet: on, not back
    # a step later (the painting out of sight), the right turn is still due, at full weight
    later = [*straight, "step 4: went straight 2.0 m towards 2.0 m ahead"]
    ans = ask("Turn right at the grey painting.", [cand(0, 0, 3.0), cand(1, 80, 1.5)], history=later)
    assert ans.choice == 1 and ans.complete


def test_a_way_walked_or_abandoned_more_often_loses_more() -> None:
    twice = cand(0, 0, 2.0, desc="2.0 m ahead; been here before")
    thrice = cand(1, 20, 2.0, desc="2.0 m slightly right; been here before (3 times)")
    assert ask("Walk forward.", [thrice, twice]).choice == 1
    once = cand(0, 90, 2.0, desc="2.0 m right; tried before and went back: not this way")
    again = cand(1, 90, 2.0, desc="2.0 m right; tried before and went back: not this way (3 times)")
    left = cand(2, -90, 2.0)
    assert ask("Turn right.", [once, left]).choice == 0  # the asked turn outweighs one abandonment
    assert ask("Turn right.", [again, left]).choice == 1  # not three


def test_after_walking_is_the_law_of_cosines() -> None:
    assert after_walking(3.9, 0.0, 0.0, 3.0) == pytest.approx(0.9)
    assert after_walking(4.0, R(90), 0.0, 3.0) == pytest.approx(5.0)
    assert described_bearings("2.0 m ahead; a grey bed 4.5 m behind left; towards x seen before") == [
        ("grey bed", 4.5, pytest.approx(R(-150)))
    ]


def test_a_landmark_on_a_side_is_passed_not_turned_at() -> None:
    # "with the floor lamp on your left" names where the lamp is: at the lamp, walking on does it
    lamp = cand(0, 0, 2.0, objects=[("floor lamp", R(-60), 1.2)])
    ans = ask("Proceed with the floor lamp on your left.", [lamp, cand(1, -90, 2.0)])
    assert ans.choice == 0 and ans.complete
    # "turn left at the floor lamp" is a turn there
    ans = ask("Turn left at the floor lamp.", [lamp, cand(1, -90, 2.0)])
    assert ans.choice == 1 and ans.complete


def test_a_stop_whose_landmark_is_within_reach_stays_where_the_agent_stands() -> None:
    at_sofa = [cand(0, 0, 2.0, [("red sofa", 20, 1.2)], room="living room"), cand(1, 90, 1.5)]
    ans = ask("Stop next to the red sofa.", at_sofa, ["red sofa"])
    assert (ans.choice, ans.complete, ans.distance_m) == (HERE, True, 0.0)
    # farther than AT_RADIUS: it walks there
    far = [cand(0, 0, 2.0, [("red sofa", 0, 3.5)], room="living room"), cand(1, 90, 1.5)]
    assert ask("Stop next to the red sofa.", far, ["red sofa"]).choice == 0
    # not a stop: "walk past the sofa" at the sofa walks on
    assert ask("Walk past the red sofa.", at_sofa, ["red sofa"]).choice != HERE
    # a walk that ended at the sofa (out of every view now) counts as standing at it
    came = ("step 3: went straight 2.0 m towards 2.0 m ahead; a red sofa 2.8 m ahead",)
    ans = ask("Stop next to the red sofa.", [cand(0, 90, 1.5), cand(1, -90, 1.5)], ["red sofa"], came)
    assert ans.choice == HERE


def test_a_room_to_pass_through_is_not_the_room_to_reach() -> None:
    text = "Go through the living room into the kitchen."
    assert destinations(text, ["living room", "kitchen"]) == ["kitchen"]
    assert destinations("Walk down the hallway.", ["hallway"]) == ["hallway"]  # no arrival: all count
    # in the living room, walking on in it: on the way, not there
    crossing = [cand(0, 0, 2.0, room="living room"), cand(1, 120, 1.5, room="living room")]
    ans = ask(text, crossing, ["living room", "kitchen"])
    assert ans.choice == 0 and not ans.complete
    # the doorway into the kitchen reached: there
    door = [
        *crossing,
        cand(2, 45, 2.0, room="living room", leads_to="kitchen", desc="a doorway into a kitchen 2.1 m"),
    ]
    ans = ask(text, door, ["living room", "kitchen"])
    assert ans.choice == 2 and ans.complete


def test_a_turn_when_reaching_a_landmark_is_a_turn_there_not_a_stop() -> None:
    at_bed = [cand(0, 0, 2.0, [("green bed", 10, 1.2)], room="bedroom"), cand(1, -90, 1.8, room="bedroom")]
    ans = ask("And turn left when you reach the green bed.", at_bed, ["green bed"])
    assert ans.choice == 1 and ans.complete  # the left turn, at the bed
    assert ask("Stop when you reach the green bed.", at_bed, ["green bed"]).choice == HERE


def test_a_side_named_for_something_passed_is_no_turn() -> None:
    from tsnav.services.planner.backends.rules_now import direction_of

    for text in ("Go past the doors on your left.", "Walk down the hall keeping the table on your right."):
        d = direction_of(text)
        assert d is not None and d.word == "straight", text
    assert direction_of("Turn left past the doors on your right.").word == "left"  # the turn still wins
    assert direction_of("Take the second door on the left.").side  # a goal on that side


def test_possessive_and_frame_nouns_leave_the_landmark() -> None:
    from tsnav.services.planner.backends.rules_forward import landmarks

    assert landmarks("Go to the bed's foot and wait there.") == ("bed",)
    assert landmarks("Stop at the big red painting on the far wall.") == ("big red painting",)
    assert landmarks("Walk along the wall.") == ("wall",)  # nothing else to place it by


def test_a_landmark_passed_on_the_way_into_a_room_leaves_the_room_as_the_goal() -> None:
    into = cand(0, 0, 2.0, [("bed", -40, 1.5)], room="bedroom", leads_to="bathroom")
    other = cand(1, 90, 2.0, room="bedroom")
    ans = ask("Walk past the bed into the bathroom.", [into, other])
    assert ans.choice == 0 and ans.complete  # through the doorway: done, the bed was only on the way
    stay = ask("Walk past the bed into the bathroom.", [cand(0, 0, 2.0, [("bed", 0, 2.0)], room="bedroom")])
    assert not stay.complete  # the bed alone does not finish it


def test_a_room_walked_past_is_not_the_way() -> None:
    office = cand(0, 0, 2.0, room="hallway", leads_to="office")
    hall = cand(1, 20, 2.0, room="hallway")
    assert ask("Walk to the end of the hall, past the office.", [office, hall]).choice == 1
    assert ask("Walk to the end of the hall into the office.", [office, hall]).choice == 0


def test_a_distance_to_walk_is_walked_before_the_sub_goal_ends() -> None:
    text = "Walk about six metres down the corridor."
    began = f"began sub-instruction 2: '{text}'"
    ahead = [cand(0, 0, 2.0), cand(1, 90, 2.0)]
    first = ask(text, ahead, history=[began])
    assert first.choice == 0 and not first.complete and first.distance_m == pytest.approx(4.0)
    walked = [began, *(f"step {i}: went straight 2.0 m towards 2.0 m ahead in the hallway" for i in (3, 4))]
    assert ask(text, ahead, history=walked).complete  # 4 m walked and a 2 m step: six
    done = [*walked, "step 5: went straight 2.0 m towards 2.0 m ahead in the hallway"]
    here = ask(text, ahead, history=done)
    assert here.choice == HERE and here.complete


def test_to_the_end_of_the_hall_goes_on_until_no_way_leads_on() -> None:
    text = "Walk to the end of the hall."
    began = f"began sub-instruction 1: '{text}'"
    walked = [began, "step 2: went straight 2.0 m towards 2.0 m ahead in the hallway"]
    on = ask(text, [cand(0, 0, 2.0), cand(1, 120, 2.0)], history=walked)
    assert on.choice == 0 and not on.complete  # the hall goes on
    end = ask(text, [cand(0, 100, 2.0), cand(1, 180, 2.0, leads_to="bedroom")], history=walked)
    assert end.choice == HERE and end.complete  # nothing ahead: its end
    assert ask(text, [cand(0, 100, 2.0)], history=[began]).choice != HERE  # not before a step


def test_the_other_bedroom_is_reached_through_a_doorway_not_by_standing_in_one() -> None:
    text = "Then head through the doorway into the other bedroom."
    inside = [cand(0, 0, 2.0, room="bedroom"), cand(1, -90, 2.0, room="bedroom", leads_to="hallway")]
    ans = ask(text, inside, ["doorway", "other bedroom"])
    assert ans.choice != HERE and not ans.complete
    assert ask("Then head into the bedroom.", inside).choice == HERE  # any bedroom will do
    # through a doorway into a bedroom since the sub-instruction began: this one is the other
    history = (
        f"began sub-instruction 5: '{text}'",
        "step 9: turned 90° left and went 2.0 m towards a doorway into a bedroom 1.8 m ahead",
    )
    assert ask(text, inside, ["doorway", "other bedroom"], history).choice == HERE


def test_the_second_door_on_the_left_counts_doorways_in_view_and_walked_by() -> None:
    near = cand(0, -90, 1.5, room="hallway", leads_to="bedroom", desc="a doorway into a bedroom 1.0 m")
    far = cand(1, -50, 3.0, room="hallway", leads_to="bathroom", desc="a doorway into a bathroom 3.0 m")
    ahead = cand(2, 0, 2.0, room="hallway")
    text = "And take the second door on the left."
    began_line = f"began sub-instruction 2: '{text}'"
    assert ask(text, [near, far, ahead], ["second door"], [began_line]).choice == 1
    walked_by = [
        began_line,
        "step 4: went straight 2.0 m towards 2.0 m",
        "passed at step 4: a doorway on the left into an office",
    ]
    ans = ask(text, [near, far, ahead], ["second door"], walked_by)
    assert ans.choice == 0 and ans.complete
    # only the first in view: walk on rather than take it
    assert ask(text, [near, ahead], ["second door"], [began_line]).choice == 1
    # the last one: the farthest in view; a count to walk by is done once walked by
    assert ask("Turn into the last door on your left.", [near, far, ahead], ["last door"]).choice == 1
    passing = "Stop once you have passed the second door on your left."
    two = [
        *walked_by,
        "step 5: went straight 2.0 m towards 2.0 m",
        "passed at step 5: a doorway on the left into a bedroom",
    ]
    assert ask(passing, [near, ahead], ["second door"], [began_line]).choice == 1
    assert ask(passing, [near, ahead], ["second door"], two).choice == HERE


def test_a_description_asks_no_move() -> None:
    cands = [cand(0, 0, 2.0, objects=[("beige television stand", 0, 2.5)]), cand(1, 90, 2.0)]
    for text in ("The beige television stand will be in front of you.", "There is a sofa on your left."):
        ans = ask(text, cands)
        assert ans.choice == HERE and ans.complete, text
    assert ask("Walk to the television stand in front of you.", cands).choice == 0  # a move is asked


def test_casual_phrasing_of_turns_rooms_and_stops() -> None:
    assert direction_of("Hook a left.").word == "left"
    text = "The bathroom is on your right; go in."
    assert room_goals(text, ["bathroom"])[0] == ["bathroom"]  # "go in": the room named is to enter
    assert room_goals("Wander down the corridor till you hit the bathroom.", ["corridor", "bathroom"])[0] == [
        "corridor",
        "bathroom",
    ]
    sofa = [cand(0, 0, 2.0, objects=[("grey sofa", 0, 1.2)]), cand(1, 90, 2.0)]
    assert ask("Park yourself by the sofa.", sofa).choice == HERE


def test_a_goal_between_two_things_is_the_point_halfway() -> None:
    seen = [("brown bed", -45, 3.0), ("grey wardrobe", 45, 3.0)]
    cands = [cand(0, -45, 2.5, objects=seen), cand(1, 0, 2.0, objects=seen), cand(2, 45, 2.5, objects=seen)]
    ans = ask("Stop between the bed and the wardrobe.", cands)
    # the point halfway between them (3.0 m off at 45 degrees either side), not either thing
    assert ans.choice == 1 and ans.complete
    assert ans.distance_m == pytest.approx(3.0 * math.cos(R(45)) - 2.0, abs=0.05)
    near = [("brown bed", -90, 0.8), ("grey wardrobe", 90, 0.8)]
    assert ask("Stop between the bed and the wardrobe.", [cand(0, 0, 2.0, objects=near)]).choice == HERE


def test_the_landmark_first_then_the_turn_is_a_turn_there_not_a_stop() -> None:
    at_sofa = [cand(0, 0, 2.0, objects=[("grey sofa", 10, 0.9)]), cand(1, -90, 2.0)]
    for text in (
        "When you reach the sofa, turn left.",
        "At the sofa, hang a left.",
        "Once you get to the sofa, go left.",
    ):
        ans = ask(text, at_sofa, ["sofa"])
        assert ans.choice == 1 and ans.complete, text
    assert ask("Walk until you reach the sofa.", at_sofa, ["sofa"]).choice == HERE


def test_leave_one_room_for_another_enters_the_other() -> None:
    assert room_goals("Leave the bedroom for the hall.", ["bedroom", "hall"]) == (["hall"], ["bedroom"], [])


def test_it_after_a_room_named_is_that_room() -> None:
    text = "The kitchen is straight ahead; walk into it."
    assert room_goals(text, ["kitchen"])[0] == ["kitchen"]
    assert room_goals("Bedroom first: leave it through the door ahead.", ["bedroom", "door"])[1] == [
        "bedroom"
    ]
    here = [cand(0, 0, 2.0, objects=[("white bathtub", 0, 3.0)]), cand(1, 90, 2.0)]
    assert ask("Your goal is the bathtub in the bathroom.", here).choice == 0  # the task, not a description


def test_the_other_bedroom_entered_by_the_step_that_ended_the_sub_goal_before() -> None:
    # "And turn left." went through the bedroom door; "into the other bedroom" is then already done
    text = "Go through the door into the other bedroom."
    inside = [cand(0, 0, 2.0, room="bedroom"), cand(1, 170, 2.0, room="bedroom", leads_to="hallway")]
    history = (
        "began sub-instruction 7: 'And turn left.'",
        "step 8: turned 75° left and went 1.5 m towards a doorway into a bedroom 0.9 m left; a red bed 2.4 m left",
        f"began sub-instruction 8: '{text}'",
    )
    assert ask(text, inside, ["door", "other bedroom"], history).choice == HERE
    walked_in_hall = (history[0], "step 8: turned 75° left and went 1.5 m towards 1.5 m left", history[2])
    assert ask(text, inside, ["door", "other bedroom"], walked_in_hall).choice != HERE


def test_a_scene_sentence_after_the_stop_asks_no_turn_and_names_no_goal() -> None:
    text = "And stop on the orange carpet. The red bed is on your right. The wardrobe is ahead of you."
    assert direction_of(text) is None
    assert direction_of("The bathroom is on your right. Go in.") is not None  # the first sentence leads
    near_rug = [
        cand(0, 180, 2.0, [("orange rug", 170, 1.4), ("red bed", 150, 2.0)], room="bedroom"),
        cand(1, 90, 3.0, [("black wardrobe", 80, 4.5)], room="bedroom"),
    ]
    ans = ask(text, near_rug, ["orange carpet", "red bed", "wardrobe"])
    assert ans.choice == HERE and ans.complete  # on the carpet: the wardrobe only places it


def test_colour_families_match_navy_to_blue_but_not_teal_to_orange() -> None:
    cands = [
        cand(0, 0, 2.0, [("teal rug", 0, 3.0)], room="bedroom"),
        cand(1, -90, 2.0, [("orange rug", -90, 3.0)], room="bedroom"),
    ]
    assert ask("Walk to the orange carpet.", cands, ["orange carpet"]).choice == 1
    chairs = [
        cand(0, 0, 2.0, [("red armchair", 0, 3.0)]),
        cand(1, 90, 2.0, [("navy armchair", 90, 3.0)]),
    ]
    assert ask("Walk to the blue armchair.", chairs, ["blue armchair"]).choice == 1


def test_once_through_the_door_the_turn_waits_for_the_doorway() -> None:
    # "once through the door, turn left": the doorway first; after a step through one, the turn ends it
    ways = [
        cand(0, 0, 2.0, leads_to="bedroom", desc="a doorway into a bedroom 1.5 m ahead"),
        cand(1, -90, 2.0),
        cand(2, 90, 2.0),
    ]
    text = "Once through the door, turn left."
    before = ask(text, ways, history=[f"{BEGAN} 2: '{text}'"])
    assert (before.choice, before.complete) == (0, False)
    through = "step 5: went straight 2.0 m towards a doorway into a hallway 0.9 m ahead"
    for history in ([f"{BEGAN} 2: '{text}'", through], [through, f"{BEGAN} 2: '{text}'"]):
        after = ask(text, ways, history=history)
        assert (after.choice, after.complete) == (1, True)


def test_a_doorway_just_walked_by_is_worth_turning_back_for() -> None:
    # the doorway into the bedroom is a step back by the way walked: as good as one in view, and going
    # back for it is no "straight back"; a way into a room nobody asked for loses to it
    def ways(metres: float) -> list[Candidate]:
        back = cand(
            0,
            180,
            1.5,
            desc=f"1.5 m behind in the hallway; towards the doorway into a bedroom seen before, {metres} m;"
            " been here before (2 times)",
        )
        return [
            back,
            cand(1, 130, 2.0, leads_to="living room", desc="a doorway into a living room 0.9 m right"),
        ]

    assert ask("Go through the door into the bedroom.", ways(1.9)).choice == 0
    # farther back, it is a doorway of the route before, which the agent may have left on purpose
    assert ask("Go through the door into the bedroom.", ways(2.9)).choice == 1


def test_where_to_stop_unseen_is_looked_for_in_the_room_the_route_came_to() -> None:
    out = cand(0, -100, 3.0, room="bedroom", leads_to="hallway", desc="a doorway into a hallway 0.8 m left")
    stay = cand(1, 120, 1.5, room="bedroom", desc="1.5 m right in the bedroom")
    text = "And stop in front of the green floor lamp. The green bed is on your right."
    ans = ask(text, [out, stay], ["green floor lamp", "green bed"])
    assert ans.choice == 1 and not ans.complete
    # the route's last room is another one: the way there may be the doorway
    begun = [f"{BEGAN} 1: 'Go into the hallway.'"]
    assert ask(text, [out, stay], ["green floor lamp", "green bed"], begun).choice == 0
    # and a doorway that shows the landmark is the way to it
    lamp = cand(
        0,
        -100,
        3.0,
        room="bedroom",
        leads_to="hallway",
        objects=[("green floor lamp", -100, 4.5)],
        desc="a doorway into a hallway 0.8 m left",
    )
    assert ask(text, [lamp, stay], ["green floor lamp", "green bed"]).choice == 0


def test_a_way_found_blocked_is_neither_the_turn_nor_nearer_the_stop() -> None:
    blocked = "1.8 m slightly right; blocked: not this way"
    ways = [cand(0, 20, 1.8, objects=[("blue bench", 60, 1.2)], desc=blocked), cand(1, -40, 1.5)]
    ans = ask("And proceed with the blue bench on your right.", ways, ["blue bench"])
    assert ans.choice == 1
    # a chair in the way to the plant 2.5 m off: the agent stands as near as it can get
    ways = [cand(0, 20, 1.5, objects=[("teal potted plant", 25, 2.5)], desc=blocked), cand(1, 150, 1.8)]
    text = "Continue towards the plant and come to a stop directly in front of it."
    ans = ask(text, ways, ["plant"])
    assert ans.choice == HERE and ans.complete
    ways[0] = cand(0, 20, 1.5, objects=[("teal potted plant", 25, 2.5)], desc="1.5 m slightly right")
    assert ask(text, ways, ["plant"]).choice == 0


def test_right_that_stresses_a_place_is_no_turn() -> None:
    for text in (
        "Stop right in front of the TV stand.",
        "The wardrobe's where you stop, right next to it.",
        "Stop when the sideboard is right in front of you.",
        "Go through the door right away.",
    ):
        assert direction_of(text) is None, text
        assert not turns_at_landmark(text), text
    assert without_emphasis("Stop right beside the shoe rack.") == "stop beside the shoe rack."
    assert direction_of("Turn right at the lamp.").word == "right" and turns_at_landmark(
        "Turn right at the lamp."
    )
    assert direction_of("Go right by the sofa.").word == "right"  # a turn there, with its verb
    # a stop "right by" the thing is made where the thing is, not after a turn
    sofa = [cand(0, 0, 2.0, objects=[("grey sofa", 0, 1.0)]), cand(1, 90, 2.0)]
    assert ask("Stop right by the sofa.", sofa, ["sofa"]).choice == HERE


def test_the_landmark_named_as_the_place_of_the_turn() -> None:
    for text in (
        "The shoe rack is where you go left, through the door into the other bedroom.",
        "The mirror's where you go left.",
        "The brown painting is your cue to go right.",
    ):
        assert turns_at_landmark(text), text
    assert not turns_at_landmark("The bedroom is where you stop.")
    assert turns_at_landmark("By the beige side table go right.")  # the place first, with no comma
    assert turns_at_landmark("At the piano turn left.") and not turns_at_landmark(
        "At the end go into the kitchen."
    )


def test_turning_round_is_turning_around_and_from_a_room_is_leaving_it() -> None:
    for text in ("Spin round.", "Turn round and get out of the bedroom.", "Flip around."):
        assert direction_of(text).word == "around", text
    assert direction_of("Go round the bed to the door.") is None  # a way past the bed, not a turn
    text = "From the dining area, head out into the living room and then off down the hallway."
    assert room_goals(text, ["dining area", "living room", "hallway"]) == (
        ["living room", "hallway"],
        ["dining area"],
        [],
    )


def test_a_room_not_to_enter_is_no_goal_and_of_several_arrivals_the_last_is() -> None:
    text = "Don't go into the bedroom, keep going to the bathroom."
    assert room_goals(text, ["bedroom", "bathroom"]) == (["bathroom"], [], ["bedroom"])
    text = "Walk past the kitchen without going into it and enter the hall."
    assert room_goals(text, ["kitchen", "hall"])[0] == ["hall"]
    assert room_goals("Head for the kitchen.", ["kitchen"])[0] == ["kitchen"]
    text = "Into the living room, then through the door to the dining area."
    assert destinations(text, ["living room", "dining area"]) == ["dining area"]
    assert destinations("Walk down the hallway.", ["hallway"]) == ["hallway"]


def test_turns_said_with_an_ordinal_or_a_degree_are_turns_not_sides() -> None:
    for text, word in (
        ("Take the next left.", "left"),
        ("Take your first right into the hall.", "right"),
        ("Veer off to the left.", "left"),
    ):
        found = direction_of(text)
        assert (found.word, found.side) == (word, False), text
    assert direction_of("Walk towards the window on the left.").side  # where a thing is, not a turn
    # a slight turn said with "to the": a lean that way, as the corridor bends, not a turn to make
    assert direction_of("Turn slightly to the left.").side


def test_standing_in_the_first_of_two_rooms_to_enter_is_not_arriving() -> None:
    text = "Into the living room, then through the door to the dining area."
    cands = [
        cand(
            0, 0, 2.0, room="living room", leads_to="dining room", desc="a doorway into a dining room 2.0 m"
        ),
        cand(1, 180, 2.0, room="living room"),
    ]
    ans = ask(text, cands, ["living room", "door", "dining area"])
    assert ans.choice == 0
    assert ask("Go into the living room.", cands, ["living room"]).choice == HERE


def test_go_ahead_and_is_a_filler_not_a_way() -> None:
    assert direction_of("Go ahead and stop at the sink.") is None
    assert direction_of("Go ahead into the kitchen.").word == "straight"


def test_a_thing_beside_the_way_until_a_room_leaves_the_room_as_the_goal() -> None:
    text = "Proceed with the black sideboard on your right until you arrive in the living room."
    assert room_after(text, "living room", "black sideboard")
    assert not room_after("Stop by the fridge in the kitchen.", "kitchen", "fridge")
    cands = [
        cand(
            0,
            0,
            2.0,
            objects=[("black sideboard", 60, 1.2)],
            room="dining room",
            leads_to="living room",
            desc="a doorway into a living room 2.0 m",
        ),
        cand(1, 180, 2.0, room="dining room"),
    ]
    assert ask(text, cands, ["black sideboard", "living room"]).choice == 0


def test_all_the_way_round_and_a_landmark_before_a_colon() -> None:
    assert direction_of("Turn all the way round.").word == "around"
    assert direction_of("Turn right round and then go right.").word == "around"  # British: turn round
    assert direction_of("Turn right and go round the bed.").word == "right"
    assert turns_at_landmark("The brown painting: go left there.")
    assert not turns_at_landmark("The bathroom: go in.")


def test_around_a_thing_is_a_way_round_it_and_head_there_enters_the_room_named() -> None:
    assert direction_of("Walk around the bed.") is None
    assert direction_of("Go around the navy bed to the door.") is None
    assert direction_of("Spin around and leave.").word == "around"
    text = "The bathroom is down the hall on your right; head there."
    assert "bathroom" in room_goals(text, ["bathroom", "hall"])[0]
    assert room_goals("The hallway's in front of you, so go down it.", ["hallway"])[0] == ["hallway"]


def test_a_lead_after_and_with_a_comma_defers_the_turn() -> None:
    assert turns_at_landmark("And, when you're basically at it, swing left into the kitchen.")


def test_a_way_past_a_landmark_within_reach_is_no_turn_to_make() -> None:
    # "keeping it on your left", the couch beside the agent and no way straight on: the pass is done,
    # not a "straight" turn due at the couch that walks off to the side
    text = "Continue past the couch, keeping it on your left."
    cands = [cand(0, 80, 2.2, objects=[("couch", -60, 1.0)]), cand(1, -100, 2.0)]
    ans = ask(text, cands)
    # a "straight" turn due at the couch would be no way straight on: (0, False, 5.0)
    assert (ans.choice, ans.complete, ans.distance_m) == (0, True, 0.0)


def test_a_turn_that_opens_a_sub_instruction_is_made_before_its_landmark() -> None:
    assert turns_first("Turn left, then walk past the grey hall table.")
    assert turns_first("Make a right turn, pass the lamp on your left.")
    assert not turns_first("Turn right at the lamp, then stop.")  # the turn is at the lamp
    assert not turns_first("Turn left, turn right at the picture.")  # a chain of turns
    assert not turns_first("Walk past the lamp, then turn left.")
    # the hall table beside the agent ends the sub-instruction; it is not where the left turn is due
    at_table = [cand(0, 0, 2.0, objects=[("hall table", 20, 1.0)]), cand(1, -90, 2.0)]
    ans = ask("Turn left, then walk past the hall table.", at_table)
    assert (ans.choice, ans.complete) == (0, True)  # not the left way a turn due at the table takes
    turn = ask("Turn left at the hall table.", at_table)
    assert (turn.choice, turn.complete, turn.distance_m) == (1, True, 0.0)


def test_a_stop_the_next_sub_instruction_asks_within_reach_ends_this_one_where_it_stands() -> None:
    passing = "Go past the TV cabinet, keeping it on your right."
    bed = [
        cand(0, 30, 2.0, objects=[("navy bed", 10, 1.2)], room="bedroom"),
        cand(1, -60, 1.5, room="bedroom"),
    ]
    ans = ask(passing, bed, then="Stop in front of the navy bed.")
    assert (ans.choice, ans.complete, ans.distance_m) == (HERE, True, 0.0)
    assert ask(passing, bed).choice == 0  # nothing said of a stop: the walk is made
    far = [
        cand(0, 30, 2.0, objects=[("navy bed", 10, 4.0)], room="bedroom"),
        cand(1, -60, 1.5, room="bedroom"),
    ]
    assert ask(passing, far, then="Stop in front of the navy bed.").choice == 0
    # a stop in another room is not where the agent stands, whatever looks alike
    assert ask(passing, bed, then="Go into the bathroom and stop at the navy bed.").choice != HERE


def test_a_bare_turn_goes_with_the_next_sub_instruction_that_names_something() -> None:
    cands = [cand(0, 0, 2.0), cand(1, 90, 2.0)]
    into = "Go through the doorway into the bedroom."
    handed = ask("Turn right.", cands, then=into)
    assert handed.choice == HERE and handed.complete  # no step of its own
    assert ask("Turn right.", cands, then="Turn left.").choice == 1  # the next names nothing: turn now
    assert ask("Turn right.", cands).choice == 1
    assert ask("Head straight ahead.", cands, then=into).choice == HERE  # a way on goes with it too
    assert ask("Walk ahead about three metres.", cands, then=into).choice == 0  # a walk of its own
    history = [f"{BEGAN} 1: 'Turn right.'", f"stayed at step 1: {handed.thought}", f"{BEGAN} 2: '{into}'"]
    carried = ask(into, cands, history=history)
    assert carried.choice == 1 and not carried.complete  # the turn handed on, on the way to the doorway
    assert ask(into, cands).choice == 0  # no turn handed on: straight on


def test_what_the_next_sub_instruction_names_leads_when_nothing_answers_this_one() -> None:
    cands = [
        cand(0, 0, 3.0, room="living room"),
        cand(1, 70, 1.5, objects=[("green painting", 70, 4.0)], room="living room"),
    ]
    text = "Go through the door into the bathroom."
    assert ask(text, cands).choice == 0  # the longest free way
    ans = ask(text, cands, then="Stop at the green painting.")
    assert ans.choice == 1 and not ans.complete


def test_an_opening_turn_with_no_way_that_way_keeps_the_line_a_step_as_a_lone_turn_does() -> None:
    text = "Make a left turn, then enter the bedroom through the doorway."
    cands = [cand(0, 10, 2.0), cand(1, 120, 2.5), cand(2, 170, 3.0)]
    began = f"{BEGAN} 2: '{text}'"
    first = ask(text, cands, history=[began])
    assert first.choice == 0 and not first.complete and "keeps the line" in first.thought
    walked = [began, "step 4: turned 10° right and went 2.0 m towards 2.0 m ahead in the hallway"]
    assert "keeps the line" not in ask(text, cands, history=walked).thought  # then the rest leads
    # the bedroom's doorway in view leads at once, whichever way it is
    door = [
        cand(0, 10, 2.0),
        cand(1, 120, 2.5, leads_to="bedroom", desc="a doorway into a bedroom 2.0 m right"),
    ]
    assert ask(text, door, history=[began]).choice == 1

"""tsnav.llm.wire: the planner's and judge's requests read from protocol maps (candidates, look forward,
look now, look backward with its replay cut to the most recent steps), what a malformed or unacceptable
map raises and that its message says what is wrong and where, and stage answers written back as maps."""

from __future__ import annotations

import math
from contextlib import contextmanager

import numpy as np
import pytest

from tsnav.kernel import protocol
from tsnav.kernel.protocol import BAD_REQUEST, MALFORMED, ProtocolError
from tsnav.llm.schemas import BackwardAnswer, ForwardAnswer, NowAnswer, SubGoal
from tsnav.llm.stages import Candidate, SeenObject
from tsnav.llm.wire import (
    answer_map,
    backward_request,
    candidate_from,
    forward_request,
    now_request,
)


def cand(**fields) -> dict:
    return {"heading": 0.3, "distance": 1.5, **fields}


def step(k: int, **fields) -> dict:
    return {"seen": f"view {k}", "room": "hallway", "distance_m": 1.0, "turn_deg": 30.0, **fields}


@contextmanager
def refused(code: str, *needles: str):
    """Expects ProtocolError(code) whose message contains every needle."""
    with pytest.raises(ProtocolError) as info:
        yield
    assert info.value.code == code, info.value
    for n in needles:
        assert n in info.value.message, (n, info.value.message)


# ------------------------------------------------------------------------------------------ candidates
def test_a_candidate_map_becomes_a_candidate_with_its_objects():
    view = np.zeros((4, 4, 3), np.uint8)
    c = candidate_from(
        cand(
            index=3,
            heading_word="slightly right",
            description="a doorway into a kitchen 1.5 m slightly right",
            objects=[{"name": "white sofa", "heading": -0.5, "distance": 2}],
            room="hallway",
            leads_to="kitchen",
            view=view,
        ),
        0,
    )
    assert c == Candidate(
        index=3,
        heading=0.3,
        heading_word="slightly right",
        distance=1.5,
        description="a doorway into a kitchen 1.5 m slightly right",
        objects=(SeenObject("white sofa", -0.5, 2.0),),
        room="hallway",
        leads_to="kitchen",
    )
    assert c.image is view
    assert isinstance(c.objects[0].distance, float)  # an integer distance is read as metres


def test_a_candidate_without_an_index_takes_its_position_and_optional_fields_their_defaults():
    c = candidate_from(cand(), 4)
    assert (c.index, c.heading_word, c.description, c.objects) == (4, "", "", ())
    assert c.room is None and c.leads_to is None and c.image is None


@pytest.mark.parametrize(
    ("msg", "needles"),
    [
        ("north", ["candidates[2] must be a map"]),
        ({"distance": 1.0}, ["missing field 'heading'"]),
        (cand(heading="left"), ["'heading'", "must be float", "not str"]),
        (cand(heading=True), ["'heading'", "not bool"]),
        (cand(heading=math.nan), ["'heading'", "nan", "finite"]),
        (cand(heading=5 * math.pi), ["'heading'", "-12.5664 to 12.5664"]),
        (cand(distance=-0.1), ["'distance'", "0 to 100"]),
        (cand(distance=math.inf), ["'distance'", "inf"]),
        (cand(index=10_001), ["'index'", "0 to 10000"]),
        (cand(index=-1), ["'index'", "0 to 10000"]),
        (cand(index=1.0), ["'index'", "must be int"]),
        (cand(description=7), ["'description'", "must be str"]),
        (cand(objects={"name": "sofa"}), ["'objects'", "must be list"]),
        (cand(objects=[{"name": "sofa", "heading": 0, "distance": 1}, "lamp"]), ["candidates[2].objects[1]"]),
        (cand(objects=[{"heading": 0, "distance": 1}]), ["missing field 'name'"]),
        (cand(objects=[{"name": "sofa", "heading": 0, "distance": 1e308}]), ["'distance'", "0 to 100"]),
        (cand(view=np.zeros((4, 4, 3), np.float32)), ["candidates[2].view", "uint8 (H, W, 3)"]),
        (cand(view=np.zeros((4, 4), np.uint8)), ["candidates[2].view"]),
        (cand(view=[[0, 0, 0]]), ["candidates[2].view"]),
    ],
)
def test_a_bad_candidate_is_malformed_and_the_message_names_what_and_where(msg, needles):
    with refused(MALFORMED, *needles):
        candidate_from(msg, 2)


def test_a_view_with_four_channels_is_malformed():
    with refused(MALFORMED, "candidates[0].view"):
        candidate_from(cand(view=np.zeros((4, 4, 4), np.uint8)), 0)


def test_a_view_sent_as_jpeg_reaches_the_stage_as_an_image():
    view = np.zeros((32, 32, 3), np.uint8)
    view[:, 16:] = 200
    got = candidate_from(cand(view_jpeg=protocol.jpeg_views(view[None], 90)[0]), 0).image
    assert got.shape == (32, 32, 3) and abs(int(got[0, 30, 0]) - 200) < 8 and got[0, 2, 0] < 8
    with refused(MALFORMED, "JPEG"):
        candidate_from(cand(view_jpeg=b"not a picture"), 0)


def test_candidate_indices_must_be_distinct_including_the_ones_taken_from_positions():
    req = forward_request({"instruction": "go", "candidates": [cand(index=7), cand()]}, 10)
    assert [c.index for c in req.initial_candidates] == [7, 1]
    with refused(MALFORMED, "candidate indices repeat"):
        forward_request({"instruction": "go", "candidates": [cand(index=1), cand()]}, 10)


# ------------------------------------------------------------------------------------------ look forward
def test_a_forward_request_carries_the_instruction_and_its_initial_candidates():
    req = forward_request({"instruction": "Walk past the sofa and stop.", "candidates": [cand()]}, 6)
    assert req.instruction == "Walk past the sofa and stop."
    assert [c.index for c in req.initial_candidates] == [0]
    assert forward_request({"instruction": "Stop."}, 5).initial_candidates == ()


def test_an_empty_or_overlong_instruction_is_a_bad_request_that_says_so():
    for empty in ("", "   \n\t"):
        with refused(BAD_REQUEST, "the instruction is empty"):
            forward_request({"instruction": empty}, 5)
    assert forward_request({"instruction": "one two three four five"}, 5).instruction
    with refused(BAD_REQUEST, "has 6 words; at most 5"):
        forward_request({"instruction": "one two three four five six"}, 5)
    with refused(MALFORMED, "missing field 'instruction'"):
        forward_request({}, 5)
    with refused(MALFORMED, "'candidates'", "must be list"):
        forward_request({"instruction": "go", "candidates": cand()}, 5)


# ------------------------------------------------------------------------------------------ look now
def test_a_now_request_carries_its_fields_as_tuples_with_defaults_for_the_optional_ones():
    req = now_request({"sub_instruction": "Go left.", "candidates": [cand(), cand()]}, 12)
    assert (req.sub_instruction, req.landmarks, req.history, req.next_sub_instruction) == (
        "Go left.",
        (),
        (),
        None,
    )
    assert [c.index for c in req.candidates] == [0, 1]
    full = now_request(
        {
            "sub_instruction": "Go left.",
            "landmarks": ["sofa", "door"],
            "history": ["began sub-instruction 0: 'Go left.'"],
            "next_sub_instruction": "Stop.",
            "candidates": [cand()],
        },
        12,
    )
    assert full.landmarks == ("sofa", "door") and full.history == ("began sub-instruction 0: 'Go left.'",)
    assert full.next_sub_instruction == "Stop."


def test_a_now_request_needs_one_to_max_candidates():
    with refused(BAD_REQUEST, "no candidates"):
        now_request({"sub_instruction": "go", "candidates": []}, 3)
    assert len(now_request({"sub_instruction": "go", "candidates": [cand()] * 3}, 3).candidates) == 3
    with refused(BAD_REQUEST, "4 candidates; at most 3"):
        now_request({"sub_instruction": "go", "candidates": [cand()] * 4}, 3)
    with refused(MALFORMED, "missing field 'candidates'"):
        now_request({"sub_instruction": "go"}, 3)


def test_a_malformed_now_request_names_the_field():
    with refused(MALFORMED, "missing field 'sub_instruction'"):
        now_request({"candidates": [cand()]}, 3)
    with refused(MALFORMED, "field 'landmarks' must be a list of strings"):
        now_request({"sub_instruction": "go", "landmarks": ["sofa", 3], "candidates": [cand()]}, 3)
    with refused(MALFORMED, "field 'history'"):
        now_request({"sub_instruction": "go", "history": "step 1", "candidates": [cand()]}, 3)
    with refused(MALFORMED, "candidates[1] must be a map"):
        now_request({"sub_instruction": "go", "candidates": [cand(), None]}, 3)


# ------------------------------------------------------------------------------------------ look backward
def backward(replay: list, **fields) -> dict:
    base = {"finished": ["Leave the bedroom."], "current": "Go left.", "current_landmarks": ["sofa"]}
    return {**base, **fields, "replay": replay}


def test_a_backward_request_keeps_the_last_n_replay_steps_and_says_how_many_went():
    req, dropped = backward_request(backward([step(k) for k in range(7)]), 4)
    assert dropped == 3
    assert [s.seen for s in req.replay] == ["view 3", "view 4", "view 5", "view 6"]  # oldest first
    assert (req.finished, req.current, req.current_landmarks) == (
        ("Leave the bedroom.",),
        "Go left.",
        ("sofa",),
    )
    req, dropped = backward_request(backward([step(k) for k in range(4)]), 4)
    assert dropped == 0 and len(req.replay) == 4
    req, dropped = backward_request(backward([step(k) for k in range(3)]), 0)
    assert dropped == 3 and req.replay == ()
    req, dropped = backward_request(backward([]), 4)
    assert dropped == 0 and req.replay == ()


def test_a_replay_step_reads_its_fields_and_defaults_the_optional_ones():
    req, _ = backward_request(
        backward([step(0, objects=["white sofa 1.2 m"], sub_goal=1), {"seen": "x", "room": None}]), 8
    )
    first, bare = req.replay
    assert (first.room, first.distance_m, first.turn_deg, first.objects, first.sub_goal) == (
        "hallway",
        1.0,
        30.0,
        ("white sofa 1.2 m",),
        1,
    )
    assert (bare.room, bare.distance_m, bare.turn_deg, bare.objects, bare.sub_goal) == (
        None,
        0.0,
        0.0,
        (),
        None,
    )
    req, _ = backward_request({"current": "go", "replay": []}, 8)  # finished and landmarks are optional
    assert req.finished == () and req.current_landmarks == ()


@pytest.mark.parametrize(
    ("replay", "needles"),
    [
        ([step(0), "went left"], ["replay[1] must be a map"]),
        ([step(0, distance_m=-1.0)], ["'distance_m'", "0 to 100"]),
        ([step(0, distance_m=math.nan)], ["'distance_m'", "finite"]),
        ([step(0, turn_deg=721.0)], ["'turn_deg'", "-720 to 720"]),
        ([step(0, turn_deg=-721.0)], ["'turn_deg'", "-720 to 720"]),
        ([step(0, sub_goal=10_001)], ["'sub_goal'", "0 to 10000"]),
        ([step(0, objects=[None])], ["field 'objects' must be a list of strings"]),
        ([step(0, seen=3)], ["'seen'", "must be str"]),
    ],
)
def test_a_bad_replay_step_is_malformed_and_the_message_names_what_and_where(replay, needles):
    with refused(MALFORMED, *needles):
        backward_request(backward(replay), 8)


def test_a_bad_step_is_refused_even_when_it_is_old_enough_to_be_dropped():
    with refused(MALFORMED, "'turn_deg'"):
        backward_request(backward([step(0, turn_deg=1e9), step(1), step(2)]), 1)


def test_a_backward_request_without_current_or_replay_is_malformed():
    with refused(MALFORMED, "missing field 'current'"):
        backward_request({"replay": []}, 4)
    with refused(MALFORMED, "missing field 'replay'"):
        backward_request({"current": "go"}, 4)
    with refused(MALFORMED, "field 'finished' must be a list of strings"):
        backward_request(backward([], finished=["a", 1]), 4)


# ------------------------------------------------------------------------------------------ answers
def test_a_forward_answer_becomes_a_map_of_lists():
    d = answer_map(ForwardAnswer((SubGoal("Turn left.", ("hallway",)), SubGoal("Stop.", ()))))
    assert d == {
        "sub_instructions": [
            {"text": "Turn left.", "landmarks": ["hallway"]},
            {"text": "Stop.", "landmarks": []},
        ]
    }
    assert type(d["sub_instructions"]) is list and type(d["sub_instructions"][0]["landmarks"]) is list


def test_now_and_backward_answers_become_maps_of_their_fields_that_travel_on_the_wire():
    now = answer_map(NowAnswer("the sofa is left", 2.5, protocol.HERE, True))
    assert now == {
        "thought": "the sofa is left",
        "distance_m": 2.5,
        "choice": protocol.HERE,
        "complete": True,
    }
    back = answer_map(BackwardAnswer("yes", "nothing", "continue", 8, "on track"))
    assert back == {
        "followed_in_order": "yes",
        "missed": "nothing",
        "decision": "continue",
        "confidence": 8,
        "reasoning": "on track",
    }
    forward = answer_map(ForwardAnswer((SubGoal("Go.", ("door",)),)))
    for d in (now, back, forward):
        assert protocol.decode(protocol.encode(d)) == {"v": 1, **d}

"""The rules look-forward backend: clause grammar, landmarks, degenerate input, CLI and FG-R2R scores."""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
import time
from pathlib import Path

import pytest

from tsnav.services.planner.backends import fgr2r_eval
from tsnav.services.planner.backends.rules_forward import (
    ACTION_FORMS,
    MAX_SUB_INSTRUCTIONS,
    SubInstruction,
    landmarks,
    split_instruction,
)

# FG-R2R is not shipped: its file and scorer come from the environment, else from the workplace's
# folder beside the checkout (docs/BENCHMARKS.md)
BESIDE = Path(__file__).resolve().parents[3].parent / "shared"
DATA = Path(os.environ.get("TSNAV_FGR2R_DATA", BESIDE / "data" / "fgr2r" / "FGR2R_val_seen.json"))
SCORER = Path(os.environ.get("TSNAV_FGR2R_SCORER", BESIDE / "tools" / "fgr2r_score.py"))
WORD = re.compile(r"[a-z0-9']+")


def texts(subs: list[SubInstruction]) -> list[str]:
    return [s.text for s in subs]


def words(s: str) -> list[str]:
    return WORD.findall(s.lower())


def has_action(s: SubInstruction) -> bool:
    return any(w in ACTION_FORMS for w in words(s.text))


def test_paper_style_example() -> None:
    ins = "Walk out of the bedroom and turn left. Go past the green sofa until you reach the kitchen. Stop next to the fridge."
    subs = split_instruction(ins)
    assert 4 <= len(subs) <= 5
    assert all(has_action(s) for s in subs)
    assert [w for s in subs for w in words(s.text)] == words(ins)  # same words, same order
    assert subs[0].landmarks == ("bedroom",)
    assert words(subs[1].text) == ["and", "turn", "left"]
    found = [lm for s in subs for lm in s.landmarks]
    assert found == ["bedroom", "green sofa", "kitchen", "fridge"]
    assert subs[-1].text == "Stop next to the fridge."


def test_connectives_split() -> None:
    assert texts(split_instruction("walk past the couch and stop")) == ["Walk past the couch.", "And stop."]
    subs = split_instruction("Exit the bathroom, walk down the hall, and then go into the kitchen")
    assert [words(t)[:2] for t in texts(subs)] == [["exit", "the"], ["walk", "down"], ["and", "then"]]
    assert (
        len(split_instruction("Walk down the hallway. Enter the bedroom on the left; wait by the bed.")) == 3
    )


def test_prepositional_connectives_do_not_split() -> None:
    assert len(split_instruction("go between the chairs")) == 1
    assert len(split_instruction("Walk past the couch through the doorway into the kitchen.")) == 1
    assert len(split_instruction("Keep walking until you reach the stairs.")) == 1


def test_short_orientation_stays_with_its_action() -> None:
    assert len(split_instruction("Turn left and go down the hall.")) == 1
    assert len(split_instruction("Exit the bathroom, turn right, then head straight down the hallway.")) == 2
    # a lead clause anchors the turn, so the chained action splits off
    subs = split_instruction("Once at the top, turn left and walk into the bedroom.")
    assert texts(subs) == ["Once at the top, turn left.", "And walk into the bedroom."]


def test_verbless_fragments_merge() -> None:
    subs = split_instruction("Walk down the hall and into the bedroom, near the bed.")
    assert len(subs) == 1
    subs = split_instruction("Near the stairs. Turn left and wait.")
    assert len(subs) == 1 and has_action(subs[0])
    subs = split_instruction("The big white table in the living room.")
    assert len(subs) == 1 and words(subs[0].text) == words("The big white table in the living room.")


def test_a_move_written_without_its_verb_is_a_sub_instruction_of_its_own() -> None:
    # the hurried style people write in: each move a sentence or a clause, few verbs
    text = (
        "Kitchen behind you, then straight on into the living room. Left into the bedroom, down past the "
        "bed to the bathroom, and stop at the toilet."
    )
    assert texts(split_instruction(text)) == [
        "Kitchen behind you, then straight on into the living room.",
        "Left into the bedroom, down past the bed to the bathroom.",
        "And stop at the toilet.",
    ]
    assert texts(split_instruction("Out of the bedroom. Left down the hall, and stop at the door.")) == [
        "Out of the bedroom.",
        "Left down the hall.",
        "And stop at the door.",
    ]
    # within a sentence a move after a verb stays with it ("walk past the table, through the door")
    assert len(split_instruction("Walk past the table, through the door and into the kitchen.")) == 1


def test_landmarks_colours_and_multiword() -> None:
    assert landmarks("Stop by the white table in the living room next to the dining table.") == (
        "white table",
        "living room",
        "dining table",
    )
    assert landmarks("Walk up the stairs past the potted plant and the red couches") == (
        "stairs",
        "potted plant",
        "red couches",
    )
    assert landmarks("Go to the door, then through the door again.") == ("door",)
    assert landmarks("turn left") == ()


def test_a_plant_takes_the_colour_of_the_pot_it_stands_in() -> None:
    # the pot is what the plant looks like from across a room, not a landmark of its own
    assert landmarks("Turn left at the potted plant in the beige pot.") == ("beige potted plant",)
    assert landmarks("Walk to the houseplant in a yellow pot") == ("yellow houseplant",)
    assert landmarks("Pass the table and the plant in the pot.") == ("table", "plant")
    assert landmarks("Go past the pot.") == ("pot",)  # a pot on its own is still one


def test_deterministic() -> None:
    ins = "Exit the room, turn left and walk past the table. Stop at the second door on the right."
    assert split_instruction(ins) == split_instruction(ins)
    assert isinstance(split_instruction(ins)[0], SubInstruction)


@pytest.mark.parametrize("bad", ["", "   ", "\n\t "])
def test_empty_raises(bad: str) -> None:
    with pytest.raises(ValueError, match="empty instruction"):
        split_instruction(bad)


def test_long_instruction_bounded_and_quick() -> None:
    ins = " ".join(["Walk past the table and turn right, then go into the kitchen."] * 417)  # ~5,000 words
    assert len(ins.split()) >= 5000
    t0 = time.perf_counter()
    subs = split_instruction(ins)
    assert time.perf_counter() - t0 < 2.0
    assert len(subs) == MAX_SUB_INSTRUCTIONS
    assert [w for s in subs for w in words(s.text)] == words(ins)


def test_no_verb_is_one_sub_instruction() -> None:
    subs = split_instruction("the kitchen, the hallway and the bedroom")
    assert len(subs) == 1
    assert subs[0].landmarks == ("kitchen", "hallway", "bedroom")


def test_main_stdin_stdout() -> None:
    lines = "Walk out of the bedroom and turn left.\n\nGo up the stairs, then stop.\n"
    r = subprocess.run(
        [sys.executable, "-m", "tsnav.services.planner.backends.rules_forward"],
        input=lines,
        capture_output=True,
        text=True,
        timeout=60,
        check=True,
    )
    out = [json.loads(x) for x in r.stdout.splitlines()]
    assert len(out) == 3
    assert out[1] == {"sub_instructions": []}
    assert [s["text"] for s in out[0]["sub_instructions"]] == ["Walk out of the bedroom.", "And turn left."]
    assert out[0]["sub_instructions"][0]["landmarks"] == ["bedroom"]
    assert len(out[2]["sub_instructions"]) == 2


@pytest.mark.skipif(
    not (DATA.exists() and SCORER.exists()), reason=f"FG-R2R data or scorer not found ({DATA}, {SCORER})"
)
def test_official_scorer_on_heldout_beats_baseline() -> None:
    entries = fgr2r_eval.select(json.loads(DATA.read_text()), "heldout")
    assert len(entries) == 81  # int(path_id) % 4 == 0
    naive, rules = fgr2r_eval.score_part(entries, SCORER)
    # measured on held-out: exact 0.794, within1 0.984, boundary F1 0.923 (naive 0.416 / 0.794 / 0.683)
    assert rules["exact"] >= 0.75 and rules["exact"] >= naive["exact"] + 0.25
    assert rules["within1"] >= 0.95
    assert rules["boundary_f1"] >= 0.90 and rules["boundary_f1"] >= naive["boundary_f1"] + 0.15
    recall = fgr2r_eval.landmark_recall(entries)
    assert recall["micro_recall"] >= 0.95


def test_a_count_of_steps_is_a_distance_not_a_landmark() -> None:
    assert landmarks("Walk about three steps towards the sofa.") == ("sofa",)
    assert landmarks("Take a couple of steps forward.") == ()
    assert landmarks("Go up the steps.") == ("steps",)


def test_a_verbs_ing_form_is_no_landmark_though_the_lexicon_names_it() -> None:
    # WordNet has "stopping" (a filling) and "heading" (a title) as nouns
    assert landmarks("Head into the kitchen, stopping next to the fridge.") == ("kitchen", "fridge")
    assert landmarks("Keep heading towards the bathroom.") == ("bathroom",)
    assert landmarks("Walk to the far landing.") == ("far landing",)


def test_where_the_agent_starts_is_no_sub_instruction() -> None:
    texts = lambda instruction: [s.text for s in split_instruction(instruction)]  # noqa: E731
    assert texts("You start in the kitchen. Turn left and leave the kitchen.") == [
        "Turn left and leave the kitchen."
    ]
    assert texts("You are standing in the bedroom next to the bed. Walk out of the bedroom.") == [
        "Walk out of the bedroom."
    ]
    assert texts("You are positioned in the office, close to the bookshelf. Turn to the left.") == [
        "Turn to the left."
    ]
    # alone it is all there is; later on ("you are now in …") it is a check of where a step led
    assert texts("You are in the kitchen.") == ["You are in the kitchen."]
    assert texts("Walk into the bedroom. You are now in the bedroom.")[-1].endswith("now in the bedroom.")


def test_a_rooms_name_before_a_things_says_which_thing() -> None:
    assert landmarks("Turn right at the brown hall table.") == ("brown hall table",)
    # apart, two rooms, or a room's door (the room to leave or enter), they stay two landmarks
    assert landmarks("Walk out of the bathroom door.") == ("bathroom", "door")
    assert landmarks("Go down the hall past the table.") == ("hall", "table")
    assert landmarks("Go through the kitchen bathroom.") == ("kitchen", "bathroom")


def test_it_names_the_landmark_of_the_clause_before() -> None:
    subs = split_instruction("Finally, head towards the white shelf of books. And stop in front of it.")
    assert [s.landmarks for s in subs] == [("white shelf",), ("white shelf",)]
    assert split_instruction("Turn left. Stop in front of it.")[1].landmarks == ()  # nothing named before


def test_casual_verbs_open_clauses() -> None:
    subs = split_instruction("Okay so just swing right, hop through that doorway into the bedroom.")
    assert [s.text for s in subs] == [
        "Okay so just swing right.",
        "Hop through that doorway into the bedroom.",
    ]


def test_a_verb_no_list_names_acts_by_the_particle_after_it() -> None:
    # "carry on", "nip past", "shuffle out": the word before a particle of motion is the imperative
    text = "With the sofa on your left, carry on into the hallway. Once through the doorway, swing left."
    assert texts(split_instruction(text)) == [
        "With the sofa on your left, carry on into the hallway.",
        "Once through the doorway, swing left.",
    ]
    assert texts(
        split_instruction("Nip past the bed and shuffle out of the bedroom, then carry on down the hall.")
    ) == [
        "Nip past the bed.",
        "And shuffle out of the bedroom.",
        "Then carry on down the hall.",
    ]
    # a thing before the particle is no verb, nor is an adverb or a verb's other forms
    assert len(split_instruction("Walk past the sofa and chairs on the left.")) == 1
    assert len(split_instruction("Walk down the hall, slowly through the door.")) == 1
    assert len(split_instruction("Exit the bathroom, walking past the foot of the bed.")) == 1


def test_go_in_names_the_place_the_clause_before_led_to() -> None:
    subs = split_instruction("Walk past the bed to the bathroom at the far end. Go in. And stop at the sink.")
    assert [s.landmarks for s in subs] == [("bed", "bathroom"), ("bathroom",), ("sink",)]
    assert split_instruction("Walk down to the bathroom door. Go in.")[1].landmarks == ("bathroom",)


def test_bare_stops_and_task_words() -> None:
    subs = split_instruction("A painting hangs on the wall ahead; walk toward it and stop underneath.")
    assert [s.landmarks for s in subs][-1] == ("painting",)
    assert split_instruction("Walk to the sofa. Stop there.")[1].landmarks == ("sofa",)
    assert landmarks("Your goal is the bathtub.") == ("bathtub",)
    assert landmarks("Go forward a bit, then stop at the desk.") == ("desk",)


def test_casual_sentences_that_hide_their_verb_are_sub_instructions_of_their_own() -> None:
    text = "Get out of the bedroom and go left. Carry straight through the kitchen to the dining area."
    assert texts(split_instruction(text))[-1] == "Carry straight through the kitchen to the dining area."
    text = "Go to the hallway. Right again, and left by the brown picture."
    assert texts(split_instruction(text)) == [
        "Go to the hallway.",
        "Right again, and left by the brown picture.",
    ]
    text = "Left, and off down the hallway. Then go right through the doorway into the living room."
    assert texts(split_instruction(text)) == [
        "Left, and off down the hallway.",
        "Then go right through the doorway into the living room.",
    ]
    # where the route ends, said without a stop verb
    subs = split_instruction("Go through the door into the bathroom. You're done next to the sink.")
    assert texts(subs)[-1] == "You're done next to the sink." and subs[-1].landmarks == ("sink",)


def test_a_clause_opening_verb_is_no_landmark() -> None:
    assert landmarks("Step out of the bedroom into the hallway.") == ("bedroom", "hallway")
    assert landmarks("And step out of it into the living room.") == ("living room",)
    assert landmarks("Climb the steps to the landing.")[:1] == ("steps",)


def test_a_lead_clause_goes_with_the_clause_it_conditions() -> None:
    text = "Make your way down the corridor and, once you spot the mirror, carry on beyond it. Pull up by the bed."
    subs = split_instruction(text)
    assert texts(subs) == [
        "Make your way down the corridor.",
        "And, once you spot the mirror, carry on beyond it.",
        "Pull up by the bed.",
    ]
    assert subs[1].landmarks == ("mirror",)
    text = "Carry on beyond the sofa, and once you spot the TV, stop."  # the comma before "and"
    assert texts(split_instruction(text)) == ["Carry on beyond the sofa.", "And once you spot the TV, stop."]
    text = "Just past the fridge, turn right and walk into the dining room. Wait beside the chairs."
    assert texts(split_instruction(text))[0] == "Just past the fridge, turn right."
    # a clause that says what not to do conditions the next one; one that says what to do instead acts
    text = "Don't go into the bedroom, keep going to the bathroom and stop at the toilet."
    assert texts(split_instruction(text)) == [
        "Don't go into the bedroom, keep going to the bathroom.",
        "And stop at the toilet.",
    ]
    text = "Do not go through the red door, instead go through the door on your right. Turn left."
    assert len(split_instruction(text)) == 2
    assert split_instruction("As soon as you catch sight of the piano, swing right.")[0].landmarks == (
        "piano",
    )
    assert texts(split_instruction("Go into the bathroom; halt beside the tub.")) == [
        "Go into the bathroom.",
        "Halt beside the tub.",
    ]


def test_a_clause_said_to_you_with_a_modal_is_a_sub_instruction() -> None:
    text = "From there it's a left, into the lounge, and you wanna stop in front of the TV."
    assert texts(split_instruction(text))[-1] == "And you wanna stop in front of the TV."
    assert len(split_instruction("Go into the kitchen and you'll stop by the sink.")) == 2
    assert len(split_instruction("Go into the kitchen and you'll see the sink.")) == 1  # what is seen


def test_moves_said_with_on_or_a_bare_side_first() -> None:
    text = "Go through the doorway to the lounge. On into the kitchen, and wait by the sink."
    assert texts(split_instruction(text))[1:] == ["On into the kitchen.", "And wait by the sink."]
    text = "Right first, then left by the brown dining table. Out of the dining room into the lounge."
    assert len(split_instruction(text)) == 2
    assert len(split_instruction("On the left there's a sofa.")) == 1  # where a thing is
    subs = split_instruction("Through the doorway is the lounge; in you go, and stop by the sofa.")
    assert [s.landmarks for s in subs] == [("doorway", "lounge"), ("lounge",), ("sofa",)]


def test_then_and_a_verbless_move_after_a_clause_that_acted_is_a_new_sub_instruction() -> None:
    text = "Go left and leave the dining room for the kitchen, then through the dining area to the lounge."
    assert texts(split_instruction(text)) == [
        "Go left and leave the dining room for the kitchen.",
        "Then through the dining area to the lounge.",
    ]
    # a list of moves with no verb stays one
    assert len(split_instruction("Kitchen behind you, then straight on into the living room.")) == 1


def test_a_side_after_a_comma_and_a_filler_right() -> None:
    text = "Walk down the hall, and left into the bedroom."
    assert texts(split_instruction(text)) == ["Walk down the hall.", "And left into the bedroom."]
    text = "Straight on through the lounge until the dining table, then it's a left."
    assert texts(split_instruction(text))[-1] == "Then it's a left."
    text = "Right, so head out of the bedroom and turn left."
    assert texts(split_instruction(text))[0].startswith("Right, so head out")  # no turn of its own
    subs = split_instruction("Head on out of the bedroom. You'll see a hallway; follow it to the end.")
    assert subs[-1].landmarks == ("hallway",)  # "follow it": the hallway just named
    subs = split_instruction("Look for the piano and turn left when you get there.")
    assert subs[-1].landmarks == ("piano",)  # "there": where the clause before led
    subs = split_instruction("Keep an eye out for the red sofa; that's where you go right.")
    assert subs[-1].landmarks == ("red sofa",)
    subs = split_instruction("Take yourself into the study and plant yourself in front of the desk.")
    assert [s.landmarks for s in subs] == [("study",), ("desk",)]  # "plant yourself": a verb, no plant


def test_where_you_will_be_starting_is_no_step() -> None:
    subs = split_instruction("You'll be starting in the kitchen. Head out the door on your left.")
    assert texts(subs) == ["Head out the door on your left."]


def test_every_name_the_describer_gives_a_thing_is_a_landmark() -> None:
    from tsnav.services.perception.segmenter import CATEGORIES  # the sim's catalogue, as described

    for category in CATEGORIES:
        name = category.replace("_", " ")
        assert landmarks(f"Walk past the {name}."), name

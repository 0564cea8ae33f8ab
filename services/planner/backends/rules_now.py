"""Rules "look now" backend: pick the candidate that best advances the active sub-instruction, offline.

A transparent, deterministic reasoner for offline runs and tests (not an LLM). It reads only what an MLLM
would see (``NowRequest``): the sub-instruction and its landmarks, the candidates' headings, distances,
described objects, room and the room they lead into, and the textual history. Each candidate gets a score:

(a) landmarks — every landmark of the sub-instruction (given, plus the nouns of its text) against the
    candidate's objects, room and ``leads_to``. Names meet through the reasoner's own WordNet lexicon
    (``lexicon.py``: a shared sense, "couch" ~ "sofa"; a kind, "fridge" ~ "refrigerator"; a compound's
    modifier, "the TV" ~ "TV stand"; ``lexical_similarity``), and a shared head noun or a rarer relation at
    a lower weight ("end table" ~ "side table"). A shared colour word
    multiplies the match by ``COLOUR_BONUS``; a clash rules the object out (a green painting is not the
    brown one). An object match is weighted by
    ``cos`` of its bearing off the candidate's heading.
(b) direction — the first direction phrase of the text ("turn left", "slightly right", "straight",
    "turn around") against the candidate heading (clockwise-positive: left is negative); "on your left"
    without a verb is a weak cue.
(c) rooms — "enter / into / go to the X" favours ``leads_to == X``, and, before any doorway into X shows,
    a candidate that sees objects typical of X (``typical_rooms``, by WordNet: a stove is a kitchen
    appliance); "through the door" favours any doorway, "through the door into the X" only X's;
    "exit / leave / out of the X" favours candidates that lead out of the current room X, and is done
    where the agent stands once the room it stands in is another; a
    doorway back into a room the route said to leave (this or an earlier sub-instruction of the history),
    or into one it walks past ("past the office"), loses. A distance to walk ("about six metres") and "to
    the end of the hall" end the sub-goal when walked (``distance_asked``, ``_onward``).
(d) progress — a small bonus for a longer free distance, and a penalty for going straight back
    (|heading| > 150°) unless the text says turn around / back, or the way back leads into the room
    the text asks for and the last walks went through that room (``rooms_walked``: the agent overshot
    the hall and turns back for it; a hall it never stood in may be another one) — larger right after
    a "went back" line.
(e) memory — what the navigator noted on a candidate (looked beyond it, tried and abandoned, blocked
    — which loses to any open way, whatever it shows —, "been here before", a doorway into the target
    room "seen before", as good as one in view and no "straight back" when it is within a step,
    REMEMBERED_NEAR_M, by the way walked; an abandonment and a visit cost once for each time the note counts), and the
    history: a turn one step of this sub-instruction has made is not asked again
    (``tsnav.kernel.history.turns_since_began``), and a landmark the last step walked up to is where the agent
    stands even when no candidate's view shows it any more (``tsnav.kernel.history.last_step``,
    ``after_walking``: "turn left at the painting" is due). Once a step of the sub-instruction walked
    up to its landmark, a turn at it is due at full weight and never straight back, and a step from
    there that made it ends the sub-goal (``tsnav.kernel.history.steps_since_began``). "The lamp on your
    left" names a side, not a turn (``Direction.side``).
(f) counts and places — "the second door on the left", "the last bedroom" take the n-th doorway on that
    side, counting those the history says were walked by (``tsnav.kernel.history.doorways_passed``) and those
    in view, nearest first (``ordinal_doorway``, ``ordinal_target``); "the other bedroom" is not the one
    the agent stands in until a doorway into one was walked through (``names_another``); "between the
    bed and the wardrobe" is the point halfway between their nearest sightings (``midpoint``).

A stop whose landmark is nowhere in view is looked for in the room the agent stands in, when that is the
room the route last named (or it named none): a doorway out loses ``STAY_IN_ROOM_PENALTY``. A way found
blocked is never the turn that is due, and a stop landmark along one within ``BLOCKED_AT_RADIUS`` is as
near as the agent can get: it stands there.

The next sub-instruction (``NowRequest.next_sub_instruction``, which the MLLM's prompt shows too) lets
one step serve two sub-goals, as long instructions need (about a metre of path per sub-instruction
against a 1.5–3 m step): a bare turn or way on before one that names something is handed on to it
(``hands_on_turn``, ``with_carried_turn``); a stop it asks at a thing already within ``AT_RADIUS`` ends
this sub-goal where the agent stands (``_stop_ahead``); and when nothing in view answers this one, what
the next names counts at ``LOOKAHEAD_FACTOR`` (``_next_evidence``).

A description ("the TV stand will be in front of you", ``is_description``) asks no move: ``HERE``. A
thing to walk by that is nowhere in view ("pass the bookshelf", ``walks_by``) is walked on by: the step
completes the sub-goal.

``distance_m`` is the distance from the chosen waypoint to the matched landmark (law of cosines from the
agent's bearings), 0 when the agent already stands in the target room, ``DEFAULT_DISTANCE`` when nothing
is seen. The choice is ``HERE`` (no move) when the sub-goal is done where the agent stands, as any step
would walk past it: a stop / reach clause whose object is within ``AT_RADIUS`` of the agent already (in
view, or where the last step's walk ended; not a turn on reaching it, "turn left when you reach the
bed"), a room to be in ("into the kitchen", not "through" or "along" it, nor "out of the hall into" it)
that the agent stands in, and a turn at a landmark reached and made. ``complete`` is true for a stop / reach clause whose object is within ``REACH_RADIUS`` of the
waypoint, an enter clause whose doorway the waypoint reaches (or whose room the agent is in; the room to
end up in, not one passed through on the way: ``destinations``), and a bare turn clause whose turn the
choice makes.

``similarity=`` takes any ``(landmark, object_name) -> 0..1`` matcher (an embedding model, say); the
default is the lexical one here.
"""

from __future__ import annotations

import math
import re
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from functools import lru_cache

from tsnav.kernel.descriptions import DOORWAY_RE
from tsnav.kernel.history import (
    BEGAN,
    REMEMBERED_RE,
    STAYED,
    Step,
    doorways_passed,
    last_step,
    recent_steps,
    steps_since_began,
    sub_instructions_begun,
    tries,
    turns_since_began,
    visits,
)
from tsnav.llm.schemas import HERE, NowAnswer, SchemaError
from tsnav.llm.stages import Candidate, NowRequest, SeenObject
from tsnav.services.planner.backends.lexicon import lexicon
from tsnav.services.planner.backends.rules_forward import ACTION_FORMS
from tsnav.services.planner.backends.rules_forward import landmarks as text_landmarks
from tsnav.services.planner.backends.vocabulary import (
    COLOUR_FAMILIES,
    COLOURS,
    MODIFIERS,
    OBJECTS,
    ROOMS,
    STRUCTURE,
    phrases,
    singular,
)

Similarity = Callable[[str, str], float]

DEFAULT_DISTANCE = 5.0
REACH_RADIUS = 1.5
LANDMARK_WEIGHT = 3.0
LOOKAHEAD_FACTOR = 0.5  # what the next sub-instruction names, when nothing in view answers this one
ROOM_TRANSITION_WEIGHT = 3.0
ROOM_MENTION_WEIGHT = 1.5
DIRECTION_WEIGHT = 2.5
WEAK_DIRECTION_WEIGHT = 0.6
PROGRESS_WEIGHT = 0.3
AHEAD_WEIGHT = 0.4
BACK_PENALTY = 2.0
BACK_ANGLE = math.radians(150)
COLOUR_BONUS = 1.3
COLOUR_CLASH = 0.3
HEAD_MATCH = 0.6

_ARTICLES = frozenset({"the", "a", "an", "your", "this", "that"})
_GENERIC_HEADS = frozenset({"room", "area"})
_WORD = re.compile(r"[a-z][a-z'-]*")

STOP_WORDS = frozenset(
    [
        "stop",
        "stopping",
        "wait",
        "waiting",
        "halt",
        "halting",
        "stand",
        "standing",
        "pause",
        "remain",
        "stay",
        "rest",
        "end",
        "finish",
        "arrive",
        "park",  # "park yourself by the sofa", "chill next to the bed"
        "chill",
        "settle",
        "freeze",
        "done",  # "you're done by the bed", "that's you done at the bookcase"
    ]
)
REACH_WORDS = frozenset(["reach", "reaching", "approach", "approaching"])
_STOP_PHRASE_RE = re.compile(
    r"\bcome to a halt\b|\bpull(?:ing)? up\b|\bcall it a day\b"
    r"|\b(?:plant|position|place|put|station|seat)\s+yourself\b"  # "plant yourself in front of the desk"
)
_ENTER_BEFORE = frozenset(
    {
        "enter",
        "entering",
        "into",
        "inside",
        "to",
        "towards",
        "toward",
        "in",
        "till",
        "until",
        "reach",
        "reaching",
        "hit",  # "till you hit the bathroom"
        "down",
        "along",
        "through",
        "across",
        "via",
    }
)
_NEGATIONS = frozenset({"don't", "dont", "not", "never", "avoid", "instead", "without"})
_MAKE_FOR = frozenset({"head", "heading", "make", "making", "aim", "go", "walk", "run"})
_TURN_VERBS = frozenset(
    [
        "turn",
        "turning",
        "go",
        "head",
        "take",
        "make",
        "veer",
        "bear",
        "hang",
        "hook",
        "walk",
        "keep",
        "move",
        "swing",
        "pivot",
        "rotate",
        "curve",
        "step",
    ]
)


_POSSESSIVE = re.compile(r"(?<=[a-z])(?:['\u2019]s|s['\u2019])(?![a-z])")


def tokens(text: str) -> list[str]:
    """Lower-case words, possessives cut to their owner ("the bed's foot" -> the, bed, foot)."""
    return _WORD.findall(_POSSESSIVE.sub(lambda m: "s" if m.group(0)[0] == "s" else "", text.lower()))


@lru_cache(maxsize=1)
def _room_phrases() -> frozenset[tuple[str, ...]]:
    return frozenset(tuple(singular(w) for w in r.split()) for r in ROOMS)


@lru_cache(maxsize=1)
def _object_phrases() -> frozenset[tuple[str, ...]]:
    return frozenset(tuple(singular(w) for w in o.split()) for o in OBJECTS)


@dataclass(frozen=True)
class Concepts:
    """What a name means, for matching. Only the head noun's senses say what the thing is ("TV stand" is a
    stand); a compound's earlier nouns are its modifiers (a TV stand is by the TV, in a kitchen...)."""

    keys: frozenset[str]  # "voc:tv stand" for the phrase itself, "wn:stand.n.04" for its first sense
    senses: frozenset[str]  # every sense of the head kept by the lexicon, "wn:..."
    parents: frozenset[str]  # direct, telling hypernyms of every sense ("wn:refrigerator.n.01")
    ancestors: frozenset[str]  # up to three levels, of every sense
    parts: frozenset[str]  # part meronyms of the first sense
    modifiers: frozenset[str]  # first senses of the modifier nouns ("wn:television_receiver.n.01")
    heads: frozenset[str]  # head words of the matched spans
    colours: frozenset[str]
    room: bool
    head: tuple[str, ...] = ()  # the head noun's words ("kitchen island")
    nouns: int = 0  # nouns matched in the phrase


# place nouns that only say "a part of the house": "dining area" is the dining room, "laundry room" the laundry
_PLACE_HEADS = ("room", "area", "space")
_GENERIC_PLACES = frozenset((h,) for h in _PLACE_HEADS)


def _senses(span: tuple[str, ...]) -> tuple[str, ...]:
    """The lexicon's senses of a span; for "X area" or "X room" that WordNet lacks, those of "X room" or
    "X" when they are places ("dining area" -> dining room, "laundry room" -> laundry)."""
    lex = lexicon()
    senses = lex.senses(span)
    if senses or len(span) < 2 or span[-1] not in _PLACE_HEADS:
        return senses
    for alt in ((*span[:-1], "room"), span[:-1]):
        found = tuple(s for s in lex.senses(alt) if lex.concept(s).room)
        if found:
            return found
    return ()


@lru_cache(maxsize=1)
def _longest_span() -> int:
    return max(lexicon().max_words, max(len(k) for k in phrases()))


def _spans(words: list[str]) -> list[tuple[tuple[str, ...], tuple[str, ...]]]:
    """(span, its senses) for each lexicon or vocabulary noun in the words, longest first."""
    voc = phrases()
    out = []
    i = 0
    while i < len(words):
        for n in range(min(_longest_span(), len(words) - i), 0, -1):
            span = tuple(words[i : i + n])
            senses = _senses(span)
            if senses or span in voc:
                out.append((span, senses))
                i += n
                break
        else:
            i += 1
    return out


@lru_cache(maxsize=4096)
def concepts(phrase: str) -> Concepts:
    """What a name means, for matching: its lexicon senses, kinds, parts, head words and colours."""
    lex = lexicon()
    raw = tokens(phrase)
    colours = frozenset().union(*(COLOUR_FAMILIES[w] for w in raw if w in COLOUR_FAMILIES))
    words = [singular(w) for w in raw if w not in COLOURS and w not in _ARTICLES]
    spans = _spans(words)
    if not spans:
        return Concepts(*(frozenset() for _ in range(6)), frozenset(words[-1:]), colours, False)
    head, senses = spans[-1]
    if head in _GENERIC_PLACES:
        senses = ()  # "the room" is any room: no sense to share with "the living room"
    first = lex.concept(senses[0]) if senses else None
    keys = {f"voc:{' '.join(head)}"} | ({f"wn:{first.id}"} if first else set())
    heads = {span[-1] for span, _ in spans if span[-1] not in _GENERIC_HEADS}
    return Concepts(
        keys=frozenset(keys),
        senses=frozenset(f"wn:{s}" for s in senses),
        parents=frozenset(f"wn:{p}" for s in senses for p in lex.concept(s).parents),
        ancestors=frozenset(f"wn:{a}" for s in senses for a in lex.concept(s).ancestors),
        parts=frozenset(f"wn:{p}" for p in first.parts) if first else frozenset(),
        # the things a compound's first words name: "tv" in "TV stand", also when the lexicon knows the
        # compound as an everyday name (WordNet's own compounds are names of their own: a table lamp)
        modifiers=frozenset(
            f"wn:{ss[0]}"
            for _, ss in [*spans[:-1], *(_spans(list(head[:-1])) if head in lex.compounds else ())]
            if ss
        ),
        heads=frozenset(heads),
        colours=colours,
        # a room by its first sense, unless the stated object nouns say otherwise ("toilet")
        room=head in _room_phrases() or (first is not None and first.room and head not in _object_phrases()),
        head=head,
        nouns=len(spans),
    )


def _shorter_name(a: Concepts, b: Concepts) -> bool:
    """The landmark names the thing by the last words of its name: "the island" for a kitchen island,
    "the mat" for a bath mat, "the shower" for a shower cubicle."""
    n = len(a.head)
    return a.nouns == 1 and 0 < n < len(b.head) and b.head[-n:] == a.head and a.head not in _GENERIC_PLACES


def _same_place(a: Concepts, b: Concepts) -> bool:
    """ "The dining area" is the dining room: the same words before a bare place noun."""
    return (
        len(a.head) > 1
        and len(b.head) > 1
        and a.head[-1] in _PLACE_HEADS
        and b.head[-1] in _PLACE_HEADS
        and a.head[:-1] == b.head[:-1]
    )


def lexical_similarity(landmark: str, name: str) -> float:
    """How surely ``name`` is what ``landmark`` calls for, from the lexicon:

    - 1: the same phrase; a sense shared that is the first of either ("couch" ~ "sofa", "picture" ~
      "painting"); one a direct kind of the other ("fridge" ~ "refrigerator", "armchair" ~ "chair"); the
      landmark names a compound's modifier thing ("the TV" for a TV stand; not a room, "kitchen" is no
      kitchen counter), or the thing by the last words of its name ("the island" for a kitchen island);
      the same words before a bare place noun ("dining area" ~ "dining room");
    - HEAD_MATCH: a rarer shared sense, a kind two or three levels apart, a part of the named thing
      ("headboard" of a bed), or a shared head word ("table" ~ "coffee table" when WordNet lacks one);
    - else 0.
    """
    a, b = concepts(landmark), concepts(name)
    if (
        a.keys & b.keys
        or a.keys & b.senses
        or b.keys & a.senses
        or a.senses & b.parents
        or b.senses & a.parents
        or (not a.room and a.keys & b.modifiers)
        or _shorter_name(a, b)
        or _same_place(a, b)
    ):
        return 1.0
    if (
        a.senses & b.senses
        or a.senses & b.ancestors
        or b.senses & a.ancestors
        or a.keys & b.parts
        or a.heads & b.heads
    ):
        return HEAD_MATCH
    return 0.0


def colour_factor(landmark: str, name: str) -> float:
    """1.0 unless both names carry colours: COLOUR_BONUS when they share one, COLOUR_CLASH when not."""
    a, b = concepts(landmark).colours, concepts(name).colours
    if not a or not b:
        return 1.0
    return COLOUR_BONUS if a & b else COLOUR_CLASH


def angle_diff(a: float, b: float) -> float:
    """|a - b| wrapped into [0, pi]."""
    return abs((a - b + math.pi) % (2 * math.pi) - math.pi)


def is_room(landmark: str) -> bool:
    """Whether the landmark names a room (or other place one walks into)."""
    return concepts(landmark).room


_BESIDE = frozenset({"next", "beside", "by", "near", "front", "alongside"})


@lru_cache(maxsize=256)
def _names_a_fixture(room: str) -> bool:
    """A room word that is also a thing's name ("the loo", "the john": the room and the toilet)."""
    return any(not is_room(o) and lexical_similarity(room, o) >= 0.99 for o in OBJECTS)


def fixtures_named_as_rooms(text: str, marks: Iterable[str]) -> list[str]:
    """Room words used for the thing in them: "stop next to the loo" is the toilet, "go into the loo"
    the room; "by the bathroom door" is the door."""
    words = tokens(text)
    longer: list[list[str]] | None = None  # the text's landmarks, read only when a mark may be a fixture
    out = []
    for mark in marks:
        head = tokens(mark)
        if not head or not is_room(mark) or not _names_a_fixture(mark):
            continue
        longer = longer if longer is not None else [tokens(m) for m in text_landmarks(text)]
        for pos in (i for i in range(len(words)) if words[i : i + len(head)] == head):
            after = words[pos + len(head) : pos + len(head) + 1]
            if after and any(_contains(m, [*head, after[0]]) for m in longer):
                continue  # "the bathroom sink": the room names which sink
            if set(words[max(0, pos - 3) : pos]) & _BESIDE and not (
                after and singular(after[0]) in STRUCTURE
            ):
                out.append(mark)
                break
    return out


def _contains(words: list[str], part: list[str]) -> bool:
    return any(words[i : i + len(part)] == part for i in range(len(words) - len(part) + 1))


def sort_marks(text: str, marks: Sequence[str]) -> tuple[list[str], list[str], list[str], list[str]]:
    """(rooms to enter, rooms to leave, rooms merely mentioned, things with the goal last) among the
    landmarks; a room word used for the thing in it ("stop next to the loo") is a thing."""
    fixtures = fixtures_named_as_rooms(text, marks)
    enter, leave, mention = room_goals(text, [m for m in marks if m not in fixtures])
    things = [m for m in marks if (not is_room(m) or m in fixtures) and not is_structure(m)]
    return enter, leave, mention, goal_last(text, things)


def is_structure(landmark: str) -> bool:
    """A doorway-like landmark: what a description shows as "a doorway into …", not as an object."""
    words = tokens(landmark)
    return bool(words) and singular(words[-1]) in STRUCTURE


def same_room(a: str | None, b: str | None, similarity: Similarity = lexical_similarity) -> bool:
    """Whether both rooms are named and match fully (similarity 1)."""
    return bool(a) and bool(b) and similarity(a, b) >= 1.0  # type: ignore[arg-type]


# --------------------------------------------------------------------------------------------
# Reading the sub-instruction
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Direction:
    target: float  # radians, clockwise-positive
    weight: float
    word: str  # "left", "slightly right", "straight", "around"
    bare: bool  # the clause is only the turn ("turn left")
    side: bool = False  # only where a thing is ("the lamp on your left"), not a turn to make


_DIR_RE = re.compile(
    r"\b(?:(turn|turning|go|head|take|make|veer|bear|hang|walk|keep|move|swing|hook|pivot|rotate|curve|step)\s+)?"
    r"(?:(?:a|an|the|to|your|sharp|hard|quick|next|first|second|third|immediate|off|over)\s+)*"
    r"(slight(?:ly)?\s+left|slight(?:ly)?\s+right|left|right|around|back|backwards|straight|ahead|forward|forwards|u-turn)\b"
)


# a side named for something passed or kept beside, not for a turn
_SIDE_OF_PASSING_RE = re.compile(
    r"\b(?:past|passing|pass|keep|keeping|with|alongside)\b[^,.;]*?\b(?:on|to) (?:your|the) (?:left|right)\b"
)
# an explicit turn still wins: "turn left past the sofa"
_TURN_VERB_RE = re.compile(
    r"\b(?:turn|turning|veer|bear|hang|take a|make a)\b[^,.;]*?\b(?:left|right|around)\b"
)


# "right" that stresses where, not a side: "stop right in front of the sofa", "the desk is where you
# stop, right next to it", "go through the door right away"
_EMPHATIC_RIGHT_RE = re.compile(
    r"(\b(?:stop|stopping|wait|halt|park|stand|standing|finish|be|is|are|it|up|yourself)|'s|,)\s+right"
    r"(?=\s+(?:in front|next to|beside|by|at|there|here|behind|near|under|underneath|opposite|outside"
    r"|inside|on top|against|up against|in the (?:middle|centre|center|corner))\b)"
    r"|\bright\s+(?:away|now)\b"
    r"|^(?:right|okay|ok|alright|so),?\s+so\b"  # "Right, so head out …": a filler, no turn
)


def without_emphasis(text: str) -> str:
    """The lower-cased text without the "right" that only stresses a place or a moment."""
    return _EMPHATIC_RIGHT_RE.sub(lambda m: m.group(1) or "", text.lower())


# a sentence after the first that says where things are, not where to go: "The red bed is on your
# right.", "You will see the sink ahead of you."
_SCENE_SENTENCE_RE = re.compile(
    r"^(?:the|a|an|there|it|this|that|you(?:'ll| will| should| can)?)\b[^.;]*?"
    r"\b(?:is|are|was|will be|should be|would be|be|see|notice|find|spot)\b"
)


@lru_cache(maxsize=1024)
def _way_sentences(text: str) -> str:
    """The text without its later scene sentences, whose "on your right" places a landmark at the stop."""
    sentences = [p.strip() for p in re.split(r"(?<=[.!?])\s+", without_emphasis(text)) if p.strip()]
    kept = sentences[:1] + [
        p for p in sentences[1:] if not (_SCENE_SENTENCE_RE.match(p) and not _TURN_VERB_RE.search(p))
    ]
    return " ".join(kept)


def goal_last(text: str, marks: Sequence[str]) -> list[str]:
    """`marks` with the goal last: the landmarks of the text's later scene sentences ("Stop on the
    orange rug. The wardrobe is ahead of you.") go first, as context, not as where to stop."""
    way = set(tokens(_way_sentences(text)))
    scene = [m for m in marks if not set(tokens(m)) <= way]
    return scene + [m for m in marks if m not in scene]


def _last_named(words: list[str], phrase: str) -> int:
    """Where `words` last hold the last word of `phrase` (-1: nowhere)."""
    last = tokens(phrase)[-1:]
    return max((i for i, w in enumerate(words) if last and w == last[0]), default=-1)


def named_after(text: str, later: str, earlier: str) -> bool:
    """Whether the text names `later` after `earlier` (by where each one's last word last occurs)."""
    words = tokens(text)
    return _last_named(words, later) > _last_named(words, earlier) >= 0


_ONWARD_TO = frozenset(
    {"reach", "reaching", "until", "till", "into", "to", "enter", "entering", "get", "arrive", "arriving"}
)


def room_after(text: str, room: str, thing: str) -> bool:
    """Whether the text goes on past `thing` to `room` ("past the fridge until you reach the dining
    area", "past the bed into the bathroom"), not only places the thing in it ("the fridge in the
    kitchen")."""
    words = tokens(text)
    at = _last_named(words, room) - len(tokens(room)) + 1  # the room name's first word
    return named_after(text, room, thing) and bool(set(words[max(0, at - 3) : at]) & _ONWARD_TO)


def direction_of(text: str) -> Direction | None:
    """The first direction phrase of a sub-instruction, or None; a later sentence that only places a
    landmark ("The bed is on your right.") asks no turn."""
    low = _way_sentences(text).replace("go ahead and ", "")  # a filler, not a way
    if re.search(
        r"\b(?:turn|turning|spin|flip|swing|whip|pivot)\s+(?:yourself\s+)?(?:all the way\s+|right\s+)?"
        r"(?:around|round|back)\b"
        r"|\bu-turn\b|\bgo\s+back\b|\bbehind you\b"
        r"|\bopposite (?:direction|way)\b|\bthe other way\b|\babout[- ]face\b|\b180\b",
        low,
    ):
        return Direction(math.pi, 1.0, "around", _is_bare(low))
    turns = re.findall(r"\bturn(?:ing)?\s+(?:to\s+(?:the|your)\s+)?(left|right)\b", low)
    if len(turns) >= 2 and len(set(turns)) == 1:  # "turn right, turn right": two quarter turns
        return Direction(math.pi, 1.0, "around", _is_bare(low))
    if _SIDE_OF_PASSING_RE.search(low) and not _TURN_VERB_RE.search(low):
        # "past the doors on your left", "keeping the table on your right": where things are while the
        # agent goes on, not a way to turn
        return Direction(0.0, 0.6, "straight", False)
    for m in _DIR_RE.finditer(low):
        verb, word = m.group(1), re.sub(r"\s+", " ", m.group(2))
        before = low[: m.start(2)].split()[-2:]
        weak = verb is None and bool({"on", "your", "the"} & set(before))
        if word == "around" and re.match(r"\s+(?:the|a|an|it|them|your)\b", low[m.end(2) :]):
            continue  # "walk around the bed": a way round it, not a turn
        if word in ("around", "u-turn", "backwards"):
            return Direction(math.pi, 1.0, "around", _is_bare(low))
        if word == "back":
            if verb is None:
                continue  # "the back door", "back wall"
            return Direction(math.pi, 1.0, "around", _is_bare(low))
        if word in ("straight", "ahead", "forward", "forwards"):
            return Direction(0.0, 0.6 if weak else 0.8, "straight", False)
        side = -1.0 if word.endswith("left") else 1.0
        slight = word.startswith("slight")
        target = side * math.radians(35 if slight else 90)
        weight = WEAK_DIRECTION_WEIGHT / DIRECTION_WEIGHT if weak else 1.0
        return Direction(target, weight, word, _is_bare(low) and not weak, side=weak)
    return None


# a second turn chained to the first: "turn right, then left into the bathroom", "go left and left again"
_LATER_TURN_RE = re.compile(
    r"(?:,\s*|\b(?:then|and)\s+)(?:then\s+)?(?:(?:turn|go|take|make|hang|hook|swing|bear|veer)\s+)?"
    r"(?:(?:a|an|immediately|sharp|hard|quick)\s+)*(left|right)\b(?!\s+(?:of|side|hand)\b)"
)


def later_turns(text: str, direction: Direction) -> list[float]:
    """The turns chained after the first one (radians), in order, in the sub-instruction's way sentences."""
    if direction.word not in ("left", "right"):
        return []
    low = _way_sentences(text).replace("go ahead and ", "")
    first = re.search(rf"\b{direction.word}\b", low)
    if first is None:
        return []
    return [
        (-1.0 if m.group(1) == "left" else 1.0) * math.pi / 2
        for m in _LATER_TURN_RE.finditer(low, first.end())
    ]


def _still_to_turn(direction: Direction | None, turns: list[float] | None) -> Direction | None:
    """The asked turn, or walking on once a step since the sub-instruction began has made it: a turn
    made is not made again ("turn right and stop at the sink" is one right turn, not a circle)."""
    if direction is None or direction.word == "straight" or not turns:
        return direction
    if any(angle_diff(t, direction.target) <= TURN_MADE for t in turns):
        return Direction(0.0, 0.6, "straight", False)
    return direction


def turn_chain(
    direction: Direction | None, turns: list[float] | None, text: str
) -> tuple[Direction, bool, bool] | None:
    """For turns chained in one sub-instruction ("turn right, then left into the bathroom", "turn left,
    turn right at the picture"): (the first asked turn no step has made yet, in order, or the last one
    when all are made; whether it is the last; whether all are made), None for a single turn. Only the
    last waits for a landmark."""
    if direction is None:
        return None
    asked = [direction.target, *later_turns(text, direction)]
    if len(asked) == 1:
        return None
    made = 0
    for t in turns or ():
        if made < len(asked) and angle_diff(t, asked[made]) <= TURN_MADE:
            made += 1
    target = asked[min(made, len(asked) - 1)]
    turn = Direction(target, 1.0, "left" if target < 0 else "right", direction.bare)
    return turn, made >= len(asked) - 1, made == len(asked)


def _is_bare(low: str) -> bool:
    """Only a turn: no landmark and nothing but turn / direction words."""
    filler = _TURN_VERBS | {
        "and",
        "then",
        "now",
        "a",
        "an",
        "the",
        "to",
        "your",
        "left",
        "right",
        "around",
        "back",
        "slightly",
        "slight",
        "sharp",
        "hard",
        "yourself",
        "immediately",
        "u-turn",
        "quick",
        "full",
        "it",  # "then it's a left"
        "is",
    }
    words = tokens(low)
    return bool(words) and all(w in filler for w in words)


ANOTHER = frozenset({"other", "another", "different", "second", "next"})


def names_another(room: str) -> bool:
    """ "The other bedroom", "another room", "the next room": a room of that kind but not the one the
    agent is in when the sub-instruction begins, so standing in one is no arrival."""
    return bool(set(tokens(room)[:1]) & ANOTHER)


_SEEING = frozenset({"is", "are", "be", "see", "notice", "there"})
_GOAL_WORDS = frozenset({"goal", "destination", "target", "aim", "finish", "end"})


def is_description(text: str) -> bool:
    """ "The beige television stand will be in front of you.", "There is a sofa on your left.": what the
    agent should see there, with no move asked (long instructions end and pace themselves with these)."""
    named = {w for m in text_landmarks(text) for w in tokens(m)}  # "stand" in "the TV stand" is no verb
    words = [w for w in tokens(text) if w not in named]
    return (
        bool(words)
        and not any(w in ACTION_FORMS for w in words)
        and bool(set(words) & _SEEING)
        and not set(words) & _GOAL_WORDS  # "your goal is the bathtub": that is the task
    )


_BETWEEN_RE = re.compile(r"\bbetween (.+?) and (.+?)(?=[,.;!?]|$|\s(?:on|with|near|in|facing|so|until)\b)")


def between(text: str) -> tuple[str, str] | None:
    """The two things a goal lies between ("stop between the bed and the wardrobe"), if any."""
    found = _BETWEEN_RE.search(text.lower())
    if found is None:
        return None
    a, b = (text_landmarks(part) for part in found.groups())
    return (a[-1], b[-1]) if a and b else None


def _nearest_sighting(cands: Sequence[Candidate], mark: str, similarity: Similarity) -> SeenObject | None:
    seen = [
        o
        for c in cands
        for o in c.objects
        if similarity(mark, o.name) >= HEAD_MATCH and colour_factor(mark, o.name) >= 1.0
    ]
    return min(seen, key=lambda o: o.distance, default=None)


def midpoint(cands: Sequence[Candidate], pair: tuple[str, str], similarity: Similarity) -> SeenObject | None:
    """The point halfway between the nearest sightings of both things, as a sighting from the agent; None
    unless both are in view."""
    a, b = (_nearest_sighting(cands, m, similarity) for m in pair)
    if a is None or b is None:
        return None
    x = (a.distance * math.sin(a.heading) + b.distance * math.sin(b.heading)) / 2
    y = (a.distance * math.cos(a.heading) + b.distance * math.cos(b.heading)) / 2
    return SeenObject(f"{pair[0]} and {pair[1]}", math.atan2(x, y), math.hypot(x, y))


LAST = 99  # "the last door": the farthest one in view
_ORDINALS = {"first": 1, "1st": 1, "second": 2, "2nd": 2, "third": 3, "3rd": 3, "fourth": 4, "4th": 4}
_ORDINAL_RE = re.compile(
    r"\b(first|1st|second|2nd|third|3rd|fourth|4th|last|final)\s+((?:[a-z-]+\s+){0,2})"
    r"(doors?|doorways?|openings?|entrances?|rooms?|bedrooms?|bathrooms?)\b"
    r"(?:\s+(?:on|to)\s+(?:the|your)\s+(left|right))?"
)
ORDINAL_WEIGHT = 4.0  # the counted doorway wins over any other doorway and a turn
ORDINAL_SIDE = math.radians(15), math.radians(125)  # a doorway "on the left": off to that side, not behind


@dataclass(frozen=True)
class Ordinal:
    """ "The second door on the left", "the last bedroom", "once you have passed the second door"."""

    n: int  # 1-based, or LAST
    side: str | None  # "left" or "right"; None: either
    room: str | None  # "bedroom" in "the second bedroom door"
    passing: bool  # a count of doorways to walk by, not one to take


def ordinal_doorway(text: str, direction: Direction | None) -> Ordinal | None:
    """The counted doorway a sub-instruction asks for, if any; its side from the phrase or the turn."""
    low = text.lower()
    found = _ORDINAL_RE.search(low)
    if found is None:
        return None
    word, before_noun, noun, side = found.groups()
    if not all(w in MODIFIERS or is_room(w) for w in before_noun.split()):
        return None  # "first enter the bedroom" is no counted bedroom
    n = _ORDINALS.get(word, LAST)
    nouns = [w for w in (*before_noun.split(), noun) if is_room(w)]
    if side is None and direction is not None and direction.word in ("left", "right"):
        side = direction.word
    passing = bool(set(tokens(low[: found.start()])[-4:]) & (_PASSING | {"passed"}))
    return Ordinal(n, side, nouns[0] if nouns else None, passing)


def _on_side(c: Candidate, side: str | None) -> bool:
    off = abs(c.heading)
    if not ORDINAL_SIDE[0] < off < ORDINAL_SIDE[1]:
        return side is None and off <= ORDINAL_SIDE[0]
    return side is None or (c.heading > 0) == (side == "right")


def ordinal_target(
    ordinal: Ordinal, cands: Sequence[Candidate], history: Sequence[str], similarity: Similarity
) -> tuple[list[int], int | None, int]:
    """(the doorway candidates on the asked side, nearest first; the counted one among them, or None when
    it is not in view yet; how many such doorways the walk since the sub-instruction began went by)."""

    def fits(room: str | None) -> bool:
        return room is not None and (ordinal.room is None or same_room(ordinal.room, room, similarity))

    passed = sum(1 for side, room in doorways_passed(history) if ordinal.side in (None, side) and fits(room))
    doors = sorted(
        (i for i, c in enumerate(cands) if fits(c.leads_to) and _on_side(c, ordinal.side)),
        key=lambda i: doorway_distance(cands[i]) or cands[i].distance,
    )
    if not doors or ordinal.passing:
        return doors, None, passed
    if ordinal.n == LAST:
        return doors, doors[-1], passed
    ahead = ordinal.n - passed  # the counted doorway is the ahead-th one still in front
    return doors, (doors[ahead - 1] if 1 <= ahead <= len(doors) else None), passed


def room_goals(text: str, marks: Iterable[str]) -> tuple[list[str], list[str], list[str]]:
    """(rooms to enter, rooms to leave, rooms merely mentioned) among the landmarks."""
    words = tokens(text)
    enter, leave, other = [], [], []
    for mark in marks:
        if not is_room(mark):
            continue
        first = tokens(mark)[:1]
        pos = next((i for i, w in enumerate(words) if first and w == first[0]), None)
        before = set(words[max(0, (pos or 0) - 3) : pos or 0]) if pos is not None else set()
        if pos is not None and set(words[max(0, pos - 5) : pos]) & _NEGATIONS:
            other.append(mark)  # "don't go into the bedroom": a room to keep out of, not the goal
        elif (
            before & {"exit", "exiting", "leave", "leaving", "outside"}
            or ("of" in before and "out" in before)
            or (pos is not None and "from" in words[max(0, pos - 2) : pos])  # "from the dining area, …"
        ):
            leave.append(mark)
        elif before & _ENTER_BEFORE or ("for" in before and (leave or before & _MAKE_FOR)):
            # "leave the bedroom for the hall", "head for the kitchen"
            enter.append(mark)
        else:
            other.append(mark)
    low = text.lower()
    go_in = _GO_IN_RE.search(low)
    if go_in and set(tokens(low[: go_in.start()])[-3:]) & _NEGATIONS:
        go_in = None  # "without going into it"
    if other and go_in:  # "the bathroom is on your right; go in", "walk into it"
        enter, other = enter + other[-1:], other[:-1]
    elif other and _LEAVE_IT_RE.search(low):  # "bedroom first: leave it through the door"
        leave, other = leave + other[-1:], other[:-1]
    return enter, leave, other


_PASSING = frozenset({"past", "passing", "pass", "beyond"})
_GO_IN_RE = re.compile(
    r"\b(?:go|head|step|walk|come|get|pop|hop|duck|move)\s+(?:on\s+)?(?:in|inside)\b(?!\s+(?:the|a|an)\b)"
    r"|\bin you (?:go|pop|hop|get)\b"  # "through the doorway is the lounge; in you go"
    r"|\b(?:enter|into|down|along|through|across|follow)\s+it\b"  # "the hallway's ahead, so go down it"
    r"|\b(?:go|head|walk|get)\s+(?:over\s+)?there\b"  # "the bathroom is down the hall; head there"
)
_LEAVE_IT_RE = re.compile(r"\b(?:leave|exit|leaving|exiting)\s+it\b|\bout of it\b")
# a landmark to walk by, not to reach: "head past the sofa", "walk by the piano" (not "stop by the sink",
# not "turn left by the lamp")
_PAST_RE = re.compile(
    r"\b(?:past|beyond|alongside)\b|\b(?:walk|go|head|move|pass|carry|keep)(?:ing)?(?: on)? by\b"
    r"|(?:^|[,;:]\s*|\b(?:and|then|you)\s+)pass(?:es|ing)?\b"  # "turn left, pass the mirror", "and pass it"
)


def walks_by(text: str, objects: Sequence[str]) -> bool:
    """The sub-instruction names things to walk by, with no stop ("head past the sofa", "pass the TV",
    "proceed with the bench on your right")."""
    low = text.lower()
    by = _PAST_RE.search(low) or (_SIDE_OF_PASSING_RE.search(low) and not _TURN_VERB_RE.search(low))
    return bool(objects) and bool(by) and not set(tokens(low)) & (STOP_WORDS | REACH_WORDS)


# "walk about six metres", "a few steps", "ten feet": a distance to walk
_NUMBERS = {
    "a": 1.0,
    "one": 1.0,
    "two": 2.0,
    "three": 3.0,
    "four": 4.0,
    "five": 5.0,
    "six": 6.0,
    "seven": 7.0,
    "eight": 8.0,
    "nine": 9.0,
    "ten": 10.0,
    "twelve": 12.0,
    "fifteen": 15.0,
    "twenty": 20.0,
    "a couple of": 2.0,
    "a few": 3.0,
    "several": 4.0,
}
_UNITS = {
    "metre": 1.0,
    "meter": 1.0,
    "m": 1.0,
    "foot": 0.3048,
    "feet": 0.3048,
    "yard": 0.9144,
    "step": 0.75,
    "pace": 0.75,
}
_DISTANCE_RE = re.compile(
    r"\b(\d+(?:\.\d+)?|a couple of|a few|several|a|one|two|three|four|five|six|seven|eight|nine|ten|twelve|fifteen|twenty)"
    r"\s*(metres|meters|metre|meter|m|feet|foot|yards|yard|steps|step|paces|pace)\b"
)
DISTANCE_SLACK = 0.75  # a waypoint step is about this coarse

# "to the end of the hall", "until it ends", "as far as you can": on until no way leads on ahead
_END_RE = re.compile(
    r"\b(?:to|till|until|at) the (?:very |far )?end\b|\buntil (?:it|the [a-z]+) ends\b|\bas far as (?:you|it) can\b"
    r"|\ball the way (?:down|along|up|to)\b"
)
END_CONE = math.radians(50)  # a way this close to straight ahead goes on
END_MIN = 1.0  # metres: a shorter free way is the end


def _onward(cands: Sequence[Candidate]) -> bool:
    """A way leads on ahead, in the same room."""
    return any(abs(c.heading) <= END_CONE and c.distance >= END_MIN and c.leads_to is None for c in cands)


def distance_asked(text: str) -> float | None:
    """The distance a clause asks to walk, in metres, or None ("about six metres" -> 6.0)."""
    m = _DISTANCE_RE.search(text.lower())
    if m is None:
        return None
    count = float(m.group(1)) if m.group(1)[0].isdigit() else _NUMBERS[m.group(1)]
    unit = m.group(2).rstrip("s") if m.group(2) not in ("m",) else "m"
    return count * _UNITS.get(unit, _UNITS.get(m.group(2), 1.0))


def rooms_passed(text: str, rooms: Iterable[str]) -> list[str]:
    """The rooms the text walks by, not into ("past the office", "pass the next bedroom")."""
    words = tokens(text)
    out = []
    for room in rooms:
        first = tokens(room)[:1]
        pos = next((i for i, w in enumerate(words) if first and w == first[0]), None)
        if pos is not None and set(words[max(0, pos - 3) : pos]) & _PASSING:
            out.append(room)
    return out


_ARRIVAL = frozenset({"enter", "entering", "into", "inside", "in", "to", "reach", "reaching"})


def _arrival(text: str, room: str) -> bool:
    """Whether the text only asks to be in `room` ("into the kitchen", "enter the hall"), not to cross it
    ("along the hallway", "through the dining room")."""
    words, first = tokens(text), tokens(room)[:1]
    pos = next((i for i, w in enumerate(words) if first and w == first[0]), None)
    if pos is None:
        return False
    before = set(words[max(0, pos - 3) : pos])
    return bool(before & _ARRIVAL) and not before & (_ENTER_BEFORE - _ARRIVAL)


def destinations(text: str, enter: Sequence[str]) -> list[str]:
    """The rooms of ``enter`` the text asks to end up in ("through the kitchen into the dining room": the
    dining room, not the kitchen it crosses on the way); all of them when none is an arrival ("down the
    hallway"). Of several arrivals the last is where the sub-instruction ends ("into the living room, then
    through the door to the dining area")."""
    return [m for m in enter if _arrival(text, m)][-1:] or list(enter)


def all_landmarks(sub_instruction: str, given: Iterable[str]) -> list[str]:
    """The given landmarks plus the nouns of the text, deduplicated by meaning, in order."""
    out: list[str] = []
    for mark in (*given, *text_landmarks(sub_instruction)):
        mark = mark.strip()
        if not mark:
            continue
        c = concepts(mark)
        dup = next((i for i, m in enumerate(out) if concepts(m).keys & c.keys or m == mark), None)
        if dup is None:
            out.append(mark)
        elif len(tokens(mark)) > len(tokens(out[dup])):
            out[dup] = mark  # keep the more specific phrasing ("red sofa" over "sofa")
    return out


_PART_RE = re.compile(r"^(?:an?\s+)?(.+?)\s+(\d+(?:\.\d+)?)\s*m\b")
BEYOND = "beyond it:"
# "turn right at the lamp", "take a left just after the sofa" (not "turn right and stop at the sink")
_DEFERRED_RE = re.compile(
    r"\b(?:left|right|around)\s+(?:(?!and\b|then\b)[a-z]+\s+)?(?:at|by|after|past|once|when|near)\b"
)
# the landmark first, then the turn: "when you reach the sofa, turn left", "at the lamp, hang a right"
_TURN_VERB = r"(?:turn|take|make|go|hang|hook|veer|bear|swing|it's a|it is a)\b"  # "…, it's a right"
_LEAD_TURN_RE = re.compile(
    r"^(?:and,? |then,? )?(?:just |right )?(?:when|once|as soon as|as|after|upon|at|by|on|past|beyond|beside"
    r"|near|next to)\b[^,;]*,"
    r"\s*(?:then\s+|just\s+)?(?:" + _TURN_VERB + r"|(?:left|right)\b)"  # "at the fridge, right, and …"
)

# the landmark named as the place of the turn: "the mirror is where you go left", "the painting is your
# cue to turn right"
_WHERE_TURN_RE = re.compile(
    r"(?:\b(?:is|are)|'s)\s+(?:where|when|your cue to|the cue to)\s+(?:you\s+)?(?:\w+\s+)?(?:head\b|"
    + _TURN_VERB
    + r")|^(?:and |then )?(?:the|a|an)\s+[^,;:.]+:\s*(?:then\s+)?"
    + _TURN_VERB
    + r"[^,;.]*?\b(?:left|right|around)\b"  # "the brown painting: go left there"
)


# ... said without the comma: "by the side table go right", "at the piano turn left"
_PLACE_TURN_RE = re.compile(
    r"^(?:and |then )?(?:at|by|near|beside)\s+(?:the|a|an)\s+[^,;.]*?\b"
    + _TURN_VERB
    + r"[^,;.]*?\b(?:left|right|around)\b"
)


# "turn right, then go through the door": the turn is made at once and the rest follows it
_TURN_FIRST_RE = re.compile(
    r"^(?:and,? |then,? |first,? |next,? |now,? )?(?:"
    + _TURN_VERB
    + r")[^,;.]*?\b(?:left|right|around)\b[^,;.]*?,"
    r"\s*(?:and\s+)?(?:then\s+)?(?!(?:turn|take|make|go|veer|bear)\b[^,;.]*\b(?:left|right)\b)[a-z]"
)


def turns_first(text: str) -> bool:
    """The sub-instruction opens with a turn and goes on to something else ("turn left, pass the hall
    table"): being at that landmark is where it ends, not where the turn is due."""
    return bool(_TURN_FIRST_RE.search(without_emphasis(text))) and not turns_at_landmark(text)


CARRIED = "goes with the next sub-instruction"


def hands_on_turn(
    text: str, marks: Sequence[str], direction: Direction | None, next_text: str | None
) -> bool:
    """A sub-instruction that is only a turn or a way on ("Turn right.", "Head straight ahead.") before one
    that names something ("Go through the doorway into the bedroom."): one step can make the turn and
    head for it, where a step for each walks twice the way."""
    return (
        not marks
        and direction is not None
        and (direction.bare or direction.word == "straight")
        and distance_asked(text) is None  # "walk ahead about three metres" is a walk of its own
        and next_text is not None
        and bool(read_sub_instruction(next_text).marks)
        and not is_description(next_text)
    )


def with_carried_turn(text: str, history: Sequence[str]) -> str:
    """``text`` with the turn the sub-instruction before handed on to it ("Turn right, then go through
    the doorway into the bedroom."), read from the stayed line just before this one began."""
    opened = next((i for i in range(len(history) - 1, -1, -1) if history[i].startswith(BEGAN)), None)
    if not opened or not history[opened - 1].startswith(STAYED):
        return text
    found = re.search(r"For '(.*)' this " + re.escape(CARRIED), history[opened - 1])
    if found is None:
        return text
    rest = re.sub(r"^(?:and then|and|then)\b,?\s*", "", text.strip(), flags=re.IGNORECASE)
    return f"{found.group(1).rstrip(' .,;')}, then {rest[:1].lower()}{rest[1:]}"


def turns_at_landmark(text: str) -> bool:
    """The turn is to be made at a landmark, not at once: "turn right at the lamp", "at the lamp, turn
    right", "when you reach the sofa, turn left"."""
    low = without_emphasis(text)
    return any(r.search(low) for r in (_DEFERRED_RE, _LEAD_TURN_RE, _WHERE_TURN_RE, _PLACE_TURN_RE))


DEFERRED_FACTOR = 0.2
ROOM_HINT_WEIGHT = 1.5  # objects typical of the room to enter, seen that way
ROOM_LEFT_PENALTY = 2.0  # a doorway back into a room the route left
TURN_MADE = math.radians(45)  # a step this close to the asked turn made it
TURN_TOLERANCE = math.radians(60)  # a candidate this close to the asked direction makes the turn
AT_RADIUS = 2.0  # a landmark this close to the agent is where it stands ("turn left at the lamp")
BLOCKED_AT_RADIUS = 3.0  # ...and this close along a way found blocked: the agent can get no nearer
DOORWAY_WEIGHT = 1.0
BEYOND_WEIGHT = 0.6  # a landmark seen past a candidate (by looking around) counts less than one in view
TRIED_PENALTY = 2.5  # for each backtrack that abandoned the way
STAY_IN_ROOM_PENALTY = 1.0  # a doorway out of the room while looking for where to stop
REMEMBERED_FACTOR = 0.7  # a doorway remembered from earlier counts a little less than one in view
REMEMBERED_NEAR_M = 2.0  # ...unless it is within a waypoint step back: the agent just went by it
VISITED_PENALTY = 1.0  # a loop back to a viewpoint already stood at, for each time it was
BLOCKED = "blocked:"
BLOCKED_PENALTY = 20.0  # a way the agent could not move along loses to any open one, whatever it shows


def _standing_at(
    cands: Iterable[Candidate], marks: list[str], similarity: Similarity, came: Step | None = None
) -> str | None:
    """The sub-instruction's last object landmark if some candidate sees it within AT_RADIUS of the agent
    (BLOCKED_AT_RADIUS along a way found blocked),
    or the last step walked up to it (it was described on the way taken and the walk left it that close:
    a painting on the wall ahead shows in no candidate's view once the agent stands at it)."""
    if not marks:
        return None
    goal = marks[-1]
    if came is not None and _walked_up_to(came, goal, similarity):
        return goal
    for c in cands:
        # along a way found blocked the agent gets no nearer: a little farther is as near as it can stand
        radius = BLOCKED_AT_RADIUS if BLOCKED in c.description.lower() else AT_RADIUS
        for o in c.objects:
            if o.distance <= radius and similarity(goal, o.name) >= 0.99 and colour_factor(goal, o.name) >= 1:
                return goal
    return None


def _walked_up_to(step: Step, goal: str, similarity: Similarity) -> bool:
    """Whether `step` ended within AT_RADIUS of `goal`, as described on the way it took."""
    return any(
        similarity(goal, name) >= 0.99
        and colour_factor(goal, name) >= 1
        and after_walking(distance, bearing, step.turn, step.metres) <= AT_RADIUS
        for name, distance, bearing in described_bearings(step.towards.split(BEYOND, 1)[0])
    )


_IN_ROOM_RE = re.compile(r"^\d+(?:\.\d+)? m [a-z ]+? in the ([a-z ]+)$")
RECENT_WALKS = 4  # the walks an overshoot is looked for in


def rooms_walked(history: Sequence[str]) -> list[str]:
    """The rooms the agent stood in or walked into on its last few walks (``RECENT_WALKS``), as their
    descriptions said: "2.0 m ahead in the hallway", or a doorway into one no farther than the walk."""
    out: list[str] = []
    for step in recent_steps(history, RECENT_WALKS):
        first = step.towards.split(BEYOND, 1)[0].split(";")[0].strip().lower()
        if (door := DOORWAY_RE.search(first)) and step.metres >= float(door.group(2)):
            out.append(door.group(1))
        elif inside := _IN_ROOM_RE.match(first):
            out.append(inside.group(1))
    return out


def described_names(text: str) -> list[tuple[str, float | None]]:
    """(name, metres) of each part of a description ("a white sofa 2.1 m ahead; a doorway into a
    kitchen 3.0 m slightly left" -> white sofa 2.1, kitchen 3.0)."""
    out: list[tuple[str, float | None]] = []
    for part in text.lower().split(";"):
        part = part.strip()
        m = DOORWAY_RE.search(part) or _PART_RE.match(part)
        if m:
            out.append((m.group(1).strip(), float(m.group(2))))
    return out


_BEARINGS = {"ahead": 0.0, "slightly left": -30.0, "slightly right": 30.0, "left": -90.0, "right": 90.0}
_BEARINGS |= {"behind left": -150.0, "behind right": 150.0, "behind": 180.0}
_BEARING_RE = re.compile(
    r"\d m (behind left|behind right|behind|slightly left|slightly right|left|right|ahead)\b"
)


def described_bearings(text: str) -> list[tuple[str, float, float]]:
    """(name, metres, bearing in radians clockwise-positive) of each part of a description that gives both
    ("a silver painting 3.9 m slightly left" -> silver painting, 3.9, -0.52); the words' middle angle."""
    out: list[tuple[str, float, float]] = []
    for part in text.lower().split(";"):
        named = described_names(part)
        word = _BEARING_RE.search(part)
        if named and named[0][1] is not None and word is not None:
            out.append((named[0][0], named[0][1], math.radians(_BEARINGS[word.group(1)])))
    return out


def after_walking(distance: float, bearing: float, turn: float, walked: float) -> float:
    """How far a thing seen `distance` m away at `bearing` is after turning by `turn` and walking `walked`
    m (law of cosines): "went 3.0 m towards … a painting 3.9 m ahead" leaves it about 0.9 m off."""
    c = math.cos(angle_diff(bearing, turn))
    return math.sqrt(max(0.0, distance * distance + walked * walked - 2 * distance * walked * c))


def doorway_distance(candidate: Candidate) -> float | None:
    """Metres to the doorway the candidate's description shows, or None when it shows none."""
    m = DOORWAY_RE.search(candidate.description.lower())
    return float(m.group(2)) if m else None


def waypoint_to(candidate: Candidate, heading: float, distance: float) -> float:
    """Distance from the candidate's waypoint to a point seen at (heading, distance) from the agent."""
    d = candidate.distance
    c = math.cos(angle_diff(heading, candidate.heading))
    return math.sqrt(max(0.0, distance * distance + d * d - 2 * distance * d * c))


# --------------------------------------------------------------------------------------------
# Scoring
# --------------------------------------------------------------------------------------------


@dataclass
class _Score:
    total: float = 0.0
    reasons: list[str] | None = None
    landmark: str | None = None  # best matched object landmark
    landmark_distance: float | None = None  # from the waypoint
    is_goal: bool = False  # the matched landmark is the sub-instruction's last (its goal)
    room_reached: bool = False
    room_distance: float | None = None
    evidence: float = 0.0  # the part of the total that something in the text or the views earned
    because: str | None = None  # the first reason that earned some

    def add(self, value: float, reason: str | None = None) -> None:
        """Adds to the total (and the reason to reasons, when kept); a positive value is also evidence, and
        the first such reason is `because`."""
        self.total += value
        if reason and value:
            (self.reasons if self.reasons is not None else []).append(reason)
        if reason and value > 0:
            self.evidence += value
            self.because = self.because or reason


@dataclass(frozen=True)
class _Asks:
    """What a sub-instruction asks a candidate to show or do, as _score weighs it."""

    objects: Sequence[str] = ()  # the object landmarks, the last the goal
    enter: Sequence[str] = ()
    leave: Sequence[str] = ()
    mention: Sequence[str] = ()
    direction: Direction | None = None
    back_penalty: float = 0.0
    doorway: bool = False
    left_rooms: Sequence[str] = ()  # rooms the route left, or passes by: not the way
    arrive: Sequence[str] = ()  # the rooms to arrive in, not only to pass through
    fresh: Sequence[str] = ()  # the "other" rooms asked for (names_another) not entered yet
    recent_rooms: Sequence[str] = ()  # rooms the last walks went through


def _score(c: Candidate, asks: _Asks, similarity: Similarity) -> _Score:
    """How well candidate ``c`` advances what the sub-instruction asks, in four parts added in this order
    (the first reason that earns something is the score's ``because``): the things it shows, what the
    agent's memory of the way says of it, the rooms it leads into or out of, and its direction."""
    s = _Score(reasons=[])
    _score_things(s, c, asks, similarity)
    remembered, close = _score_memory(s, c, asks, similarity)
    _score_rooms(s, c, asks, similarity)
    _score_way(s, c, asks, similarity, remembered, close)
    return s


def _score_things(s: _Score, c: Candidate, asks: _Asks, similarity: Similarity) -> None:
    """A doorway asked for, and the best match of an object landmark among what the candidate shows."""
    objects_marks, enter, doorway = list(asks.objects), list(asks.enter), asks.doorway
    named = not enter or any(same_room(m, c.leads_to, similarity) for m in enter)
    if doorway and c.leads_to is not None and named:
        # "go through the door": any doorway; "through the door into the bathroom": that room's only
        s.add(DOORWAY_WEIGHT, f"goes through a doorway into the {c.leads_to}")
    best = 0.0
    for k, mark in enumerate(objects_marks):
        weight = LANDMARK_WEIGHT * (1.0 if k == len(objects_marks) - 1 else 0.8)  # the last is the goal
        for o in c.objects:
            sim = similarity(mark, o.name)
            if sim <= 0 or colour_factor(mark, o.name) < 1.0:  # a green painting is not the brown one
                continue
            align = max(0.0, math.cos(angle_diff(o.heading, c.heading)))
            value = weight * sim * colour_factor(mark, o.name) * (0.3 + 0.7 * align)
            if value > best:
                best = value
                s.landmark = mark
                s.landmark_distance = waypoint_to(c, o.heading, o.distance)
                s.is_goal = k == len(objects_marks) - 1
    s.add(best, f"sees the {s.landmark}" if s.landmark else None)


def _score_memory(s: _Score, c: Candidate, asks: _Asks, similarity: Similarity) -> tuple[str | None, bool]:
    """What the notes on the candidate say: a landmark beyond it, a doorway seen before into a room asked
    for (returned, with whether it is a step back), where the agent has been, a way tried or blocked."""
    objects_marks, enter, mention = list(asks.objects), list(asks.enter), list(asks.mention)
    low = c.description.lower()
    if BEYOND in low:
        past = described_names(low.split(BEYOND, 1)[1])
        hits = [
            LANDMARK_WEIGHT * BEYOND_WEIGHT * similarity(m, n) * colour_factor(m, n)
            for m in objects_marks + enter
            for n, _ in past
        ]
        s.add(max(hits, default=0.0), "shows a landmark beyond it")
    found = next(
        (
            found
            for found in REMEMBERED_RE.finditer(low)
            if any(same_room(m, found.group(1), similarity) for m in enter + mention)
        ),
        None,
    )
    remembered = found.group(1) if found else None
    # a doorway a step back by the way walked is one the agent just went by: as good as one in view
    close = found is not None and found.group(2) is not None and float(found.group(2)) <= REMEMBERED_NEAR_M
    if remembered is not None:
        s.add(
            ROOM_TRANSITION_WEIGHT * (1.0 if close else REMEMBERED_FACTOR),
            f"heads for the doorway into the {remembered} seen before",
        )
    times = visits(low)
    if times:
        s.add(-VISITED_PENALTY * times, "goes back to where the agent has been")
    if BLOCKED in low:
        s.add(-BLOCKED_PENALTY, "was blocked when tried")
    elif times := tries(low):
        s.add(-TRIED_PENALTY * times, "was tried before")
    return remembered, close


def _score_rooms(s: _Score, c: Candidate, asks: _Asks, similarity: Similarity) -> None:
    """Rooms to enter (reached when one to arrive in), to leave, hinted at, left by the route, mentioned."""
    enter, leave, mention = list(asks.enter), list(asks.leave), list(asks.mention)
    left_rooms, arrive, fresh = asks.left_rooms, asks.arrive, asks.fresh
    for mark in enter:  # a room to pass through (not in ``arrive``) leads on, but is not reached
        if same_room(mark, c.leads_to, similarity):
            s.add(ROOM_TRANSITION_WEIGHT, f"leads into the {c.leads_to}")
            if mark in arrive:
                door = doorway_distance(c)
                s.room_distance = abs(door - c.distance) if door is not None else None
                s.room_reached = (door is None and c.distance <= 3.0) or (
                    door is not None and c.distance >= door - 0.5
                )
        elif c.leads_to is None and same_room(mark, c.room, similarity) and mark not in fresh:
            s.add(1.0, f"stays in the {c.room}")
            if mark in arrive:
                s.room_reached = True
                s.room_distance = 0.0
    for mark in leave:
        if c.leads_to is not None and not same_room(mark, c.leads_to, similarity):
            here = c.room is None or same_room(mark, c.room, similarity)
            s.add(ROOM_TRANSITION_WEIGHT if here else 2.0, f"leads out of the {mark} into the {c.leads_to}")
            s.room_reached |= not enter  # "out of the lounge into the hall": the hall must be reached
        elif c.room is not None and not same_room(mark, c.room, similarity):
            s.add(1.0, f"already out of the {mark}")
            s.room_reached |= not enter
    hint = max((_room_hint(c, mark) for mark in (*enter, *mention)), default=(0.0, ""))
    s.add(hint[0], hint[1])
    for mark in left_rooms:
        if same_room(mark, c.leads_to, similarity):
            s.add(-ROOM_LEFT_PENALTY, f"goes back into the {c.leads_to} the route left")
    for mark in mention:
        if same_room(mark, c.leads_to, similarity):
            s.add(ROOM_MENTION_WEIGHT, f"leads into the {c.leads_to}")
        elif same_room(mark, c.room, similarity):
            s.add(0.5)


def _score_way(
    s: _Score, c: Candidate, asks: _Asks, similarity: Similarity, remembered: str | None, close: bool
) -> None:
    """The direction asked, a way back shunned unless it returns to a room overshot, progress, ahead."""
    enter, mention, direction = list(asks.enter), list(asks.mention), asks.direction
    back_penalty, recent_rooms = asks.back_penalty, asks.recent_rooms
    if direction is not None:
        closeness = max(-1.0, 1.0 - angle_diff(c.heading, direction.target) / (math.pi / 2))
        s.add(
            DIRECTION_WEIGHT * direction.weight * closeness,
            f"matches '{direction.word}'" if closeness > 0.5 else None,
        )
    # a way back into the room the text asks for, which the last walks went through, is the way there:
    # the agent overshot it ("the hallway is behind me"); one it never stood in may be another of its kind
    asked = any(same_room(m, c.leads_to, similarity) for m in enter + mention)
    target = remembered or (c.leads_to if asked else None)
    overshot = close or (target is not None and any(same_room(target, r, similarity) for r in recent_rooms))
    if abs(c.heading) > BACK_ANGLE and (direction is None or direction.word != "around") and not overshot:
        s.add(-back_penalty)
    s.add(PROGRESS_WEIGHT * min(c.distance, 3.0) / 3.0)
    s.add(AHEAD_WEIGHT * math.cos(c.heading))  # keep going the way the agent faces when all else is equal


def asks_stop(text: str, marks: Iterable[str]) -> bool:
    """Whether the text asks to stop or reach something; a word of a landmark's name is no stop
    ("standing lamp")."""
    words = set(tokens(text)) - {w for m in marks for w in tokens(m)}
    return bool(words & (STOP_WORDS | REACH_WORDS)) or bool(_STOP_PHRASE_RE.search(text.lower()))


@dataclass(frozen=True)
class Reading:
    """What a sub-instruction names, as ``sort_marks`` sorts it, and whether it asks a stop."""

    marks: tuple[str, ...]
    enter: tuple[str, ...]
    leave: tuple[str, ...]
    mention: tuple[str, ...]
    things: tuple[str, ...]
    stop: bool


@lru_cache(maxsize=1024)
def read_sub_instruction(text: str) -> Reading:
    """The reading of a sub-instruction from its text alone; the next one is read at every step of the
    current one, so it is read once."""
    marks = all_landmarks(text, ())
    enter, leave, mention, things = sort_marks(text, marks)
    return Reading(
        tuple(marks), tuple(enter), tuple(leave), tuple(mention), tuple(things), asks_stop(text, marks)
    )


def _stop_ahead(request: NowRequest, similarity: Similarity) -> str | None:
    """The thing the next sub-instruction stops at, when it is within AT_RADIUS of the agent already."""
    if not request.next_sub_instruction:
        return None
    nxt = read_sub_instruction(request.next_sub_instruction)
    here = request.candidates[0].room
    if not nxt.stop or not nxt.things or any(not same_room(m, here, similarity) for m in nxt.enter):
        return None
    return _standing_at(request.candidates, list(nxt.things), similarity, last_step(request.history))


def _next_evidence(cands: Sequence[Candidate], text: str, similarity: Similarity) -> list[_Score]:
    """How well each candidate shows what ``text`` (the next sub-instruction) names: a thing in view or
    a doorway into a room it names. No direction (a turn is made where that sub-instruction begins), no
    "other" room (the one in sight is not it), and nothing for a way back to where the agent has been."""
    nxt = read_sub_instruction(text)
    things = list(nxt.things)
    rooms = [m for m in (*nxt.enter, *nxt.mention) if not names_another(m)]
    out = []
    for c in cands:
        s = _Score(reasons=[])
        if not visits(c.description.lower()):
            seen = _score(c, _Asks(objects=things), similarity)
            s.add(seen.evidence, seen.because)
            if any(same_room(m, c.leads_to, similarity) for m in rooms):
                s.add(ROOM_TRANSITION_WEIGHT, f"leads into the {c.leads_to}")
        out.append(s)
    return out


def _room_kinds(phrase: str) -> frozenset[str]:
    """The household rooms a room name means ("lounge" -> the living room sense, if WordNet has one)."""
    c = concepts(phrase)
    return frozenset(k[3:] for k in c.senses if k[3:] in lexicon().household_rooms)


@lru_cache(maxsize=4096)
def typical_rooms(name: str) -> frozenset[str]:
    """The household rooms a described thing suggests: where WordNet puts it or a kind of it (a stove is a
    kitchen appliance), or the room its compound name starts with ("bathroom sink", "office chair")."""
    lex = lexicon()
    c = concepts(name)
    if c.room:
        return frozenset()
    out = set()
    for key in c.keys | c.senses:
        if key.startswith("wn:"):
            out |= lex.rooms_holding(key[3:])
    for m in c.modifiers:
        if m[3:] in lex.household_rooms:
            out.add(m[3:])
    return frozenset(out)


def _room_hint(c: Candidate, room: str) -> tuple[float, str]:
    """(score, reason) for a candidate that shows objects typical of `room` while not yet leading into it
    ("a refrigerator ahead": the kitchen is that way)."""
    kinds = _room_kinds(room)
    if not kinds or (c.leads_to is not None and kinds & _room_kinds(c.leads_to)):
        return 0.0, ""
    if c.room is not None and kinds & _room_kinds(c.room):
        return 0.0, ""  # already in it
    best, why = 0.0, ""
    for o in c.objects:
        if kinds & typical_rooms(o.name):
            align = max(0.0, math.cos(angle_diff(o.heading, c.heading)))
            value = ROOM_HINT_WEIGHT * align / (1.0 + o.distance / 4.0)
            if value > best:
                best, why = value, f"shows a {o.name}, as {room}s have"
    return best, why


def last_room_named(history: Iterable[str]) -> str | None:
    """The room the route's sub-instructions so far last named to be in or go to ("in the dining room go
    around the table"), None when they named none."""
    for t in reversed(sub_instructions_begun(history)):
        entered, _, mentioned = room_goals(t, all_landmarks(t, ()))
        if entered or mentioned:
            return (entered or mentioned)[-1]
    return None


def rooms_left(history: Iterable[str], text: str) -> list[str]:
    """Rooms the route has said to leave (earlier sub-instructions in the history, and this one) that it
    does not enter again: look now should not walk back into them."""
    left: list[str] = []
    for t in (*sub_instructions_begun(history), text):
        entered, gone, _ = room_goals(t, all_landmarks(t, ()))
        left = [m for m in left if not any(same_room(m, e) for e in entered)]
        left += gone
    return left


def _reached_since_began(
    history: Sequence[str], goal: str, similarity: Similarity
) -> tuple[list[Step], int] | None:
    """(the walks since the sub-instruction began, the first that walked up to `goal`), or None."""
    since = steps_since_began(history)
    r = next((i for i, step in enumerate(since) if _walked_up_to(step, goal, similarity)), None)
    return None if r is None else (since, r)


TURN_SEARCH_STEPS = 2  # steps a turn at a landmark walks with the landmark in no view before it is let go
BARE_TURN_STEPS = 1  # steps a lone turn walks on, waiting for its way, before the next sub-goal leads
BARE_TURN_AHEAD = math.radians(35)  # waiting for the turn, a way this close to straight on keeps the line
TURN_MIN_DEG = 40.0  # a step that turned less kept its line: no turn (look now and the judge alike)


def _bare_turn_made(direction: Direction, c: Candidate) -> bool:
    """Whether taking ``c`` makes a lone turn: within TURN_TOLERANCE of it, and a slight turn no nearer
    than its own angle (a way straight on makes no slight left)."""
    return angle_diff(c.heading, direction.target) < min(TURN_TOLERANCE, abs(direction.target))


def _in_sight(cands: Sequence[Candidate], steps: Sequence[Step], mark: str, similarity: Similarity) -> bool:
    """Whether any candidate's view shows `mark`, or any of `steps` walked towards a view that did."""
    if any(
        similarity(mark, o.name) > 0 and colour_factor(mark, o.name) >= 1 for c in cands for o in c.objects
    ):
        return True
    return any(
        similarity(mark, name) > 0 and colour_factor(mark, name) >= 1
        for step in steps
        for name, _ in described_names(step.towards)
    )


def _goes_on(c: Candidate, came: Step | None) -> bool:
    """The way leads on: not to where the agent has been, nor back the way its last step `came` (at the
    start, with no step walked, a way behind is as good as any)."""
    low = c.description.lower()
    return (came is None or abs(c.heading) <= BACK_ANGLE) and not (
        visits(low) or tries(low) or BLOCKED in low
    )


def _ways_keeping_line(direction: Direction, cands: Sequence[Candidate]) -> list[int]:
    """The ways that keep the line while a turn waits for its way; not one a backtrack abandoned, nor one
    found blocked."""
    return [
        i
        for i, c in enumerate(cands)
        if _keeps_line(direction, c)
        and not (tries(c.description.lower()) or BLOCKED in c.description.lower())
    ]


def _keep_line(
    text: str, direction: Direction, cands: Sequence[Candidate], scores: Sequence[_Score], onward: list[int]
) -> NowAnswer:
    """The best of the ways that keep the line, while the asked turn waits for a way that makes it."""
    k = max(onward, key=lambda i: (round(scores[i].total, 9), -i))
    chosen = cands[k]
    return NowAnswer(
        thought=f"For '{text}' no way leads {direction.word} from here, so candidate {chosen.index} "
        f"({chosen.heading_word}, {chosen.distance:.1f} m) keeps the line until one does.",
        distance_m=DEFAULT_DISTANCE,
        choice=k,
        complete=False,
    )


def _keeps_line(direction: Direction, c: Candidate) -> bool:
    """A way that goes on while a lone turn waits for its way: near straight on or to the turn's side."""
    return abs(c.heading) <= BARE_TURN_AHEAD or (
        abs(c.heading) <= BACK_ANGLE and c.heading * direction.target > 0
    )


def _stay(thought: str) -> NowAnswer:
    """Done where the agent stands: no step, the sub-goal complete."""
    return NowAnswer(thought=thought, distance_m=0.0, choice=HERE, complete=True)


@dataclass
class _Reading:
    """What look now makes of one sub-instruction, its candidates and the history, built up rule by rule
    (decide_now): the landmarks by role, the way asked, and where the agent stands on the sub-goal."""

    request: NowRequest
    similarity: Similarity
    text: str
    marks: list[str]
    direction: Direction | None
    enter: list[str]
    leave: list[str]
    mention: list[str]
    objects: list[str]  # the object landmarks, the last the goal
    doorway: bool  # the text names a doorway, door or other structure
    back_penalty: float
    stop_like: bool
    at: str | None  # an object landmark within reach
    here: str | None  # the room the agent stands in
    doorways: list[str]  # the rooms the doorways walked through on this sub-goal led into
    fresh: list[str]  # "other" rooms asked for and not entered yet
    walked: float  # metres on this sub-goal
    asked: float | None  # metres the text asks to walk
    to_the_end: bool  # "to the end of the hall"
    # set by the turn rules
    opens_with_turn: bool = False
    last_turn: bool = True
    door_turn: bool = False
    counted: int | None = None  # the candidate through the doorway an ordinal counts

    @property
    def cands(self) -> Sequence[Candidate]:
        return self.request.candidates

    @property
    def lone_turn(self) -> bool:
        """ "turn left" and nothing else: no landmark, no room."""
        d = self.direction
        return d is not None and d.bare and d.word != "straight" and not self.marks


def _read(request: NowRequest, text: str, similarity: Similarity) -> _Reading:
    """The sub-instruction's landmarks, way and distances, and what the history says of this sub-goal."""
    cands, history = request.candidates, request.history
    marks = all_landmarks(text, request.landmarks)
    enter, leave, mention, objects = sort_marks(text, marks)
    went_back = any("went back" in h.lower() or "backtrack" in h.lower() for h in history[-1:])
    stop_like = asks_stop(text, marks)
    if stop_like and enter and objects and room_after(text, enter[-1], objects[-1]):
        stop_like = False  # "past the fridge until you reach the dining area": the room ends it
    here = cands[0].room
    # the doorways walked through on this sub-goal, and by the step that ended the one before ("turn
    # left" through the bedroom door, then "go into the other bedroom": that bedroom is the other one)
    walks = steps_since_began(history) or [s for s in [last_step(history)] if s]
    doorways = [found.group(1) for step in walks if (found := DOORWAY_RE.search(step.towards))]
    fresh = [m for m in enter if names_another(m) and not any(same_room(m, d, similarity) for d in doorways)]
    # "walk about six metres (down the corridor)": a distance to cover where no new room or stop decides
    room_or_stop = (objects and stop_like) or any(not same_room(m, here, similarity) for m in enter)
    asked = None if room_or_stop else distance_asked(text)
    # "to the end of the hall and into the bathroom": the room decides
    to_the_end = bool(_END_RE.search(text.lower())) and distance_asked(text) is None and not room_or_stop
    return _Reading(
        request=request,
        similarity=similarity,
        text=text,
        marks=marks,
        direction=direction_of(text),
        enter=enter,
        leave=leave,
        mention=mention,
        objects=objects,
        doorway=any(is_structure(m) for m in marks),
        back_penalty=BACK_PENALTY * (1.5 if went_back else 1.0),
        stop_like=stop_like,
        at=_standing_at(cands, objects, similarity, last_step(history)),
        here=here,
        doorways=doorways,
        fresh=fresh,
        walked=sum(step.metres for step in steps_since_began(history)),
        asked=asked,
        to_the_end=to_the_end,
    )


def _done_already(r: _Reading) -> NowAnswer | None:
    """Stays when what the sub-instruction asks is done where the agent stands, before any turn."""
    text, here, similarity = r.text, r.here, r.similarity
    nxt = r.request.next_sub_instruction
    if hands_on_turn(text, r.marks, r.direction, nxt):
        return _stay(
            f"For '{text}' this {CARRIED} ('{nxt}'): one step makes it on the way there, so it stays."
        )
    ahead = _stop_ahead(r.request, similarity)
    if ahead is not None and not r.stop_like and all(same_room(m, here, similarity) for m in r.enter):
        # "pass the TV cabinet. Stop in front of the bed.", the bed within reach already: a step for the
        # pass would only walk away from where the route ends
        return _stay(
            f"For '{text}' the next sub-instruction stops at the {ahead}, within {AT_RADIUS:.0f} m already, "
            "so it stays."
        )
    arrived = any(
        same_room(m, here, similarity) and _arrival(text, m) and m not in r.fresh
        for m in destinations(text, r.enter)
    )
    if arrived and not r.objects and not r.leave:
        # "go into the kitchen", already in the kitchen: done here; a step would only walk about in it
        # ("out of the hall into the kitchen" is a crossing: at the threshold the floor around the agent
        # may already be the kitchen's, and the step is what takes it through)
        return _stay(f"For '{text}' the agent already stands in the {here}, so it stays.")
    out_already = here is not None and not any(same_room(m, here, similarity) for m in r.leave)
    if r.leave and out_already and not (r.enter or r.objects or r.direction):
        # "head out of the bedroom", standing in the hall already: done here; a step would only carry
        # the agent on into whatever room lies ahead, past where the next sub-goal begins
        return _stay(
            f"For '{text}' the agent already stands in the {here}, out of the {r.leave[0]}, so it stays."
        )
    if r.to_the_end and r.walked > 0 and not _onward(r.cands):
        return _stay(
            f"For '{text}' no way leads on ahead in the {here or 'room'}: this is its end, so it stays."
        )
    if r.asked is not None and 0 < r.walked >= r.asked - DISTANCE_SLACK:
        return _stay(
            f"For '{text}' the agent has walked {r.walked:.1f} m of the {r.asked:.1f} m asked, so it stays."
        )
    return None


def _turn_rules(r: _Reading) -> NowAnswer | None:
    """A turn asked at a landmark, in a chain, after a doorway or still to make: the answer when the
    turn decides the step, else the way (r.direction) the scores should favour."""
    text, cands, history, similarity = r.text, r.cands, r.request.history, r.similarity
    chain = turn_chain(r.direction, turns_since_began(history), text)
    r.opens_with_turn = chain is None and turns_first(text)  # "turn left, then walk past the hall table"
    r.last_turn = chain is None or chain[1]
    if chain is not None:
        r.direction = chain[0]
    direction = r.direction
    turn_at = (
        direction is not None
        and direction.word != "straight"
        and not direction.side
        and bool(r.objects)
        and r.last_turn
        and turns_at_landmark(text)
    )
    if r.stop_like and r.at is not None and not turn_at:
        # "stop at the sofa", the sofa within reach: done here; any candidate would walk past it
        return _stay(
            f"For '{text}' the {r.at} is within {AT_RADIUS:.0f} m of where the agent stands, so it stays."
        )
    reached = _reached_since_began(history, r.objects[-1], similarity) if turn_at else None
    where = f"is within {AT_RADIUS:.0f} m"
    if reached is not None and direction is not None:
        since, k = reached
        if any(angle_diff(step.turn, direction.target) <= TURN_MADE for step in since[k:]):
            # "turn right at the painting": walked up to it, and a step from there made the turn
            return _stay(
                f"For '{text}' the {r.objects[-1]} was reached and the '{direction.word}' turn made since; "
                "it stays."
            )
        where = "was reached" if r.at is None else where
        r.at = r.at or r.objects[-1]  # reached, turn still to make: not deferred any longer
    if (
        r.at is not None
        and direction is not None
        and not direction.side
        and direction.word != "straight"
        and not r.opens_with_turn
    ):
        return _turn_due(r, direction, where)
    if turn_at and r.at is None and reached is None:
        since = steps_since_began(history)
        if len(since) >= TURN_SEARCH_STEPS and not _in_sight(cands, since, r.objects[-1], similarity):
            # "turn left at the piano", and no piano has shown in any view for that many steps: the
            # turn's place is not here; the next sub-instruction leads instead of a search for it
            return _stay(
                f"For '{text}' no {r.objects[-1]} has come into view in {len(since)} steps: the turn is let go "
                "here and the next sub-instruction leads."
            )
    if chain is None:
        direction = _still_to_turn(direction, turns_since_began(history))
    elif chain[2]:
        direction = Direction(0.0, 0.6, "straight", False)  # every chained turn made: walk on
    if direction is not None and r.objects and r.last_turn and turns_at_landmark(text):
        # "turn right at the painting" before the painting: the turn waits, the landmark leads
        direction = Direction(direction.target, direction.weight * DEFERRED_FACTOR, direction.word, False)
    # "once through the door, turn left": the turn comes after a doorway, which the way leads through first
    r.door_turn = (
        direction is not None
        and direction.word != "straight"
        and r.doorway
        and not (r.objects or r.enter or r.leave)
        and bool(_LEAD_TURN_RE.search(text.lower()))
    )
    if r.door_turn and direction is not None and not r.doorways:
        direction = Direction(direction.target, direction.weight * DEFERRED_FACTOR, direction.word, False)
    r.direction = direction
    return None


def _turn_due(r: _Reading, direction: Direction, where: str) -> NowAnswer:
    """ "turn left at the painting", the painting within reach: the turn is what is left to do (not "pass
    the lamp on your left": that names a side, and walking on past it does it); a way straight back is
    no turn unless the text asks for one, and a way found blocked none at all."""
    cands = r.cands
    free = [i for i, c in enumerate(cands) if BLOCKED not in c.description.lower()] or list(range(len(cands)))
    ways = [i for i in free if abs(cands[i].heading) <= BACK_ANGLE or direction.word == "around"]
    k = min(ways or free, key=lambda i: (angle_diff(cands[i].heading, direction.target), i))
    c = cands[k]
    turns = angle_diff(c.heading, direction.target) <= TURN_TOLERANCE
    return NowAnswer(
        thought=f"For '{r.text}' the {r.at} {where}, so the '{direction.word}' turn is due: "
        f"candidate {c.index} ({c.heading_word}, {c.distance:.1f} m)"
        + ("." if turns else f", though no way leads {direction.word} from here yet."),
        distance_m=0.0 if turns else DEFAULT_DISTANCE,
        choice=k,
        complete=turns,
    )


def _scores(r: _Reading) -> list[_Score]:
    """Every candidate's score for the sub-instruction, with the next one's evidence when nothing in
    view answers this one, and a penalty for leaving the room a stop lies in."""
    cands, history, similarity, here = r.cands, r.request.history, r.similarity, r.here
    passed = rooms_passed(r.text, r.mention)
    r.mention = [m for m in r.mention if m not in passed]
    away = [m for m in rooms_left(history, r.text) if not any(same_room(m, e) for e in r.enter + r.mention)]
    away += passed  # "down the hall, past the office": the office is not the way
    asks = _Asks(
        objects=r.objects,
        enter=r.enter,
        leave=r.leave,
        mention=r.mention,
        direction=r.direction,
        back_penalty=r.back_penalty,
        doorway=r.doorway,
        left_rooms=away,
        arrive=destinations(r.text, r.enter),
        fresh=r.fresh,
        recent_rooms=rooms_walked(history),
    )
    scores = [_score(c, asks, similarity) for c in cands]
    nxt = r.request.next_sub_instruction
    if nxt and not any(sc.evidence for sc in scores):
        # nothing in view answers this sub-instruction: what the next one names is the likelier way on
        # than the longest free one ("go through the door into the bedroom. Stop at the orange bed.")
        for sc, then in zip(scores, _next_evidence(cands, nxt, similarity), strict=True):
            if then.evidence:
                sc.add(
                    LOOKAHEAD_FACTOR * then.evidence, f"{then.because}, which the next sub-instruction names"
                )
    if (
        r.stop_like
        and r.objects
        and not (r.enter or r.leave or r.mention)
        and not _in_sight(cands, (), r.objects[-1], similarity)
        and ((named := last_room_named(history)) is None or same_room(named, here, similarity))
    ):
        # "stop in front of the lamp", the lamp nowhere in view: it is in the room the route has come to,
        # since a route tells a room change; a doorway out of it is not where to look
        for c, sc in zip(cands, scores, strict=True):
            if c.leads_to is not None and not same_room(c.leads_to, here, similarity):
                sc.add(-STAY_IN_ROOM_PENALTY, f"leaves the {here or 'room'}, which the text does not")
    return scores


def _between_rule(r: _Reading, scores: list[_Score]) -> NowAnswer | None:
    """ "stop between the bed and the wardrobe": the goal is the point halfway."""
    pair = between(r.text)
    mid = midpoint(r.cands, pair, r.similarity) if pair else None
    if mid is None:
        return None
    if r.stop_like and mid.distance <= REACH_RADIUS:
        return _stay(
            f"For '{r.text}' the agent stands {mid.distance:.1f} m from the middle of the {mid.name}, so it stays."
        )
    for c, sc in zip(r.cands, scores, strict=True):
        gap = waypoint_to(c, mid.heading, mid.distance)
        sc.add(LANDMARK_WEIGHT * max(0.0, 1.0 - gap / 4.0), f"heads between the {mid.name}")
        sc.landmark, sc.landmark_distance, sc.is_goal = mid.name, gap, True
    return None


def _ordinal_rule(r: _Reading, scores: list[_Score]) -> NowAnswer | None:
    """ "the second door on the left": the doorway counted is favoured, the others and the other side's
    are not; done once that many were walked by, when the text only passes them."""
    ordinal = ordinal_doorway(r.text, r.direction)
    if ordinal is None:
        return None
    doors, r.counted, passed = ordinal_target(ordinal, r.cands, r.request.history, r.similarity)
    if ordinal.passing and passed >= ordinal.n:
        return _stay(f"For '{r.text}' the agent has walked by {passed} such doorways, so it stays.")
    if r.counted is not None or ordinal.passing or passed < ordinal.n:
        for i in doors:  # an earlier doorway (or any, when counting those walked by) is not the one
            hit = i == r.counted
            scores[i].add(
                ORDINAL_WEIGHT if hit else -ORDINAL_WEIGHT,
                f"is the doorway counted ({passed} walked by)" if hit else "is not the doorway counted",
            )
        if ordinal.side is not None:  # nor is one on the other side
            for i, c in enumerate(r.cands):
                if c.leads_to is not None and _on_side(c, "left" if ordinal.side == "right" else "right"):
                    scores[i].add(-ORDINAL_WEIGHT, f"is not on the {ordinal.side}")
    return None


def _turn_further_on(r: _Reading, scores: list[_Score], k: int) -> NowAnswer | None:
    """A turn asked and no way making it from here: the agent keeps its line a few steps, then lets the
    turn go and the next sub-instruction leads, instead of searching for a way the waypoints may never show."""
    direction, cands, text = r.direction, r.cands, r.text
    if direction is None:
        return None
    since = steps_since_began(r.request.history)
    if (
        r.opens_with_turn
        and direction.word not in ("straight", "around")  # the turn not made yet
        and not _bare_turn_made(direction, cands[k])
        and not scores[k].evidence
        and len(since) < BARE_TURN_STEPS
        and (onward := _ways_keeping_line(direction, cands))
    ):
        # no way leads that way and nothing the rest names is in view: the turn is further on, as for a
        # lone turn, so the agent keeps its line a step before the rest of the sub-instruction leads
        return _keep_line(text, direction, cands, scores, onward)
    if r.lone_turn and not _bare_turn_made(direction, cands[k]):
        # "turn left" and no way leads left: the turn is further on ("down the hall. Turn left."), so the
        # agent keeps its line for BARE_TURN_STEPS steps
        kept_line = all(
            abs(step.turn) < math.radians(TURN_MIN_DEG) or step.turn * direction.target > 0 for step in since
        )
        if len(since) >= BARE_TURN_STEPS and kept_line:  # a step the other way is a turn missed: search on
            return _stay(
                f"For '{text}' no way has led {direction.word} since it began: the turn is let go here "
                "and the next sub-instruction leads."
            )
        onward = _ways_keeping_line(direction, cands)
        if onward:
            return _keep_line(text, direction, cands, scores, onward)
    return None


def _step(r: _Reading, scores: list[_Score], k: int) -> NowAnswer:
    """The step to candidate k: how far the goal lies beyond it, and whether it completes the sub-goal."""
    text, chosen, s = r.text, r.cands[k], scores[k]
    enter, leave, objects, direction = r.enter, r.leave, r.objects, r.direction
    if s.landmark is not None and s.landmark_distance is not None and s.is_goal:
        distance = s.landmark_distance  # an earlier landmark on the way says nothing of the goal's distance
    elif enter and s.room_reached and s.room_distance is not None:
        distance = s.room_distance
    elif enter and s.room_reached:
        distance = 0.0 if chosen.leads_to is None else max(0.0, chosen.distance)
    else:
        distance = DEFAULT_DISTANCE

    complete, why_done = False, ""
    walk_on = s.landmark is None and not (enter or leave) and r.asked is None and r.counted is None
    passing = walks_by(text, objects) and not (enter or leave) and r.asked is None and r.counted is None
    if passing and (walk_on or r.at is not None) and not _goes_on(chosen, came=last_step(r.request.history)):
        # "head past the fridge", beside it already or none in view, and the best way turns back or
        # loops: the pass is done here (a step back walks away from it), and the next sub-goal leads
        seen = (
            f"the {r.at} is within {AT_RADIUS:.0f} m" if r.at is not None else f"no {objects[-1]} is in view"
        )
        return _stay(
            f"For '{text}' {seen} and no way leads on, so it stays and the next sub-instruction leads."
        )
    if walk_on and passing:
        # "pass the bookshelf", none in view: walking on is all it asks; a search only adds path
        complete, why_done = True, f"no {objects[-1]} in view, so it walks on"
    elif objects and s.landmark is not None and r.stop_like:
        complete = s.is_goal and distance <= REACH_RADIUS
    elif objects and r.at is not None and not enter:
        complete, distance = True, 0.0  # "walk past the sofa", the sofa within reach
    elif r.to_the_end:
        complete = False  # until no way leads on (_done_already)
    elif r.asked is not None:
        complete = r.walked + chosen.distance >= r.asked - DISTANCE_SLACK
        distance = max(0.0, r.asked - r.walked - chosen.distance)
    elif (enter or leave) and not (objects and r.stop_like):
        # "walk past the bed into the bathroom": the room is the goal, the bed only on the way
        complete = s.room_reached
    elif r.counted == k and not objects:
        door = doorway_distance(chosen)
        complete = door is None or chosen.distance >= door - 0.5  # this step goes through it
    elif direction is None and not (r.marks or enter or leave):
        complete = True  # nothing to find or turn ("Proceed."): one step does it
    elif r.door_turn and direction is not None:
        complete = bool(r.doorways) and angle_diff(chosen.heading, direction.target) <= TURN_MADE
    elif r.lone_turn:
        complete = _bare_turn_made(direction, chosen)
    elif direction is not None and (direction.bare or not (r.marks or enter or leave)):
        # a turn with nothing else to find ("turn all the way around"): done once the choice makes it
        complete = angle_diff(chosen.heading, direction.target) <= math.radians(45)

    reasons = [r_ for r_ in (s.reasons or []) if r_] + ([why_done] if complete and why_done else [])
    why = ", ".join(reasons) if reasons else "nothing in the text matches, so it keeps the longest free way"
    thought = (
        f"For '{text}' candidate {chosen.index} ({chosen.heading_word}, {chosen.distance:.1f} m) {why}"
        f"; about {distance:.1f} m to the goal{', which this reaches' if complete else ''}."
    )
    return NowAnswer(thought=thought, distance_m=round(float(distance), 2), choice=k, complete=complete)


def decide_now(request: NowRequest, similarity: Similarity = lexical_similarity) -> NowAnswer:
    """Choose the candidate that best advances ``request.sub_instruction``; SchemaError without candidates.

    The rules run in order, each free to answer: what is done already, the turns, then the candidates'
    scores (a point between two landmarks, a counted doorway), a turn further on, and the step."""
    if not request.candidates:
        raise SchemaError("there are no candidates to choose from")
    text = with_carried_turn(request.sub_instruction, request.history)
    if is_description(text):
        return _stay(f"'{text}' says what the agent should see and asks no move, so it stays.")
    r = _read(request, text, similarity)
    answer = _done_already(r) or _turn_rules(r)
    if answer is not None:
        return answer
    scores = _scores(r)
    answer = _between_rule(r, scores) or _ordinal_rule(r, scores)
    if answer is not None:
        return answer
    k = max(range(len(r.cands)), key=lambda i: (round(scores[i].total, 9), -i))
    return _turn_further_on(r, scores, k) or _step(r, scores, k)

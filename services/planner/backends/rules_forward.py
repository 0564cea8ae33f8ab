"""Rules "look forward" backend: split a navigation instruction into atomic sub-instructions, offline.

Three-Step Nav's look-forward stage turns an instruction into an ordered list of sub-instructions, each a
complete clause with at least one action and the landmarks that ground it. This backend does it with a
small deterministic grammar, no model and no lookups:

1. Tokens are the whitespace-separated words of the instruction (punctuation stays attached), so every
   sub-instruction is a run of the instruction's own words.
2. Sentences end at ``.``, ``!``, ``?`` and ``;``.
3. Inside a sentence a new clause starts
   - before a coordinator ("and", "but", "or", "then", "so", "and then") that introduces an imperative
     action verb (``CLAUSE_VERBS``), allowing a few adverbs in between ("and then immediately turn"),
     once the clause so far already holds an action;
   - after a comma / colon / dash when what follows (after coordinators and adverbs) is an action verb.
   Prepositional and temporal connectives ("past", "between", "through", "until", "before", "once") do not
   split: "go between the chairs", "walk past the couch" and "keep walking until you reach the door" are one
   action each (the FG-R2R tune part keeps "until" clauses with their verb; ``_SPLIT_SUBORDINATORS`` is the
   switch, empty).
4. Short fragments stay attached:
   - a bare orientation ("turn left", "walk straight", "turn around", "go upstairs", "stop") is not split
     from the action it is chained to ("turn left and go down the hall" is one sub-instruction), unless a
     lead clause anchors it ("Once at the top, turn left | and walk ...");
   - a sentence-initial lead clause ("Once in the hallway, ...", "After exiting the bedroom, ...", "At the
     end, ...", or any verbless one) joins the clause after it;
   - any other clause without an action verb (``VERBS`` and their inflections, no tagger) joins the
     previous one, so every sub-instruction holds an action, unless the whole instruction holds none: then
     it is one sub-instruction. A move said without its verb, at a sentence's start or after a comma,
     counts as the action ("Left into the bedroom", "…, then straight on into the hall", "Out of the
     bedroom": ``_opens_move``), the way people write in a hurry; it opens no new clause inside a
     sentence ("walk past the table, through the door" stays one, as FG-R2R's annotators keep it).
   - a verb none of the lists names still acts when a particle of motion follows it ("carry on into the
     hall", "nip past the bed": ``_unknown_verb``), unless it is a thing, an adverb, a function word or
     a form of a listed verb ("the sofa on your left", "slowly through", "walking past").
5. At most ``MAX_SUB_INSTRUCTIONS`` (40) sub-instructions: the tail beyond is merged into the last one.
6. A first sentence that only says where the agent starts ("You start in the kitchen.", "You are
   standing in the bedroom next to the bed.", RxR's usual opening) is no sub-instruction: it asks for
   nothing to do, and as a sub-goal it would cost a step in no particular direction (merged into the
   first action's sub-instruction, it is cut from it). The instruction the other stages see keeps it;
   "You are now in the bedroom." later on is a check and stays.

Everything is a single left-to-right pass over the tokens (linear time).

Landmarks come from ``vocabulary.py``: room and object nouns, longest (multi-word) match first, with up to
two preceding modifiers kept ("the big white table" -> "big white table"), in order, deduplicated.

``python -m tsnav.services.planner.backends.rules_forward`` reads instructions from stdin, one per line, and
prints one JSON object per line: ``{"sub_instructions": [{"text": ..., "landmarks": [...]}, ...]}`` (an
empty line gives ``{"sub_instructions": []}`` so the line counts stay aligned).
"""

from __future__ import annotations

import json
import re
import sys
from dataclasses import dataclass

from tsnav.services.planner.backends.vocabulary import (
    MODIFIERS,
    ROOMS,
    STRUCTURE,
    match_at,
    matches,
    singular,
)

MAX_SUB_INSTRUCTIONS = 40

# Navigation action verbs (base forms). Inflections are derived below for "does this clause act?".
VERBS: frozenset[str] = frozenset(
    [
        "walk",
        "go",
        "turn",
        "head",
        "exit",
        "enter",
        "stop",
        "wait",
        "continue",
        "proceed",
        "take",
        "make",
        "climb",
        "descend",
        "pass",
        "follow",
        "move",
        "step",
        "cross",
        "leave",
        "keep",
        "stand",
        "travel",
        "veer",
        "bear",
        "look",
        "face",
        "reach",
        "get",
        "come",
        "start",
        "begin",
        "head",
        "stay",
        "curve",
        "loop",
        "hang",
        "pause",
        "remain",
        "arrive",
        "approach",
        "ascend",
        "navigate",
        "jog",
        "run",
        "traverse",
        "return",
        "locate",
        "find",
        "pivot",
        "rotate",
        "spin",
        # casual ones people use
        "hop",
        "pop",
        "swing",
        "scoot",
        "wander",
        "stroll",
        "amble",
        "duck",
        "park",
        "settle",
        "hook",
        "cut",
        "finish",
        "halt",
    ]
)

# Verbs that may open a new clause right after "and" / a comma (imperatives people chain).
# Goal verbs ("reach", "find", "arrive") rarely start one, so they are left out.
CLAUSE_VERBS: frozenset[str] = VERBS - {"arrive", "come", "find", "get", "locate", "loop", "reach"}

COORDINATORS = frozenset({"and", "but", "or", "then", "so", "&"})
ADVERBS = frozenset(
    [
        "then",
        "immediately",
        "now",
        "just",
        "also",
        "again",
        "finally",
        "carefully",
        "slowly",
        "quickly",
        "simply",
        "next",
        "straight",
        "afterwards",
        "first",
        "please",
    ]
)
SUBORDINATORS = frozenset({"until", "once", "when", "after", "before", "till", "til", "whenever", "where"})
SUBJECTS = frozenset({"you", "you're", "you've", "it", "there", "we", "i"})

_SENT_END = re.compile(r"[.!?;]+[\"')\]]*$")
_CLAUSE_PUNCT = re.compile(r"[,:]+[\"')\]]*$|^[-–—]+$")
# nouns that place a landmark rather than name one ("the sink by the far wall", "the lamp in the corner")
FRAME_NOUNS = frozenset({"wall", "corner", "floor", "ceiling"})
# what holds a thing and gives it its look: "the plant in the blue pot" is a blue plant, not a pot
HOLDERS = frozenset({"pot", "planter", "vase"})
_CORE = re.compile(r"^[^a-z0-9']+|[^a-z0-9']+$")
_POSSESSIVE = re.compile(r"['\u2019]s?$")  # "the bed's foot", "the kids' room": the owner is the landmark


def _inflect(base: str) -> set[str]:
    forms = {base, base + "s", base + "ed", base + "ing"}
    if base.endswith("e"):
        forms |= {base + "d", base[:-1] + "ing"}
    if re.fullmatch(r"[^aeiou]*[aeiou][^aeiouwy]", base):  # stop -> stopped, stopping
        forms |= {base + base[-1] + "ed", base + base[-1] + "ing"}
    return forms


_IRREGULAR_FORMS = {
    "went",
    "gone",
    "took",
    "taken",
    "made",
    "left",
    "kept",
    "stood",
    "got",
    "gotten",
    "came",
    "began",
    "begun",
    "ran",
    "found",
    "wound",
    "goes",
    "done",  # "you're done by the sink": where the route ends
}
ACTION_FORMS: frozenset[str] = frozenset(
    {f for v in VERBS for f in _inflect(v)} | (_IRREGULAR_FORMS - {"left"})
)


@dataclass(frozen=True)
class SubInstruction:
    text: str
    landmarks: tuple[str, ...]


@dataclass(frozen=True)
class _Tok:
    raw: str
    core: str  # lower case, surrounding punctuation stripped
    sent_end: bool
    clause_punct: bool


_GLUED = re.compile(r"([A-Za-z])([.!?;,])([A-Za-z])")


def _tokens(text: str) -> list[_Tok]:
    out = []
    # "turn.Go" / "paintings,walk": a missing space after punctuation (the word tokens are unchanged).
    for raw in _GLUED.sub(r"\1\2 \3", text).split():
        low = raw.lower()
        out.append(
            _Tok(
                raw=raw,
                core=_CORE.sub("", low),
                sent_end=bool(_SENT_END.search(low)),
                clause_punct=bool(_CLAUSE_PUNCT.search(low)),
            )
        )
    return out


def _skip_adverbs(toks: list[_Tok], j: int, end: int) -> int:
    while j < end and (toks[j].core in ADVERBS or toks[j].core in COORDINATORS):
        j += 1
    return j


def _opens_action(toks: list[_Tok], j: int, end: int) -> bool:
    """Does an imperative action verb start at ``j`` (after coordinators / adverbs), or one said to "you"
    with a modal ("and you'll stop by the sink", "and you wanna stop in front of the TV")?"""
    j = _skip_adverbs(toks, j, end)
    if j < end and toks[j].core in ("you", "you'll"):
        k = j + 1
        while k < end and toks[k].core in MODALS:
            k += 1
        if k > j + 1 or toks[j].core == "you'll":  # a bare "you" is a subject with no modal: no imperative
            j = k
    return j < end and (toks[j].core in CLAUSE_VERBS or _unknown_verb(toks, j, end))


MODALS = frozenset({"will", "should", "want", "to", "wanna", "need", "have", "gotta", "can", "must", "just"})


# a move said without its verb, as people write in a hurry: "Left into the bedroom", "straight on
# into the hall", "down past the bed to the bathroom", "through the door"
MOVE_HEADS = frozenset(
    {"left", "right", "straight", "down", "up", "through", "into", "past", "along", "across", "off"}
)
ON_WHERE = frozenset({"into", "through", "past", "down", "along", "across", "to", "towards", "toward"})
MOVE_PARTICLES = frozenset(
    {
        "into",
        "through",
        "past",
        "down",
        "along",
        "across",
        "out",
        "onto",
        "on",
        "to",
        "towards",
        "toward",
        "the",
    }
)


# what follows a verb of motion that no list here names: "carry on into the hall", "nip through the door"
VERB_PARTICLES = frozenset(
    {
        "on",
        "into",
        "through",
        "past",
        "down",
        "up",
        "along",
        "across",
        "out",
        "over",
        "round",
        "around",
        "off",
    }
)
# words that open a clause and are no verb: "once through the door", "this way into the hall"
_FUNCTION_WORDS = """a an the this that these those your my its their his her which who what where here there way
    back all both each every some any no not with without from at by in of for as is are be been being was
    were will would should can could may might must do does did has have had once also further farther
    again inside outside upstairs downstairs ahead forward forwards onward onwards halfway partway right
    left straight about almost nearly just only even still yet"""
_NOT_VERBS = (
    COORDINATORS
    | ADVERBS
    | SUBORDINATORS
    | SUBJECTS
    | MOVE_HEADS
    | MOVE_PARTICLES
    | VERB_PARTICLES
    | frozenset(_FUNCTION_WORDS.split())
)


def _unknown_verb(toks: list[_Tok], j: int, end: int) -> bool:
    """A word none of these lists names, followed by a particle of motion, read as the imperative it is
    ("carry on", "nip into", "shuffle past"): people's verbs outnumber any list, their grammar does not."""
    k = j + 2 if j + 2 < end and toks[j + 1].core == "straight" else j + 1  # "carry straight through"
    if k >= end or toks[j].clause_punct:
        return False
    word = toks[j].core
    reflexive = toks[k].core == "yourself"  # "plant yourself by the desk": a verb, though "plant" is a thing
    return (
        (toks[k].core in VERB_PARTICLES or reflexive)
        and word.isalpha()
        and len(word) > 2
        and not word.endswith(("ly", "ing", "ed"))  # "slowly", "going past": no imperative
        and word not in _NOT_VERBS
        and word not in ACTION_FORMS  # a verb the lists name already opens a clause only where it may
        and word not in MODIFIERS
        and (reflexive or match_at([singular(word)], 0) is None)  # "the sofa on your left": a thing
    )


def _opens_move(toks: list[_Tok], j: int, end: int) -> bool:
    """Does a move start at ``j`` (after coordinators and adverbs, "straight" kept): said without its verb,
    or with a verb the lists lack?"""
    while (
        j < end and toks[j].core != "straight" and (toks[j].core in ADVERBS or toks[j].core in COORDINATORS)
    ):
        j += 1
    if (
        j < end
        and toks[j].core in ("left", "right")
        and (j == 0 or toks[j - 1].sent_end)
        and (j + 1 == end or toks[j].clause_punct or toks[j].sent_end or toks[j + 1].core in ADVERBS)
        and not (j + 1 < len(toks) and toks[j + 1].core == "so")  # "Right, so head out …": a filler
    ):
        return True  # "Left, and off down the hall.", "Right first, then left by the table."
    if j + 1 >= end or toks[j].clause_punct:
        return False
    head, then = toks[j].core, toks[j + 1].core
    moves = (head in MOVE_HEADS and then in MOVE_PARTICLES) or (head == "out" and then == "of")
    moves |= head in ("left", "right") and then == "again"  # "Right again, and left by the picture."
    moves |= head in ("it's", "its") and then == "a" and j + 2 < end and toks[j + 2].core in ("left", "right")
    moves |= head == "on" and then in ON_WHERE  # "On into the kitchen, and wait by the sink."
    return moves or _unknown_verb(toks, j, end)


def _opens_subclause(toks: list[_Tok], j: int, end: int) -> bool:
    """'until you reach ...', 'once at the top', 'after passing ...': a temporal clause starts at j."""
    if j >= end or toks[j].core not in SUBORDINATORS:
        return False
    k = j + 1
    if k < end and toks[k].core in SUBJECTS:
        return True
    return k < end and toks[k].core in ACTION_FORMS


def _has_action(toks: list[_Tok], a: int, b: int) -> bool:
    return any(toks[k].core in ACTION_FORMS for k in range(a, b)) or _opens_move(toks, a, b)


def _opens_turn(toks: list[_Tok], j: int, end: int) -> bool:
    """Does a side word open the clause at ``j`` (after coordinators and adverbs): "then left into …"?"""
    j = _skip_adverbs(toks, j, end)
    return j < end and toks[j].core in ("left", "right")


def _clause_starts(toks: list[_Tok], a: int, b: int) -> list[int]:
    """Start indices of the clauses in the sentence ``toks[a:b]`` (always includes ``a``)."""
    starts = [a]
    seen_action = toks[a].core in ACTION_FORMS or _opens_move(toks, a, b)
    for i in range(a + 1, b):
        t, prev = toks[i], toks[i - 1]
        split = False
        after_comma = prev.clause_punct or (i >= 2 and toks[i - 2].clause_punct)
        if after_comma and t.core in LEAD_SUBORDINATORS and prev.core in COORDINATORS:
            # "walk down the hall and, once you spot the mirror, carry on past it", "…the sofa, and once
            # you spot the TV, stop": the lead goes with the clause after it (the split is at the
            # coordinator, so no clause ends in "and")
            split = seen_action and _opens_subclause(toks, i, b)
            if split:
                starts.append(i - 1)
                seen_action = False
                continue
        if prev.clause_punct:
            # "…, then through the dining area to the lounge": a verbless move after a clause that acted
            split = _opens_action(toks, i, b) or (
                seen_action
                and (t.core == "then" or (t.core == "and" and _opens_turn(toks, i, b)))
                and _opens_move(toks, i, b)
            )  # "walk down the hall, and left into the bedroom": a second move
        elif t.core in COORDINATORS and prev.core not in COORDINATORS:
            split = seen_action and _opens_action(toks, i, b)
        elif t.core in SUBORDINATORS:
            split = seen_action and _opens_subclause(toks, i, b) and t.core in _SPLIT_SUBORDINATORS
        if split:
            starts.append(i)
            seen_action = t.core not in SUBORDINATORS  # a clause split off opens with its action
        if t.core in ACTION_FORMS:
            seen_action = True
    # A bare orientation ("turn left", "walk straight", "make a right") stays with the action it is chained to.
    # ... unless a lead clause ("Once at the top, turn left | and walk ...") already anchors it.
    kept = [starts[0]]
    for k in range(1, len(starts)):
        after_lead = (
            len(kept) == 2
            and _is_lead(toks, kept[0], kept[1])
            and any(t.core not in ADVERBS for t in toks[kept[0] : kept[1]])
        )
        if not after_lead and _is_orientation(toks, kept[-1], starts[k]):
            continue
        kept.append(starts[k])
    return kept


PLACE_LEADS = frozenset({"past", "beyond"})
NEGATIONS = frozenset({"don't", "dont", "never", "avoid"})


def _is_negated(toks: list[_Tok], a: int, b: int) -> bool:
    """A clause that says what not to do ("don't go into the bedroom", "do not take the stairs")."""
    words = [t.core for t in toks[a:b]]
    while words and (words[0] in COORDINATORS or words[0] in ADVERBS):
        words.pop(0)
    negative = bool(words) and (words[0] in NEGATIONS or words[:2] == ["do", "not"])
    return negative and not {"instead", "rather", "but"} & set(words)  # "…, instead go through …" acts


def _is_lead(toks: list[_Tok], a: int, b: int) -> bool:
    """A clause that belongs to the next one: verbless, "Once ..., " / "After ..., ", or where the next one
    happens ("Just past the fridge, turn right")."""
    if not _has_action(toks, a, b):
        return True
    head = _skip_adverbs(toks, a, b)
    if head == b or not toks[b - 1].clause_punct:
        return False
    if toks[head].core in PLACE_LEADS:  # "Just past the fridge, | turn right"
        return not any(toks[k].core in ACTION_FORMS for k in range(a, b))
    return toks[head].core in LEAD_SUBORDINATORS  # "Once …, ", "…, and, once you spot the mirror, | carry on"


ORIENT_VERBS = frozenset(
    [
        "turn",
        "head",
        "go",
        "walk",
        "continue",
        "proceed",
        "veer",
        "bear",
        "move",
        "keep",
        "pivot",
        "rotate",
        "spin",
        "step",
        "look",
        "stop",
    ]
)
ORIENT_WORDS = frozenset(
    [
        "left",
        "right",
        "around",
        "slightly",
        "slight",
        "straight",
        "sharp",
        "hard",
        "a",
        "an",
        "the",
        "immediately",
        "ahead",
        "forward",
        "back",
        "u-turn",
        "u",
        "quick",
        "full",
        "little",
        "bit",
        "then",
        "and",
        "yourself",
        "again",
        "upstairs",
        "downstairs",
        "outside",
        "inside",
        "backwards",
    ]
)


def _is_orientation(toks: list[_Tok], a: int, b: int) -> bool:
    """Is ``toks[a:b]`` only a verb plus direction words ("turn slightly left", "take a right")?"""
    words = [t.core for t in toks[a:b] if t.core]
    while words and (words[0] in COORDINATORS or words[0] in ADVERBS):
        words.pop(0)
    return bool(words) and words[0] in ORIENT_VERBS and all(w in ORIENT_WORDS for w in words[1:])


_SPLIT_SUBORDINATORS: frozenset[str] = frozenset()  # tune scores: "keep walking until you reach X" is one
LEAD_SUBORDINATORS = frozenset(
    {"once", "when", "after", "before", "as", "if", "upon", "at", "whenever", "while"}
)


def _spans(toks: list[_Tok]) -> list[tuple[int, int]]:
    """Clause spans over the whole token list, verbless clauses merged, capped."""
    spans: list[tuple[int, int, bool]] = []  # (start, end, first clause of its sentence)
    a = 0
    n = len(toks)
    for i in range(n):
        if toks[i].sent_end or i == n - 1:
            starts = _clause_starts(toks, a, i + 1)
            ends = [*starts[1:], i + 1]
            for k, (s, e) in enumerate(zip(starts, ends, strict=True)):
                opens = _skip_adverbs(toks, s, e)
                mid_lead = k > 0 and opens > s and opens < e and toks[opens].core in LEAD_SUBORDINATORS
                spans.append((s, e, (k == 0 and len(starts) > 1) or (mid_lead and k + 1 < len(starts))))
            a = i + 1
    merged: list[tuple[int, int]] = []
    pending: tuple[int, int] | None = None  # lead clause that waits for the next one
    for s, e, lead in spans:
        # a verbless move of its own ("Left into the bedroom", "…, then straight on into the hall"), read
        # before a verbless clause waiting is put in front of it
        moves = any(_opens_move(toks, k, e) for k in range(s, e) if k == s or toks[k - 1].clause_punct)
        negated = _is_negated(toks, s, e) and e < n
        if pending is not None:
            s = pending[0]
            pending = None
        acts = _has_action(toks, s, e) or moves
        head = _skip_adverbs(toks, s, e)
        place_lead = head < e and toks[head].core in PLACE_LEADS  # a move, and yet a lead: "Just past X, …"
        if (lead and (not moves or place_lead) and _is_lead(toks, s, e)) or negated:
            # "Once in the room, walk ..." / "After exiting the bedroom, take ..." / "Don't go into the
            # bedroom; keep on to the bathroom": a condition of the clause after it, not a step
            pending = (s, e)
        elif acts or not merged:
            if not acts:
                pending = (s, e)
            else:
                merged.append((s, e))
        else:
            merged[-1] = (merged[-1][0], e)
    if pending is not None:  # no action anywhere
        merged.append(pending)
    if len(merged) > MAX_SUB_INSTRUCTIONS:
        merged = [*merged[: MAX_SUB_INSTRUCTIONS - 1], (merged[MAX_SUB_INSTRUCTIONS - 1][0], merged[-1][1])]
    return merged


def _render(toks: list[_Tok], s: int, e: int) -> str:
    text = " ".join(t.raw for t in toks[s:e])
    text = text[0].upper() + text[1:]
    text = re.sub(r"[,:;\-–—\s]+$", "", text)
    if not re.search(r"[.!?]$", text):
        text += "."
    return text


_ROOM_NAMES = frozenset(ROOMS)
# the task's words and idioms, not things in a house ("your goal", "catch sight of", "that's your spot")
_NOT_LANDMARKS = frozenset({"goal", "destination", "target", "sight", "spot"})


def _says_which(canon: str) -> bool:
    """A thing a room's name before it picks out ("the hall table"); not a room, and not a door: "out of
    the bathroom door" leaves the bathroom."""
    return canon not in _ROOM_NAMES and canon.split()[-1] not in STRUCTURE


_NUMBER_WORDS = ("one", "two", "three", "four", "five", "six", "seven", "eight", "nine", "ten")
_COUNTS = frozenset({"a", "few", "couple", "of", "several", *_NUMBER_WORDS, *map(str, range(1, 21))})


_DETERMINERS = frozenset({"the", "a", "an", "this", "that", "its", "your"})


def _determined(toks: list[str], i: int) -> bool:
    """Whether a determiner, maybe with one modifier between, comes before token i ("the far landing")."""
    return (i > 0 and toks[i - 1] in _DETERMINERS) or (
        i > 1 and toks[i - 1] in MODIFIERS and toks[i - 2] in _DETERMINERS
    )


def landmarks(clause: str) -> tuple[str, ...]:
    """Room and object nouns of a clause, multi-word first, modifiers kept, in order, deduplicated."""
    toks = [t for t in (_CORE.sub("", _POSSESSIVE.sub("", w.lower())) for w in clause.split()) if t]
    out: list[str] = []
    seen: set[str] = set()
    found = [
        (i, n, canon)
        for i, n, canon in matches([singular(t) for t in toks])
        # "stopping by the wardrobe", "keep heading for the door", "step out of the room": a verb, not a thing
        if not (
            n == 1
            and toks[i] in ACTION_FORMS
            and not _determined(toks, i)
            and (toks[i].endswith("ing") or all(t in COORDINATORS or t in ADVERBS for t in toks[:i]))
        )
        and not (n == 1 and toks[i + 1 : i + 2] == ["yourself"])  # "plant yourself by the desk": a verb
    ]
    held: tuple[int, int] | None = None  # the token span of the landmark just added
    for j, (i, n, canon) in enumerate(found):
        if canon == "step" and i > 0 and toks[i - 1] in _COUNTS:
            continue  # "about three steps", "a couple of steps": a distance, not stairs
        if canon in _NOT_LANDMARKS or (canon == "bit" and i > 0 and toks[i - 1] == "a"):
            continue  # "your goal is the bathtub", "go forward a bit"
        if (
            j + 1 < len(found)
            and found[j + 1][0] == i + n
            and canon in _ROOM_NAMES
            and _says_which(found[j + 1][2])
        ):
            continue  # "the hall table": a room's name before a thing's says which thing
        k = i
        if _says_which(canon) and j > 0 and found[j - 1][0] + found[j - 1][1] == i:
            k = found[j - 1][0] if found[j - 1][2] in _ROOM_NAMES else k  # the room's name that says which
        start = k
        while k > 0 and start - k < 2 and toks[k - 1] in MODIFIERS:
            k -= 1
        if canon in HOLDERS and held and toks[held[1] : k] in (["in", t] for t in ("the", "a", "an")):
            # "the plant in the blue pot": the pot's colour is the plant's, and the pot is no landmark
            mods = [t for t in toks[k:i] if t not in toks[held[0] : held[1]]]
            out[-1] = " ".join([*mods, *out[-1].split()])
            held = None
            continue
        held = None
        if canon not in seen:
            seen.add(canon)
            out.append(" ".join(toks[k : i + n]))
            held = (k, i + n)
    framed = [m for m in out if singular(m.split()[-1]) not in FRAME_NOUNS]
    return tuple(framed or out)  # "the sink by the far wall": the sink; "walk along the wall": the wall


# "in front of it", "past them": the landmark is the one the clause before named
_PRONOUN = re.compile(
    r"\b(?:of|to|at|by|past|beyond|after|towards?|beside|near|behind|around|into|through|across|along|reach|enter"
    r"|follow)"
    r"\s+(?:it|them)\b"
    r"|\b(?:get|are|arrive|you're)\s+there\b|\bonce there\b"  # "turn left when you get there"
    r"|^(?:and |then )?(?:that's|that is|this is) where\b"  # "…the red sofa; that's where you go right"
)
# "And stop underneath.", "Wait there.": where the clause before led to
_BARE_STOP = re.compile(
    r"^(?:and |then )?(?:stop|wait|halt|stand|finish)\s+(?:there|here|underneath|beneath|below|beside|nearby|next to|in front)?[.!]?$"
)
# "Go in.", "Step inside.": the room is the one the clause before led to
_BARE_ENTRY = re.compile(
    r"^(?:and |then )?(?:go|step|head|walk|get|come|pop|hop|move)\s+(?:on\s+)?(?:in|inside)[.!]?$"
    r"|^(?:and |then )?enter[.!]?$|^(?:and |then )?in you (?:go|pop|hop|get)[.!]?$"
)
_START_STATE = re.compile(
    r"^(?:you start|you begin|you are|you're|you'll be|you will be)"
    r"(?: (?:standing|positioned|placed|starting|beginning))? (?:in|at|by|near|next to)\b"
    r"[^.;!?]*[.;!?]?$",
    re.I,
)
_FIRST_SENTENCE = re.compile(r"^(.*?[.;!?])\s+(\S.*)$", re.S)


def _inherited(clause: str, before: tuple[str, ...]) -> tuple[str, ...]:
    """The landmark a clause that names none takes from the clause before: "stop in front of it", "stop
    there", and for "Go in." the room that clause led to ("walk down to the bathroom door. Go in.")."""
    low = clause.lower()
    if _BARE_ENTRY.match(low):
        rooms = [m for m in before if m in _ROOM_NAMES or m.split()[-1] in _ROOM_NAMES]
        return tuple(rooms[-1:]) or before[-1:]
    return before[-1:] if _PRONOUN.search(low) or _BARE_STOP.match(low) else ()


def split_instruction(text: str) -> list[SubInstruction]:
    """Ordered atomic sub-instructions of ``text``; ``ValueError`` on an empty instruction."""
    toks = [t for t in _tokens(text) if t.raw]
    if not toks:
        raise ValueError("empty instruction")
    out: list[SubInstruction] = []
    for s, e in _spans(toks):
        clause = _render(toks, s, e)
        marks = landmarks(clause) or (_inherited(clause, out[-1].landmarks) if out else ())
        out.append(SubInstruction(text=clause, landmarks=marks))
    head = out[0].text.strip()
    if len(out) > 1 and _START_STATE.match(head):
        del out[0]  # "You start in the kitchen.": where the agent is, nothing to do
    elif (cut := _FIRST_SENTENCE.match(head)) and _START_STATE.match(cut.group(1)):
        rest = cut.group(2)  # "You are in the kitchen. First, turn left.": the turn is the sub-goal
        out[0] = SubInstruction(text=rest, landmarks=landmarks(rest))
    return out


def _to_json(subs: list[SubInstruction]) -> str:
    return json.dumps({"sub_instructions": [{"text": s.text, "landmarks": list(s.landmarks)} for s in subs]})


def main() -> None:
    """One JSON line of sub-instructions per instruction line on stdin: the scorer's ``--cmd`` protocol."""
    for line in sys.stdin:
        if not line.strip():
            sys.stdout.write('{"sub_instructions": []}\n')
            continue
        sys.stdout.write(_to_json(split_instruction(line)) + "\n")
    sys.stdout.flush()


if __name__ == "__main__":
    main()

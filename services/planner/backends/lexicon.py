"""The rules reasoner's lexicon: what names mean, from Princeton WordNet 3.0.

The reasoner meets names twice: in the instruction ("the fridge", "the lounge") and in the describer's
text about each candidate ("a refrigerator 2.1 m ahead"). It matches them through WordNet's noun senses,
not through any table of the benchmark's: synonyms share a sense ("couch" ~ "sofa"), a name is a kind of
another ("fridge" -> "refrigerator", "armchair" -> "chair"), a thing has parts ("bed" has a mattress), and
a room holds things ("bathroom" has a bathtub; a stove is a kitchen appliance). ``lexicon.json.gz`` is
built by ``scripts/build_lexicon.py`` from the WordNet database files and carries WordNet's licence
(``licence`` in the file, and ``WORDNET_LICENSE`` beside it; docs/ARCHITECTURE.md, "The reasoner's
lexicon").

Phrases are looked up on singular words (``vocabulary.singular``), so "stairs", "stair" and "doors" meet
their lemmas.
"""

from __future__ import annotations

import gzip
import json
from dataclasses import dataclass
from functools import lru_cache
from importlib import resources

LEXICON_FILE = "lexicon.json.gz"

_IRREGULAR = {
    "stairs": "stair",
    "shelves": "shelf",
    "bookshelves": "bookshelf",
    "steps": "step",
    "children": "child",
    "men": "man",
    "women": "woman",
    "glasses": "glass",
    "series": "series",
}


def singular(word: str) -> str:
    """A plain English singular for matching ("stairs" -> "stair", "doors" -> "door")."""
    w = word.lower()
    if w in _IRREGULAR:
        return _IRREGULAR[w]
    if len(w) > 4 and w.endswith("ies"):
        return w[:-3] + "y"
    if len(w) > 4 and w.endswith(("ches", "shes", "xes", "sses")):
        return w[:-2]
    if len(w) > 3 and w.endswith("s") and not w.endswith(("ss", "us", "is")):
        return w[:-1]
    return w


@dataclass(frozen=True)
class Concept:
    """One WordNet noun sense (``refrigerator.n.01``) as the reasoner uses it."""

    id: str
    room: bool  # a room, hall or other place one walks into
    parents: frozenset[str]  # direct hypernyms that say something (not "furniture")
    ancestors: frozenset[str]  # up to three levels
    parts: frozenset[str]  # part meronyms


class Lexicon:
    def __init__(self, data: dict) -> None:
        self.source: str = data["source"]
        self._concepts = data["concepts"]
        self._cache: dict[str, Concept] = {}
        phrases: dict[tuple[str, ...], list[str]] = {}
        for phrase, ids in data["phrases"].items():
            for key in (tuple(phrase.split()), tuple(singular(w) for w in phrase.split())):
                merged = phrases.setdefault(key, [])
                merged += [i for i in ids if i not in merged]
        self._phrases = {k: tuple(v) for k, v in phrases.items()}
        self.max_words = max(len(k) for k in self._phrases)
        self.vocabulary: tuple[str, ...] = tuple(data["vocabulary"])
        # everyday compounds ("tv stand"): descriptive names, whose first words still name a thing
        self.compounds = frozenset(
            tuple(singular(w) for w in p.split()) for p in data.get("everyday", ()) if " " in p
        )
        self._holds = {room: frozenset(ids) for room, ids in data["rooms"].items()}
        self.household_rooms = frozenset(self._holds)

    def senses(self, words: tuple[str, ...]) -> tuple[str, ...]:
        """The phrase's senses in the house, most frequent first; () for a phrase WordNet lacks."""
        return self._phrases.get(words, ())

    def concept(self, concept_id: str) -> Concept:
        """The Concept for a WordNet sense id, built once and cached."""
        hit = self._cache.get(concept_id)
        if hit is None:
            entry = self._concepts[concept_id]
            levels = entry.get("up", [])
            hit = Concept(
                concept_id,
                entry["kind"] == "room",
                frozenset(levels[0]) if levels else frozenset(),
                frozenset(a for level in levels for a in level),
                frozenset(entry.get("parts", ())),
            )
            self._cache[concept_id] = hit
        return hit

    def rooms_holding(self, concept_id: str) -> frozenset[str]:
        """The household rooms WordNet says hold this thing or a kind it belongs to."""
        mine = {concept_id, *self.concept(concept_id).ancestors}
        return frozenset(room for room, held in self._holds.items() if held & mine)


@lru_cache(maxsize=1)
def lexicon() -> Lexicon:
    """The packaged WordNet lexicon (lexicon.json.gz), loaded once."""
    raw = resources.files("tsnav.services.planner.backends").joinpath(LEXICON_FILE).read_bytes()
    return Lexicon(json.loads(gzip.decompress(raw)))

"""Landmark vocabulary of the rules look-forward backend: indoor room and object nouns.

The vocabulary is stated, not learned: the indoor nouns that R2R-style human instructions name (rooms,
structural elements people steer by, furniture and fixtures), written out below, plus WordNet's household
nouns that are only nouns (``lexicon.Lexicon.vocabulary``: "sofa", "refrigerator", "bathtub"; not "stop").
What the nouns mean (synonyms, kinds, parts, room contents) is the lexicon's business. Matching is on singular forms (``singular()``) so
that "stairs" and the lemmatised FG-R2R token "stair" meet, and multi-word nouns are matched first
("living room" before "room", "dining table" before "table").
"""

from __future__ import annotations

from collections.abc import Sequence
from functools import lru_cache

from tsnav.services.planner.backends.lexicon import lexicon, singular

ROOMS: tuple[str, ...] = (
    "room",
    "bedroom",
    "master bedroom",
    "guest room",
    "bathroom",
    "restroom",
    "washroom",
    "toilet room",
    "powder room",
    "kitchen",
    "hallway",
    "hall",
    "corridor",
    "living room",
    "living area",
    "family room",
    "dining room",
    "dinning room",
    "dining area",
    "sitting room",
    "sitting area",
    "seating area",
    "lounge",
    "den",
    "office",
    "study",
    "library",
    "laundry room",
    "laundry",
    "utility room",
    "walk-in closet",
    "pantry",
    "foyer",
    "entryway",
    "entry",
    "entrance",
    "lobby",
    "landing",
    "balcony",
    "patio",
    "porch",
    "deck",
    "terrace",
    "garage",
    "basement",
    "attic",
    "gym",
    "fitness room",
    "exercise room",
    "game room",
    "media room",
    "tv room",
    "theater",
    "theater room",
    "theatre",
    "locker room",
    "massage room",
    "wine room",
    "wine cellar",
    "spa",
    "sauna",
    "nursery",
    "kids room",
    "staircase",
    "stairs",
    "stairway",
    "stairwell",
    "flight of stairs",
    "steps",
    "courtyard",
    "garden",
    "yard",
    "backyard",
    "pool",
    "swimming pool",
    "bar",
    "kitchenette",
    "loft",
    "mudroom",
    "vestibule",
    "alcove",
    "walkway",
    "elevator",
    "chapel",
    "altar",
)

OBJECTS: tuple[str, ...] = (
    "door",
    "doors",
    "doorway",
    "double doors",
    "front door",
    "glass door",
    "glass doors",
    "sliding door",
    "sliding doors",
    "french doors",
    "archway",
    "arch",
    "opening",
    "exit sign",
    "window",
    "windows",
    "wall",
    "railing",
    "rail",
    "banister",
    "column",
    "pillar",
    "fireplace",
    "mantle",
    "table",
    "dining table",
    "kitchen table",
    "coffee table",
    "end table",
    "side table",
    "round table",
    "glass table",
    "pool table",
    "ping pong table",
    "massage table",
    "console table",
    "chair",
    "chairs",
    "armchair",
    "couch",
    "sofa",
    "loveseat",
    "love seat",
    "ottoman",
    "stool",
    "stools",
    "bench",
    "bed",
    "crib",
    "dresser",
    "nightstand",
    "desk",
    "cabinet",
    "cabinets",
    "counter",
    "countertop",
    "kitchen island",
    "island",
    "bookshelf",
    "coat rack",  # WordNet's "coatrack" sense, said as two words
    "coatrack",
    "bookcase",
    "shelf",
    "shelves",
    "rug",
    "carpet",
    "mat",
    "doormat",
    "plant",
    "plants",
    "potted plant",
    "tree",
    "christmas tree",
    "flowers",
    "vase",
    "picture",
    "pictures",
    "painting",
    "paintings",
    "photo",
    "art",
    "artwork",
    "poster",
    "mirror",
    "clock",
    "grandfather clock",
    "lamp",
    "chandelier",
    "fan",
    "ceiling fan",
    "tv",
    "television",
    "screen",
    "piano",
    "statue",
    "sculpture",
    "fountain",
    "sink",
    "toilet",
    "bathtub",
    "tub",
    "bath",
    "shower",
    "shower stall",  # WordNet's shower stall is a booth, a kind of room: here the fixture stood by
    "shower cubicle",
    "shower enclosure",
    "towel",
    "fridge",
    "refrigerator",
    "stove",
    "oven",
    "microwave",
    "dishwasher",
    "washer",
    "dryer",
    "washing machine",
    "treadmill",
    "bicycle",
    "curtain",
    "curtains",
    "vanity",
    "pew",
    "pews",
    "drum",
    "drums",
    "globe",
    "suitcase",
    "planter",
    "pot",
    "thermostat",
    "divider",
    "room divider",
    "gate",
    "fence",
    "bookshelves",
    "tile",
    "hot tub",
    "jacuzzi",
    "trash can",
    "bin",
)

# Words kept in front of a landmark noun ("the white table" -> "white table").
# what a description shows as "a doorway into …", not as an object
STRUCTURE = frozenset({"door", "doorway", "entrance", "entryway", "opening", "archway", "exit", "threshold"})

# Colour words and the plain colours each may be called: a navy chair is also "the blue chair", a
# teal rug a green or blue one; an orange rug is neither, so "the orange carpet" is not a teal rug.
COLOUR_FAMILIES: dict[str, frozenset[str]] = {
    word: frozenset(family)
    for word, family in {
        "white": {"white"},
        "ivory": {"ivory", "white", "cream"},
        "cream": {"cream", "white", "beige"},
        "black": {"black"},
        "charcoal": {"charcoal", "grey", "black"},
        "grey": {"grey"},
        "gray": {"grey"},
        "silver": {"silver", "grey"},
        "red": {"red"},
        "crimson": {"crimson", "red"},
        "maroon": {"maroon", "red", "brown"},
        "burgundy": {"burgundy", "red"},
        "pink": {"pink"},
        "magenta": {"magenta", "pink", "purple"},
        "purple": {"purple"},
        "violet": {"violet", "purple"},
        "lavender": {"lavender", "purple"},
        "blue": {"blue"},
        "navy": {"navy", "blue"},
        "turquoise": {"turquoise", "blue", "green"},
        "teal": {"teal", "blue", "green"},
        "cyan": {"cyan", "blue"},
        "green": {"green"},
        "olive": {"olive", "green"},
        "yellow": {"yellow"},
        "gold": {"gold", "yellow"},
        "golden": {"gold", "yellow"},
        "orange": {"orange"},
        "peach": {"peach", "orange", "pink"},
        "brown": {"brown"},
        "tan": {"tan", "beige", "brown"},
        "beige": {"beige", "tan", "cream"},
        "khaki": {"khaki", "beige"},
        "copper": {"copper", "brown", "orange"},
        "bronze": {"bronze", "brown"},
    }.items()
}
COLOURS: frozenset[str] = frozenset(COLOUR_FAMILIES)
# words kept in front of a landmark noun: colours, sizes, materials, positions
MODIFIERS: frozenset[str] = COLOURS | frozenset(
    {
        "dark",
        "light",
        "wooden",
        "wood",
        "glass",
        "metal",
        "marble",
        "stone",
        "brick",
        "leather",
        "tile",
        "tiled",
        "carpeted",
        "large",
        "big",
        "small",
        "little",
        "long",
        "short",
        "tall",
        "narrow",
        "wide",
        "huge",
        "round",
        "square",
        "circular",
        "rectangular",
        "open",
        "closed",
        "double",
        "single",
        "first",
        "second",
        "third",
        "fourth",
        "last",
        "next",
        "other",
        "main",
        "front",
        "back",
        "left",
        "right",
        "middle",
        "far",
        "near",
        "striped",
        "floral",
        "potted",
        "framed",
        "standing",
        "hanging",
        "wall-mounted",
    }
)


@lru_cache(maxsize=1)
def phrases() -> dict[tuple[str, ...], str]:
    """Singular word tuple -> canonical (singular) phrase, for every vocabulary entry."""
    table: dict[tuple[str, ...], str] = {}
    for term in (*ROOMS, *OBJECTS, *lexicon().vocabulary):
        key = tuple(singular(w) for w in term.split())
        table[key] = " ".join(key)
    return table


@lru_cache(maxsize=1)
def max_len() -> int:
    """The most words in any vocabulary phrase: the longest match worth trying."""
    return max(len(k) for k in phrases())


def vocabulary_size() -> int:
    """Distinct canonical nouns (rooms + objects + WordNet's household nouns)."""
    return len(set(phrases().values()))


def match_at(words: Sequence[str], i: int) -> tuple[int, str] | None:
    """Longest vocabulary match starting at ``words[i]`` (words already singular, lower case)."""
    table = phrases()
    for n in range(min(max_len(), len(words) - i), 0, -1):
        hit = table.get(tuple(words[i : i + n]))
        if hit is not None:
            return n, hit
    return None


def matches(words: Sequence[str]):
    """(start, length, canonical noun) of each vocabulary noun in singular words, longest match
    first, left to right, without overlaps."""
    i = 0
    while i < len(words):
        m = match_at(words, i)
        if m is None:
            i += 1
            continue
        yield i, m[0], m[1]
        i += m[0]


def canonical_nouns_in_tokens(tokens: Sequence[str]) -> list[str]:
    """Canonical vocabulary nouns in a token list, in order, each once."""
    out: list[str] = []
    for _, _, canon in matches([singular(t) for t in tokens]):
        if canon not in out:
            out.append(canon)
    return out

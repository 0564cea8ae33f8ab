"""The speaker: grounded, well-formed, varied instructions, with unseen phrasing kept apart."""

from __future__ import annotations

import itertools
import math
import re

import numpy as np
import pytest

from tsnav.dataset.speaker import (
    FAMILY_MARKERS,
    SEEN_FAMILIES,
    SEEN_MARKERS,
    SYNONYMS,
    UNSEEN_FAMILIES,
    UNSEEN_MARKERS,
    Instruction,
    analyse_route,
    contains_marker,
    describe,
)
from tsnav.world.catalogue import CATALOGUE, ROOM_TYPES
from tsnav.world.house import Door, House, PlacedObject, Rect, Room

HOUSE_SEEDS = (4, 7, 11)
ROUTES_PER_HOUSE = 7
ALL_FAMILIES = SEEN_FAMILIES + UNSEEN_FAMILIES
CONNECTIVES = ("past", "until", "between", "through", "towards", "into", "and then", "after")


def densify(pts: np.ndarray, step: float = 0.25) -> np.ndarray:
    out = [pts[0]]
    for a, b in itertools.pairwise(pts):
        n = max(math.ceil(float(np.linalg.norm(b - a)) / step), 1)
        out.extend(a + (b - a) * t for t in np.linspace(0, 1, n + 1)[1:])
    return np.array(out)


class Route:
    def __init__(self, house: House, path: np.ndarray, heading: float):
        self.house = house
        self.path = path
        self.heading = heading
        # every room some path point lies in (closed rectangles: a doorway point is in both rooms)
        self.rooms = {r.id for p in path for r in house.rooms if r.rect.contains(p[0], p[1])}

    def describe(self, seed: int, style: str = "r2r", families=SEEN_FAMILIES) -> Instruction:
        return describe(self.house, self.path, self.heading, np.random.default_rng(seed), style, families)


@pytest.fixture(scope="module")
def routes() -> list[Route]:
    """Routes between far-apart graph nodes in a few generated houses (worlds built once per module)."""
    from tsnav.services.sim.navgraph import build_navgraph
    from tsnav.services.sim.world import World
    from tsnav.world.generator import generate_house

    out = []
    for seed in HOUSE_SEEDS:
        house = generate_house(seed)
        world = World(house)
        graph = build_navgraph(house, world.grid, np.random.default_rng(seed))
        world.close()
        rng = np.random.default_rng(seed)
        for _ in range(ROUTES_PER_HOUSE):
            a = int(rng.integers(len(graph.nodes)))
            d = graph.distances_from(a)
            d[~np.isfinite(d)] = -1
            b = int(np.argmax(d))
            path = densify(graph.nodes[graph.shortest_route(a, b)])
            out.append(Route(house, path, float(rng.uniform(-math.pi, math.pi))))
    return out


def words_of(text: str) -> int:
    return len(text.split())


def sentences_of(text: str) -> list[str]:
    return [s for s in re.split(r"(?<=\.)\s+", text) if s]


def mentions(text: str, phrases) -> bool:
    low = text.lower()
    return any(re.search(r"(?<![a-z])" + re.escape(p.lower()) + r"(?![a-z])", low) for p in phrases)


# --------------------------------------------------------------------------------------------
# hand-made houses
# --------------------------------------------------------------------------------------------


def obj(
    i, category, room, x, y, colour="white", w=0.8, d=0.6, h=0.9, z=0.0, yaw=0.0, on=None
) -> PlacedObject:
    return PlacedObject(i, category, colour, room, x, y, z, yaw, w, d, h, True, on)


def two_room_house(objects: list[PlacedObject]) -> House:
    """A bedroom (x 0-4) and a kitchen (x 4-8), both 4 m deep, joined by a door at (4, 2)."""
    rooms = [
        Room(0, "bedroom", Rect(0, 0, 4, 4), "wood", (0.9, 0.9, 0.9)),
        Room(1, "kitchen", Rect(4, 0, 8, 4), "tile", (0.9, 0.9, 0.9)),
    ]
    doors = [Door(0, (0, 1), 4.0, 2.0, "y", 0.9, 2.1, "door")]
    return House(0, "test", Rect(0, 0, 8, 4), 2.5, rooms, [], doors, objects)


def one_room_house(objects: list[PlacedObject]) -> House:
    rooms = [Room(0, "living_room", Rect(0, 0, 8, 4), "wood", (0.9, 0.9, 0.9))]
    return House(0, "test", Rect(0, 0, 8, 4), 2.5, rooms, [], [], objects)


def line(*pts) -> np.ndarray:
    return densify(np.array(pts, dtype=float))


# --------------------------------------------------------------------------------------------
# tests
# --------------------------------------------------------------------------------------------


def test_same_seed_same_instruction(routes):
    for route in routes[:6]:
        for style in ("r2r", "rxr"):
            assert route.describe(3, style) == route.describe(3, style)
    texts = {routes[0].describe(seed).text for seed in range(12)}
    assert len(texts) > 3  # and a different seed is a different instruction


def test_r2r_sub_goals_and_length(routes):
    for route in routes:
        for seed in range(4):
            ins = route.describe(seed, "r2r", ALL_FAMILIES)
            assert ins.style == "r2r"
            assert 2 <= len(ins.sub_goals) <= 6, ins
            assert 15 <= ins.words <= 60, ins.text
            for clause in ins.sub_goals:  # each sub-goal is a piece of the text
                assert clause in ins.text or clause[:1].upper() + clause[1:] in ins.text


def test_rxr_is_longer_and_in_range(routes):
    r2r = [route.describe(seed, "r2r").words for route in routes for seed in range(2)]
    rxr = [route.describe(seed, "rxr").words for route in routes for seed in range(2)]
    assert np.mean(rxr) > 2.0 * np.mean(r2r)
    assert max(rxr) <= 180
    assert min(rxr) >= 45
    assert np.mean([60 <= n <= 180 for n in rxr]) >= 0.9


def test_only_what_the_path_passes(routes):
    checked = {"landmarks": 0, "rooms": 0}
    for route in routes:
        for style in ("r2r", "rxr"):
            for seed in range(3):
                ins = route.describe(seed, style, ALL_FAMILIES)
                assert set(ins.rooms) <= route.rooms, (ins.rooms, route.rooms)
                checked["landmarks"] += len(ins.landmarks)
                checked["rooms"] += len(ins.rooms)
                for oid in ins.landmarks:
                    o = route.house.objects[oid]
                    assert o.id == oid
                    gap = float(np.min(np.linalg.norm(route.path - [o.x, o.y], axis=1)))
                    assert gap <= 2.0, (o.category, gap)
                    assert o.room in route.rooms
                    assert o.on is None  # things on a host are never the landmark
                    assert mentions(ins.text, SYNONYMS[o.category]), (o.category, ins.text)
                for rid in ins.rooms:
                    assert mentions(ins.text, SYNONYMS[route.house.rooms[rid].type])
    assert checked["landmarks"] and checked["rooms"], checked  # the loops above checked something


def test_landmarks_are_mentioned_at_all(routes):
    rxr = [route.describe(seed, "rxr") for route in routes for seed in range(2)]
    assert np.mean([len(ins.landmarks) >= 3 for ins in rxr]) > 0.8
    r2r = [route.describe(seed, "r2r") for route in routes for seed in range(2)]
    assert np.mean([len(ins.landmarks) >= 1 for ins in r2r]) > 0.8


def test_final_sentence_names_the_goal(routes):
    for route in routes:
        goal = route.path[-1]
        rooms = [r for r in route.house.rooms if r.rect.contains(goal[0], goal[1])]
        near = [
            o
            for o in route.house.objects
            if math.hypot(o.x - goal[0], o.y - goal[1]) <= 2.0 and o.room in {r.id for r in rooms}
        ]
        names = [n for r in rooms for n in SYNONYMS[r.type]] + [n for o in near for n in SYNONYMS[o.category]]
        for style in ("r2r", "rxr"):
            for fam in ALL_FAMILIES:
                ins = route.describe(5, style, (fam,))
                assert mentions(sentences_of(ins.text)[-1], names), ins.text


def test_well_formed_text(routes):
    for route in routes:
        for style in ("r2r", "rxr"):
            for fam in ALL_FAMILIES:
                text = route.describe(1, style, (fam,)).text
                assert "_" not in text
                assert "  " not in text and " ," not in text and ",," not in text and ".." not in text
                assert text == text.strip() and text.endswith(".")
                for s in sentences_of(text):
                    assert s[0].isupper() and s.endswith("."), (s, text)


def test_look_forward_can_split_it(routes):
    """Seen phrasing uses the connectives the look-forward stage splits on; all of it has several pieces."""
    hits = []
    for route in routes:
        for seed in range(3):
            ins = route.describe(seed, "r2r")
            hits.append(bool(contains_marker(ins.text, CONNECTIVES)))
            pieces = [p for p in re.split(r"[.,]| and ", ins.text) if p.strip()]
            assert len(pieces) >= 2
    assert np.mean(hits) >= 0.8


def test_families_seen_and_unseen_wording_disjoint(routes):
    assert len(SEEN_FAMILIES) >= 4 and len(UNSEEN_FAMILIES) >= 2
    assert not set(SEEN_FAMILIES) & set(UNSEEN_FAMILIES)
    assert set(FAMILY_MARKERS) == set(ALL_FAMILIES)
    seen_markers = {m for f in SEEN_FAMILIES for m in FAMILY_MARKERS[f]} | set(SEEN_MARKERS)
    unseen_markers = {m for f in UNSEEN_FAMILIES for m in FAMILY_MARKERS[f]} | set(UNSEEN_MARKERS)
    used = set()
    for ri, route in enumerate(routes):
        for style in ("r2r", "rxr"):
            for seed in range(10 * ri, 10 * ri + 3):
                u = route.describe(seed, style, UNSEEN_FAMILIES)
                s = route.describe(seed, style, SEEN_FAMILIES)
                assert u.family in UNSEEN_FAMILIES and s.family in SEEN_FAMILIES
                used |= {u.family, s.family}
                assert not contains_marker(u.text, sorted(seen_markers)), (
                    contains_marker(u.text, seen_markers),
                    u.text,
                )
                assert not contains_marker(s.text, sorted(unseen_markers)), (
                    contains_marker(s.text, unseen_markers),
                    s.text,
                )
                for ins in (u, s):  # and each family is recognisable by its own markers
                    assert contains_marker(ins.text, FAMILY_MARKERS[ins.family]), ins
    assert used == set(ALL_FAMILIES)


def test_unknown_family_or_style_is_refused(routes):
    with pytest.raises(ValueError):
        routes[0].describe(0, "r2r", ("nope",))
    with pytest.raises(ValueError):
        routes[0].describe(0, "r2r", ())
    with pytest.raises(ValueError):
        routes[0].describe(0, "fgr2r")
    house = routes[0].house
    with pytest.raises(ValueError):
        describe(house, np.array([[1.0, 1.0]]), 0.0, np.random.default_rng(0))
    with pytest.raises(ValueError):
        describe(house, np.array([[1.0, 1.0], [1.0, 1.0]]), 0.0, np.random.default_rng(0))
    with pytest.raises(ValueError):
        describe(house, np.array([[-50.0, -50.0], [-40.0, -50.0]]), 0.0, np.random.default_rng(0))
    with pytest.raises(ValueError):
        describe(house, np.array([[1.0, np.nan], [2.0, 1.0]]), 0.0, np.random.default_rng(0))


def test_synonym_table():
    for cat in CATALOGUE:
        assert SYNONYMS[cat][0].lower() == cat.replace("_", " ")
    for rt in ROOM_TYPES:
        assert SYNONYMS[rt][0] == rt.replace("_", " ")
    for key, names in SYNONYMS.items():
        assert names and len(set(names)) == len(names), key
        assert all("_" not in n for n in names)


def test_synonyms_vary_across_seeds(routes):
    seen: dict[str, set[str]] = {}
    for route in routes[:8]:
        for seed in range(15):
            ins = route.describe(seed, "rxr")
            low = ins.text.lower()
            keys = [route.house.objects[i].category for i in ins.landmarks]
            keys += [route.house.rooms[r].type for r in ins.rooms]
            for key in keys:
                for name in SYNONYMS[key]:
                    if re.search(r"(?<![a-z])" + re.escape(name.lower()) + r"(?![a-z])", low):
                        seen.setdefault(key, set()).add(name)
    varied = [k for k, v in seen.items() if len(v) >= 2]
    assert any(k in ROOM_TYPES for k in varied), seen
    assert sum(k in CATALOGUE for k in varied) >= 3, seen


def test_left_and_right_on_a_straight_walk():
    sofa = obj(0, "sofa", 0, 3.0, 3.3, colour="green", w=2.0, d=0.9)  # north of the line y = 2
    shelf = obj(1, "bookshelf", 0, 5.0, 0.4, colour="brown", w=1.0, d=0.35, h=1.8)  # south of it
    far = obj(2, "piano", 0, 1.0, 0.15, colour="black", w=1.4, d=0.3)  # 1.7 m from every point
    house = one_room_house([sofa, shelf, far])
    for path, heading, expect in (
        (line((0.5, 2.0), (7.5, 2.0)), 0.0, {0: "left", 1: "right"}),  # walking east
        (line((7.5, 2.0), (0.5, 2.0)), math.pi, {0: "right", 1: "left"}),  # walking west
    ):
        a = analyse_route(house, path, heading)
        assert a.initial_turn == "straight" and not a.turns
        sides = {p.obj.id: p.side for p in a.passes}
        for oid, side in expect.items():
            # the same answer from a plain cross product of the walking direction and the offset
            i = int(np.argmin(np.linalg.norm(path - [house.objects[oid].x, house.objects[oid].y], axis=1)))
            t = path[min(i + 1, len(path) - 1)] - path[max(i - 1, 0)]
            v = np.array([house.objects[oid].x, house.objects[oid].y]) - path[i]
            assert (t[0] * v[1] - t[1] * v[0] > 0) == (side == "left")
            assert sides[oid] == side
        assert 2 not in sides
        said = 0
        for seed in range(30):
            ins = describe(
                house, path, heading, np.random.default_rng(seed), "rxr", ("plain", "formal", "casual")
            )
            for clause in ins.sub_goals:
                for oid, side in expect.items():
                    other = "right" if side == "left" else "left"
                    if mentions(clause, SYNONYMS[house.objects[oid].category]) and f"your {side}" in clause:
                        said += 1
                    if mentions(clause, SYNONYMS[house.objects[oid].category]):
                        assert f"your {other}" not in clause, clause
        assert said >= 10


def test_turns_rooms_and_stop_on_a_hand_made_route():
    fridge = obj(0, "refrigerator", 1, 7.3, 3.4, colour="silver", w=0.8, d=0.7, h=1.8)
    bed = obj(1, "bed", 0, 1.5, 3.1, colour="blue", w=2.0, d=1.6)  # on the left of the walk
    house = two_room_house([fridge, bed])
    path = line((1.0, 2.0), (6.0, 2.0), (6.0, 3.5))  # east through the door, then north: a left turn
    for heading, initial in (
        (math.pi, "around"),
        (0.0, "straight"),
        (math.pi / 2, "right"),
        (-math.pi / 2, "left"),
    ):
        assert analyse_route(house, path, heading).initial_turn == initial
    a = analyse_route(house, path, math.pi)
    assert [t.direction for t in a.turns] == ["left"]
    assert abs(a.turns[0].s - 5.0) < 0.6
    assert [(t.src, t.dst, t.door.id if t.door else None) for t in a.transitions] == [(0, 1, 0)]
    assert a.goal.kind == "object" and a.goal.obj is fridge
    mirrored = line((1.0, 2.0), (6.0, 2.0), (6.0, 0.5))  # south instead: a right turn
    assert [t.direction for t in analyse_route(house, mirrored, math.pi).turns] == ["right"]
    for seed in range(10):
        ins = describe(house, path, math.pi, np.random.default_rng(seed), "r2r", ("plain",))
        low = ins.text.lower()
        assert "turn around" in low or "turn all the way around" in low, ins.text
        assert "kitchen" in low and "left" in low and "right" not in low, ins.text
        assert mentions(sentences_of(ins.text)[-1], SYNONYMS["refrigerator"])
        assert 0 in ins.landmarks and set(ins.rooms) <= {0, 1}


def test_walls_hide_the_next_room():
    """An object just behind a wall, or far away, is never mentioned; nor is a room the path never enters."""
    behind = obj(0, "piano", 1, 4.5, 3.0, colour="black", w=1.4, d=0.6)  # 0.6 m from the path, other room
    far = obj(1, "wardrobe", 0, 0.5, 0.4, colour="brown", w=1.0, d=0.6, h=2.0)
    near = obj(2, "dresser", 0, 2.0, 3.7, colour="white", w=1.0, d=0.5)
    on_top = obj(3, "table_lamp", 0, 2.0, 3.7, colour="red", w=0.2, d=0.2, h=0.4, z=0.9, on=2)
    house = two_room_house([behind, far, near, on_top])
    path = line((0.5, 3.0), (3.7, 3.0), (3.7, 0.8))  # along the wall, then away from it
    for style in ("r2r", "rxr"):
        for seed in range(25):
            ins = describe(house, path, 0.0, np.random.default_rng(seed), style, ALL_FAMILIES)
            assert set(ins.landmarks) <= {2}, ins
            assert set(ins.rooms) <= {0}, ins
            assert "kitchen" not in ins.text.lower() and "piano" not in ins.text.lower()
            assert "lamp" not in ins.text.lower()

from collections import deque

import numpy as np
import pytest

from tsnav.world.floorplan import (
    EXTERIOR_WALL,
    INTERIOR_WALL,
    MIN_SIDE,
    extract_walls,
    generate_plan,
    sample_programme,
)
from tsnav.world.generator import generate_house
from tsnav.world.house import EXTERIOR, ROOM_TYPES, Rect

SEEDS = range(40)


@pytest.fixture(scope="module")
def houses():
    return [generate_house(s) for s in SEEDS]


def test_programmes_have_4_to_10_rooms_and_the_essentials():
    sizes = set()
    for s in range(300):
        types = sample_programme(np.random.default_rng(s))
        sizes.add(len(types))
        assert 4 <= len(types) <= 10
        assert {"living_room", "kitchen", "bedroom", "bathroom"} <= set(types)
        assert set(types) <= set(ROOM_TYPES)
        if len(types) >= 6:
            assert "hallway" in types
    assert sizes == set(range(4, 11))


def test_rooms_partition_the_outline(houses):
    for h in houses:
        total = sum(r.rect.area for r in h.rooms)
        assert total == pytest.approx(h.outline.area, rel=1e-6)
        for i, a in enumerate(h.rooms):
            for b in h.rooms[i + 1 :]:
                ox = min(a.rect.x1, b.rect.x1) - max(a.rect.x0, b.rect.x0)
                oy = min(a.rect.y1, b.rect.y1) - max(a.rect.y0, b.rect.y0)
                assert ox <= 1e-6 or oy <= 1e-6, f"house {h.seed}: rooms {a.id} and {b.id} overlap"


def test_room_sizes_are_realistic(houses):
    for h in houses:
        for r in h.rooms:
            short, long_ = sorted((r.rect.width, r.rect.depth))
            assert short >= MIN_SIDE[r.type] - 1e-6, (h.seed, r.type, short)
            if r.type != "hallway":
                assert long_ / short <= 2.6 + 1e-6
                assert 3.0 <= r.rect.area <= 50.0


def test_every_room_is_reachable_through_doorways(houses):
    for h in houses:
        links = {r.id: set() for r in h.rooms}
        for d in h.doors:
            a, b = d.rooms
            links[a].add(b)
            links[b].add(a)
        seen, todo = {0}, deque([0])
        while todo:
            for n in links[todo.popleft()] - seen:
                seen.add(n)
                todo.append(n)
        assert seen == set(links), f"house {h.seed}: rooms {set(links) - seen} cannot be entered"


def test_doors_sit_inside_a_wall_their_rooms_share(houses):
    for h in houses:
        for d in h.doors:
            assert d.width >= 0.9
            walls = [
                w
                for w in h.walls
                if sorted(w.rooms) == sorted(d.rooms)
                and w.axis == d.axis
                and (abs(w.y0 - d.y) < 1e-6 if w.axis == "x" else abs(w.x0 - d.x) < 1e-6)
            ]
            assert walls, f"house {h.seed}: door {d.id} is not on a wall between its rooms"
            w = walls[0]
            lo = min(w.x0, w.x1) if w.axis == "x" else min(w.y0, w.y1)
            centre = d.x if w.axis == "x" else d.y
            assert lo + d.width / 2 + 0.1 <= centre <= lo + w.length - d.width / 2 - 0.1


def test_hallway_houses_connect_rooms_through_the_hallway(houses):
    with_hall = [h for h in houses if any(r.type == "hallway" for r in h.rooms)]
    assert with_hall
    for h in with_hall:
        hall = next(r.id for r in h.rooms if r.type == "hallway")
        assert sum(hall in d.rooms for d in h.doors) >= 2


def test_walls_have_thickness_and_cover_every_boundary():
    rects = {0: Rect(0, 0, 4, 3), 1: Rect(4, 0, 8, 3), 2: Rect(0, 3, 8, 6)}
    walls = extract_walls(rects, Rect(0, 0, 8, 6))
    interior = [w for w in walls if EXTERIOR not in w.rooms]
    exterior = [w for w in walls if EXTERIOR in w.rooms]
    assert all(w.thickness == INTERIOR_WALL for w in interior)
    assert all(w.thickness == EXTERIOR_WALL for w in exterior)
    assert sum(w.length for w in exterior) == pytest.approx(2 * (8 + 6))
    assert sum(w.length for w in interior) == pytest.approx(3 + 8)
    assert {tuple(sorted(w.rooms)) for w in interior} == {(0, 1), (0, 2), (1, 2)}


def test_same_seed_same_house_and_different_seeds_differ():
    a, b, c = generate_house(7), generate_house(7), generate_house(8)
    assert a.to_dict() == b.to_dict()
    assert a.to_dict() != c.to_dict()


def test_plan_is_reproducible_from_a_generator_state():
    t1, p1 = generate_plan(np.random.default_rng(5))
    t2, p2 = generate_plan(np.random.default_rng(5))
    assert t1 == t2 and p1.rooms == p2.rooms and p1.doors == p2.doors


@pytest.mark.parametrize("seed", [-1, 2**31, 1.5, "3"])
def test_bad_seeds_are_refused(seed):
    with pytest.raises(ValueError, match="seed"):
        generate_house(seed)

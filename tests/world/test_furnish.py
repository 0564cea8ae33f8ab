import math
from collections import Counter

import pytest

from tsnav.world.catalogue import CATALOGUE
from tsnav.world.generator import generate_house

SEEDS = range(30)


@pytest.fixture(scope="module")
def houses():
    return [generate_house(s) for s in SEEDS]


def _footprint(o):
    quarter = round(o.yaw / (math.pi / 2)) % 2
    hx, hy = (o.depth / 2, o.width / 2) if quarter else (o.width / 2, o.depth / 2)
    return o.x - hx, o.y - hy, o.x + hx, o.y + hy


def test_objects_come_from_the_catalogue_with_their_words(houses):
    seen = Counter()
    for h in houses:
        for o in h.objects:
            kind = CATALOGUE[o.category]
            assert o.colour in kind.colours
            assert h.rooms[o.room].type in kind.rooms
            seen[o.category] += 1
    assert len(seen) >= 30, f"only {len(seen)} kinds placed: {sorted(seen)}"


def test_rooms_get_what_belongs_in_them(houses):
    musts = {
        "bedroom": {"bed"},
        "bathroom": {"toilet"},
        "kitchen": {"refrigerator", "stove", "kitchen_sink"},
        "living_room": {"sofa"},
        "dining_room": {"dining_table"},
        "office": {"desk"},
    }
    for h in houses:
        for r in h.rooms:
            cats = {o.category for o in h.objects if o.room == r.id}
            missing = musts.get(r.type, set()) - cats
            assert not missing, f"house {h.seed} {r.type} {r.id} lacks {missing}"


def test_objects_stand_inside_their_room_and_do_not_overlap(houses):
    for h in houses:
        floor = [o for o in h.objects if o.blocks and o.on is None]
        assert len(floor) >= 2, h.seed  # pairs to check for overlap
        for o in h.objects:
            r = h.rooms[o.room].rect
            x0, y0, x1, y1 = _footprint(o)
            assert r.x0 < x0 and x1 < r.x1 and r.y0 < y0 and y1 < r.y1, (h.seed, o)
        for i, a in enumerate(floor):
            ax0, ay0, ax1, ay1 = _footprint(a)
            for b in floor[i + 1 :]:
                bx0, by0, bx1, by1 = _footprint(b)
                overlap = max(0, min(ax1, bx1) - max(ax0, bx0)) * max(0, min(ay1, by1) - max(ay0, by0))
                assert overlap < 1e-6, f"house {h.seed}: {a.name} overlaps {b.name}"


def test_things_on_top_stand_on_a_host_in_the_same_room(houses):
    on_top = [(h, o) for h in houses for o in h.objects if o.on is not None]
    assert on_top
    for h, o in on_top:
        host = h.objects[o.on]
        assert host.room == o.room
        assert o.z == pytest.approx(host.height)
        assert not o.blocks


def test_dining_tables_get_chairs_and_beds_nightstands(houses):
    tables = [(h, o) for h in houses for o in h.objects if o.category == "dining_table"]
    assert tables
    with_chairs = sum(any(c.category == "chair" and c.room == t.room for c in h.objects) for h, t in tables)
    assert with_chairs >= 0.9 * len(tables)
    beds = [(h, o) for h in houses for o in h.objects if o.category == "bed"]
    with_stand = sum(any(c.category == "nightstand" and c.room == b.room for c in h.objects) for h, b in beds)
    assert with_stand >= len(beds) // 2

"""Tests for the object catalogue: coverage of room types, geometry inside the footprint box,
determinism and colour words."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from tsnav.world.catalogue import (
    CATALOGUE,
    COLOURS,
    ON_COUNTER_HOSTS,
    ROOM_TYPES,
    ObjectKind,
    Part,
    build_parts,
    kinds_for_room,
    part_bounds,
    priority_in,
)

EXPECTED_ROOMS = {
    "living_room",
    "kitchen",
    "dining_room",
    "bedroom",
    "bathroom",
    "office",
    "hallway",
    "laundry",
}
PRIORITY = {
    "bedroom": {"bed"},
    "kitchen": {"refrigerator", "stove", "kitchen_sink"},
    "bathroom": {"toilet"},
    "living_room": {"sofa"},
    "dining_room": {"dining_table"},
    "office": {"desk"},
    "laundry": {"washing_machine"},
}
REQUIRED = {
    "bed", "nightstand", "wardrobe", "dresser", "desk", "office_chair", "bookshelf", "sofa",
    "armchair", "coffee_table", "tv_stand", "television", "rug", "floor_lamp", "table_lamp",
    "potted_plant", "painting", "dining_table", "chair", "refrigerator", "stove", "kitchen_counter",
    "kitchen_sink", "microwave", "toilet", "bathtub", "shower", "bathroom_sink", "mirror",
    "washing_machine", "dryer", "laundry_basket", "shoe_rack", "coat_rack", "bench", "side_table",
    "trash_can", "piano", "fireplace", "wall_clock",
}  # fmt: skip
SEEDS = (0, 1, 2, 7, 123)
TOL = 1e-6
KINDS = list(CATALOGUE.values())


def _extent(p: Part) -> tuple[np.ndarray, np.ndarray]:
    """Independent re-implementation of a part's axis-aligned extent."""
    c = np.array(p.pos, dtype=float)
    if p.shape in ("box", "ellipsoid"):
        assert len(p.size) == 3
        half = np.array(p.size, dtype=float)
    elif p.shape == "sphere":
        assert len(p.size) == 1
        half = np.repeat(float(p.size[0]), 3)
    elif p.shape in ("cylinder", "capsule"):
        assert len(p.size) == 2
        r, hl = p.size
        long = hl + (r if p.shape == "capsule" else 0.0)
        half = np.array([r, r, r], dtype=float)
        half[{"x": 0, "y": 1, "z": 2}[p.axis]] = long
    else:
        raise AssertionError(f"unknown shape {p.shape}")
    return c - half, c + half


def _size_grid(kind: ObjectKind):
    """All 8 corners of the size box plus the middle."""
    ranges = (kind.width, kind.depth, kind.height)
    yield from itertools.product(*ranges)
    yield tuple((lo + hi) / 2 for lo, hi in ranges)


def test_catalogue_is_large_and_complete():
    assert len(CATALOGUE) >= 34
    missing = REQUIRED - set(CATALOGUE)
    assert not missing, missing
    for name, kind in CATALOGUE.items():
        assert kind.category == name
        assert name.isidentifier() and name == name.lower()


def test_room_types_exact():
    assert set(ROOM_TYPES) == EXPECTED_ROOMS
    used = {r for k in KINDS for r in k.rooms}
    assert used == EXPECTED_ROOMS
    for kind in KINDS:
        assert kind.rooms, kind.category
        assert all(w in (1, 2) for w in kind.rooms.values()), kind.category


@pytest.mark.parametrize("room", sorted(EXPECTED_ROOMS))
def test_every_room_has_kinds(room):
    kinds = kinds_for_room(room)
    assert len(kinds) >= 3
    assert all(room in k.rooms for k in kinds)
    assert len({k.category for k in kinds}) == len(kinds)
    # nothing left out
    assert {k.category for k in kinds} == {k.category for k in KINDS if room in k.rooms}
    # floor furniture that blocks exists in every room
    assert any(k.blocks and k.anchor in ("wall", "corner", "middle") for k in kinds)


@pytest.mark.parametrize("room,cats", sorted(PRIORITY.items()))
def test_priority_kinds(room, cats):
    kinds = kinds_for_room(room)
    names = [k.category for k in kinds]
    for cat in cats:
        kind = CATALOGUE[cat]
        assert cat in names
        assert kind.priority
        assert kind.rooms[room] == 2
        assert priority_in(kind, room)
    # priority kinds come first
    flags = [priority_in(k, room) for k in kinds]
    assert flags == sorted(flags, reverse=True)


def test_priority_only_where_common():
    assert not priority_in(CATALOGUE["sofa"], "bedroom")
    assert not priority_in(CATALOGUE["desk"], "bedroom")
    assert not priority_in(CATALOGUE["chair"], "dining_room")


def test_unknown_room_type_rejected():
    with pytest.raises(ValueError):
        kinds_for_room("garage")


def test_colours_are_valid_and_distinct():
    assert 12 <= len(COLOURS) <= 18
    for required in ("white", "black", "grey", "brown", "beige", "red", "blue", "green", "yellow", "silver"):
        assert required in COLOURS
    for name, rgb in COLOURS.items():
        assert len(rgb) == 3 and all(0.0 <= v <= 1.0 for v in rgb), name
    names = list(COLOURS)
    for a, b in itertools.combinations(names, 2):
        dist = np.linalg.norm(np.subtract(COLOURS[a], COLOURS[b]))
        assert dist > 0.2, (a, b, dist)
    # named tones look like their names
    r, g, b = COLOURS["red"]
    assert r > 0.6 and g < 0.25 and b < 0.25
    assert min(COLOURS["white"]) > 0.85 and max(COLOURS["black"]) < 0.15
    s = COLOURS["silver"]
    assert min(s) > 0.65 and max(s) < 0.85


@pytest.mark.parametrize("kind", KINDS, ids=lambda k: k.category)
def test_kind_fields(kind):
    assert kind.anchor in ("wall", "corner", "middle", "wall_mount", "on_counter")
    assert kind.colours and all(c in COLOURS for c in kind.colours)
    assert len(set(kind.colours)) == len(kind.colours)
    for lo, hi in (kind.width, kind.depth, kind.height):
        assert 0 < lo <= hi
    assert kind.width[1] <= 2.6 and kind.depth[1] <= 2.2 and kind.height[1] <= 2.3
    if kind.anchor == "wall_mount":
        assert not kind.blocks
        assert kind.depth[1] <= 0.15
        assert 0.5 <= kind.mount_height[0] <= kind.mount_height[1]
        assert kind.mount_height[1] + kind.height[1] <= 2.4  # below the lowest ceiling (2.5 m)
    else:
        assert kind.mount_height == (0.0, 0.0)
    if kind.anchor == "on_counter":
        assert kind.category in ON_COUNTER_HOSTS
    hash(kind)  # usable in sets


@pytest.mark.parametrize("kind", KINDS, ids=lambda k: k.category)
def test_parts_inside_footprint_box(kind):
    for (w, d, h), seed in itertools.product(_size_grid(kind), SEEDS):
        colour = kind.colours[seed % len(kind.colours)]
        parts = build_parts(kind, w, d, h, colour, np.random.default_rng(seed))
        assert 2 <= len(parts) <= 24, (kind.category, len(parts))
        for p in parts:
            assert isinstance(p, Part)
            assert all(s > 0 for s in p.size), (kind.category, p)
            assert len(p.pos) == 3 and len(p.rgba) == 4
            assert all(0.0 <= v <= 1.0 for v in p.rgba), (kind.category, p)
            assert p.axis in ("x", "y", "z")
            lo, hi = _extent(p)
            assert lo[0] >= -w / 2 - TOL and hi[0] <= w / 2 + TOL, (kind.category, (w, d, h), seed, p)
            assert lo[1] >= -d / 2 - TOL and hi[1] <= d / 2 + TOL, (kind.category, (w, d, h), seed, p)
            assert lo[2] >= -TOL and hi[2] <= h + TOL, (kind.category, (w, d, h), seed, p)
            mlo, mhi = part_bounds(p)
            np.testing.assert_allclose(mlo, lo)
            np.testing.assert_allclose(mhi, hi)


@pytest.mark.parametrize("kind", KINDS, ids=lambda k: k.category)
def test_parts_fill_the_box(kind):
    """The object reaches its nominal size (no object floats far inside its box)."""
    w, d, h = (float(np.mean(r)) for r in (kind.width, kind.depth, kind.height))
    parts = build_parts(kind, w, d, h, kind.colours[0], 0)
    lo = np.min([_extent(p)[0] for p in parts], axis=0)
    hi = np.max([_extent(p)[1] for p in parts], axis=0)
    size = hi - lo
    assert size[0] >= 0.6 * w and size[1] >= 0.5 * d and size[2] >= 0.6 * h, (kind.category, size)
    if kind.anchor not in ("wall_mount",):
        assert lo[2] <= 1e-6, kind.category  # stands on the floor / host


@pytest.mark.parametrize("kind", KINDS, ids=lambda k: k.category)
def test_build_is_deterministic(kind):
    w, d, h = (lo for lo, _ in (kind.width, kind.depth, kind.height))
    for seed in SEEDS:
        a = build_parts(kind, w, d, h, kind.colours[-1], np.random.default_rng(seed))
        b = build_parts(kind, w, d, h, kind.colours[-1], np.random.default_rng(seed))
        c = build_parts(kind, w, d, h, kind.colours[-1], seed)
        assert a == b == c


@pytest.mark.parametrize("kind", KINDS, ids=lambda k: k.category)
def test_main_colour_is_visible(kind):
    """Each allowed colour word shows on some part (possibly shaded/lightened a little)."""
    w, d, h = (float(np.mean(r)) for r in (kind.width, kind.depth, kind.height))
    for colour in kind.colours:
        target = np.array(COLOURS[colour])
        parts = build_parts(kind, w, d, h, colour, 3)
        best = min(np.linalg.norm(np.array(p.rgba[:3]) - target) for p in parts)
        assert best < 0.3, (kind.category, colour, best)


def test_build_parts_rejects_bad_input():
    kind = CATALOGUE["sofa"]
    with pytest.raises(ValueError):
        build_parts(kind, 2.0, 0.9, 0.85, "mauve", 0)
    with pytest.raises(ValueError):
        build_parts(kind, 0.0, 0.9, 0.85, "red", 0)


def test_flat_and_non_blocking():
    for cat in ("rug", "bath_mat"):
        k = CATALOGUE[cat]
        assert not k.blocks and k.height[1] <= 0.03
    for cat in ("painting", "mirror", "television", "wall_clock", "towel_rack"):
        assert CATALOGUE[cat].anchor == "wall_mount"
    assert CATALOGUE["painting"].multiple and CATALOGUE["chair"].multiple
    assert CATALOGUE["kitchen_counter"].multiple
    assert CATALOGUE["bed"].blocks and CATALOGUE["sofa"].blocks


def test_on_counter_hosts_fit():
    on_counter = {k.category for k in KINDS if k.anchor == "on_counter"}
    assert set(ON_COUNTER_HOSTS) == on_counter
    assert {"table_lamp", "microwave"} <= on_counter
    for cat, hosts in ON_COUNTER_HOSTS.items():
        small = CATALOGUE[cat]
        assert hosts
        for host in hosts:
            big = CATALOGUE[host]
            assert big.anchor in ("wall", "middle", "corner")
            assert small.width[1] <= big.width[0] and small.depth[1] <= big.depth[0], (cat, host)
            # the host shares a room with the small object
            assert set(small.rooms) & set(big.rooms), (cat, host)


def test_kitchen_run_lines_up():
    """Counters, stove and sink share depth and worktop height."""
    counter = CATALOGUE["kitchen_counter"]
    for cat in ("stove", "dishwasher"):
        assert CATALOGUE[cat].height == counter.height
        assert CATALOGUE[cat].depth == counter.depth
    assert CATALOGUE["kitchen_sink"].depth == counter.depth
    # the sink's worktop (its stone slab) is at counter height
    sink = CATALOGUE["kitchen_sink"]
    w, d, h = sink.width[0], sink.depth[0], sink.height[0]
    parts = build_parts(sink, w, d, h, "white", 0)
    slab = max((p for p in parts if p.shape == "box"), key=lambda p: p.size[0] * p.size[1])
    assert slab.pos[2] + slab.size[2] == pytest.approx(counter.height[0])


# --- specific recognisable features -------------------------------------------------------


def _parts(cat, colour=None, seed=0, which=0):
    k = CATALOGUE[cat]
    w, d, h = (r[which] for r in (k.width, k.depth, k.height))
    return build_parts(k, w, d, h, colour or k.colours[0], seed), (w, d, h)


def test_back_is_minus_y():
    # bed headboard and sofa back: the part reaching full height sits at the back
    for cat in ("bed", "sofa", "armchair", "chair", "toilet"):
        parts, _ = _parts(cat)
        tallest = max(parts, key=lambda p: _extent(p)[1][2])
        assert tallest.pos[1] < 0, cat


def test_front_features_face_plus_y():
    for cat in ("refrigerator", "wardrobe", "stove", "washing_machine", "dresser"):
        parts, (_w, d, _h) = _parts(cat)
        front = max(_extent(p)[1][1] for p in parts)
        assert front == pytest.approx(d / 2), cat
        # something small (handle, window, door) stands proud of the main body at the front
        assert any(_extent(p)[0][1] > 0.2 * d for p in parts), cat


def test_washing_machine_round_door():
    parts, _ = _parts("washing_machine")
    assert any(p.shape == "cylinder" and p.axis == "y" and p.size[0] > 0.12 for p in parts)


def test_shower_has_translucent_glass():
    parts, _ = _parts("shower")
    assert sum(1 for p in parts if p.rgba[3] < 0.5) >= 2


def test_tv_has_dark_screen():
    for cat in ("tv_stand", "television"):
        parts, _ = _parts(cat, "silver" if cat == "television" else "white")
        assert any(max(p.rgba[:3]) < 0.1 for p in parts), cat


def test_plant_leaves_green_whatever_the_pot():
    for colour in CATALOGUE["potted_plant"].colours:
        parts, _ = _parts("potted_plant", colour, seed=5)
        greens = [p for p in parts if p.rgba[1] > p.rgba[0] + 0.1 and p.rgba[1] > p.rgba[2] + 0.1]
        assert len(greens) >= 3, colour


def test_stove_has_four_burners_on_black_top():
    parts, (_w, _d, h) = _parts("stove", "white")
    burners = [p for p in parts if p.shape == "cylinder" and p.axis == "z" and _extent(p)[1][2] >= h - 1e-9]
    assert len(burners) == 4


def test_rng_varies_details():
    a, _ = _parts("bookshelf", seed=0)
    b, _ = _parts("bookshelf", seed=1)
    assert a != b


def test_realistic_sizes():
    k = CATALOGUE
    assert k["bed"].width[0] >= 1.4 and k["bed"].width[1] <= 1.8 and k["bed"].depth[0] >= 2.0
    assert k["refrigerator"].height[0] >= 1.7 and k["refrigerator"].height[1] <= 1.9
    assert k["sofa"].width[0] >= 1.8 and k["sofa"].width[1] <= 2.4
    assert k["dining_table"].height[0] <= 0.75 <= k["dining_table"].height[1]
    assert k["chair"].width[0] >= 0.42 and k["chair"].width[1] <= 0.48
    assert k["toilet"].width[0] <= 0.38 <= k["toilet"].width[1]
    assert set(k["toilet"].colours) == {"white"}
    assert set(k["refrigerator"].colours) <= {"white", "silver", "black"}
    assert len(k["sofa"].colours) >= 8

"""tsnav.world.topdown: the top-down map of a generated house (its size, north-up pixel frame, rooms,
walls and doorways in their colours, a path and the agent drawn where they are), and the panorama strip
(its shape, and the views laid out as a person turning would see them)."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

from tsnav.world.generator import generate_house
from tsnav.world.topdown import ROOM_TINT, MapCanvas, draw_house, panorama_strip

SEED = 3
PATH_COLOUR = (255, 0, 255)  # no room, wall, door or object is drawn in it
AGENT_COLOUR = (0, 160, 0)


@pytest.fixture(scope="module")
def house():
    return generate_house(SEED)


@pytest.fixture
def canvas(house):
    return draw_house(house)


def colour_at(canvas: MapCanvas, x: float, y: float) -> tuple[int, ...]:
    u, v = canvas.px(x, y)
    return tuple(int(c) for c in canvas.image[v, u])


def test_the_map_is_an_rgb_image_the_size_of_the_outline_and_its_margin(house, canvas):
    o = house.outline
    assert canvas.image.dtype == np.uint8
    assert canvas.image.shape == (int((o.depth + 0.8) * 60), int((o.width + 0.8) * 60), 3)
    half = draw_house(house, ppm=30)
    assert half.image.shape == (int((o.depth + 0.8) * 30), int((o.width + 0.8) * 30), 3)


def test_the_pixel_frame_puts_north_up_and_the_outline_inside_its_margin(house, canvas):
    o = house.outline
    assert canvas.px(o.x0, o.y1) == (24, 24)  # the north-west corner, 0.4 m in from the image's corner
    assert canvas.px(o.x1, o.y0) == (round((o.width + 0.4) * 60), round((o.depth + 0.4) * 60))
    u, v = canvas.px(2.0, 2.0)
    assert canvas.px(3.0, 2.0) == (u + 60, v)  # east is to the right
    assert canvas.px(2.0, 3.0) == (u, v - 60)  # north is up
    assert colour_at(canvas, o.x0 - 0.35, o.y0 - 0.35) == (255, 255, 255)  # the margin stays white


def test_each_room_is_mostly_its_type_tint(house, canvas):
    for room in house.rooms:
        r = room.rect
        u0, v0 = canvas.px(r.x0 + 0.15, r.y1 - 0.15)  # inside its walls
        u1, v1 = canvas.px(r.x1 - 0.15, r.y0 + 0.15)
        pixels = canvas.image[v0:v1, u0:u1].reshape(-1, 3)
        colours, counts = np.unique(pixels, axis=0, return_counts=True)
        assert tuple(int(c) for c in colours[np.argmax(counts)]) == ROOM_TINT[room.type], room.name


def test_walls_are_dark_and_doorways_are_drawn_across_them(house, canvas):
    for door in house.doors:
        want = ROOM_TINT["hallway"] if door.kind == "opening" else (170, 120, 60)
        assert colour_at(canvas, door.x, door.y) == want
    far_from_doors = 0
    for wall in house.walls:
        mx, my = (wall.x0 + wall.x1) / 2, (wall.y0 + wall.y1) / 2
        if all(math.hypot(mx - d.x, my - d.y) > d.width / 2 + 0.3 for d in house.doors):
            far_from_doors += 1
            assert colour_at(canvas, mx, my) == (40, 40, 40)
    assert far_from_doors >= 4


def test_a_path_is_drawn_through_the_points_it_is_given(house, canvas):
    pts = np.array([room.rect.centre for room in house.rooms[:3]])
    before = canvas.image.copy()
    canvas.polyline(pts, PATH_COLOUR, thickness=3)
    for (ax, ay), (bx, by) in itertools.pairwise(pts):
        for t in (0.25, 0.5, 0.75):
            assert colour_at(canvas, ax + t * (bx - ax), ay + t * (by - ay)) == PATH_COLOUR
    # and nowhere else: every pixel it changed lies within a few pixels of a segment (3 wide, anti-aliased)
    changed = np.argwhere((canvas.image != before).any(axis=-1))
    segs = [(canvas.px(*a), canvas.px(*b)) for a, b in itertools.pairwise(pts)]

    def off_path(v: int, u: int) -> float:
        best = math.inf
        for (u0, v0), (u1, v1) in segs:
            du, dv = u1 - u0, v1 - v0
            t = min(1.0, max(0.0, ((u - u0) * du + (v - v0) * dv) / (du * du + dv * dv)))
            best = min(best, math.hypot(u - u0 - t * du, v - v0 - t * dv))
        return best

    assert (
        len(changed) > 0 and max(off_path(v, u) for v, u in changed) <= 4
    )  # half its width and the smoothing


def test_a_path_of_fewer_than_two_points_draws_nothing(canvas):
    before = canvas.image.copy()
    canvas.polyline(np.zeros((0, 2)), PATH_COLOUR)
    canvas.polyline(np.array([[2.0, 2.0]]), PATH_COLOUR)
    assert np.array_equal(canvas.image, before)


def test_the_agent_is_a_disc_at_its_position_with_an_arrow_along_its_heading(house, canvas):
    x, y = house.rooms[0].rect.centre
    for heading in (0.0, math.pi / 2, 2.5):
        c = draw_house(house, labels=False)
        c.agent(x, y, heading, AGENT_COLOUR)
        assert colour_at(c, x, y) == AGENT_COLOUR
        ahead = colour_at(c, x + 0.35 * math.cos(heading), y + 0.35 * math.sin(heading))
        behind = colour_at(c, x - 0.35 * math.cos(heading), y - 0.35 * math.sin(heading))
        assert ahead == AGENT_COLOUR and behind != AGENT_COLOUR, heading


def test_labels_are_written_only_when_asked_for(house):
    black = (0, 0, 0)  # room names are written in black; nothing else on the map is
    assert (draw_house(house).image == black).all(axis=-1).any()
    assert not (draw_house(house, labels=False).image == black).all(axis=-1).any()


def test_bgr_is_a_copy_with_the_channels_reversed(canvas):
    bgr = canvas.bgr()
    assert np.array_equal(bgr, canvas.image[..., ::-1])
    bgr[:] = 0
    assert canvas.image.max() == 255  # the canvas is untouched


def views(n: int = 12, h: int = 6, w: int = 8) -> np.ndarray:
    """n views, view i filled with the value 10 * i (never the strip's white)."""
    return np.stack([np.full((h, w, 3), 10 * i, np.uint8) for i in range(n)])


def test_the_strip_puts_twelve_views_side_by_side_with_white_gaps():
    strip = panorama_strip(views())
    assert strip.shape == (6, 12 * 8 + 11 * 2, 3) and strip.dtype == np.uint8
    for k in range(11):
        gap = strip[:, k * 10 + 8 : k * 10 + 10]
        assert (gap == 255).all()
    assert panorama_strip(views(), gap=0).shape == (6, 96, 3)


def test_the_strip_has_view_0_in_the_middle_and_clockwise_views_to_its_right():
    strip = panorama_strip(views())
    order = [int(strip[0, k * 10, 0]) // 10 for k in range(12)]
    assert order.index(0) == 5  # of 12 places, the sixth: five views to its left, six to its right
    assert order[4] == 11 and order[6] == 1  # 30 degrees anticlockwise on the left, clockwise on the right
    assert all((b - a) % 12 == 1 for a, b in itertools.pairwise(order))
    for k, i in enumerate(order):  # each view whole, not a slice of one
        assert (strip[:, k * 10 : k * 10 + 8] == 10 * i).all()

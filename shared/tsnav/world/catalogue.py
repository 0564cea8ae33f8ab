"""Catalogue of furniture and fixtures for procedurally generated houses.

Each :class:`ObjectKind` says which room types it belongs in (ProcTHOR-style weights: 2 common,
1 occasional), how it is anchored, its realistic size ranges and allowed colour words, and has a
``build`` function that turns a sampled size and colour into a handful of MuJoCo primitive
:class:`Part` s, composed so that a person can tell what the object is in a 224x224 view.

Local frame of every object (the placement code relies on it):

* origin at the centre of the floor footprint, at floor level ``z = 0``;
* local +x along the width, local +y out of the object's FRONT (away from the wall it stands
  against), local -y its back, z up;
* every part lies inside ``|x| <= w/2``, ``|y| <= d/2``, ``0 <= z <= h``.

For ``wall_mount`` kinds ``z = 0`` is the object's bottom edge (placement adds ``mount_height``),
and the -y face is the one against the wall. For ``on_counter`` kinds ``z = 0`` is the host's top
surface; every host listed in :data:`ON_COUNTER_HOSTS` has its top surface at ``z = h``.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from types import MappingProxyType
from typing import Literal

import numpy as np

from tsnav.world.house import ROOM_TYPES

Shape = Literal["box", "cylinder", "sphere", "capsule", "ellipsoid"]
Anchor = Literal["wall", "corner", "middle", "wall_mount", "on_counter"]
RGBA = tuple[float, float, float, float]


@dataclass(frozen=True)
class Part:
    """One visual primitive in the object's local frame."""

    shape: Shape
    # MuJoCo `size` semantics: box half-extents (3), cylinder/capsule (radius, half-length),
    # sphere (radius,), ellipsoid (3 radii).
    size: tuple[float, ...]
    pos: tuple[float, float, float]
    rgba: tuple[float, float, float, float]
    # Direction of a cylinder/capsule's long axis ("y" e.g. for a washing machine's round door).
    axis: Literal["z", "x", "y"] = "z"


def part_bounds(part: Part) -> tuple[np.ndarray, np.ndarray]:
    """Axis-aligned (lo, hi) corners of a part in the object's local frame."""
    pos = np.asarray(part.pos, dtype=float)
    s = part.size
    if part.shape == "box" or part.shape == "ellipsoid":
        half = np.array(s[:3], dtype=float)
    elif part.shape == "sphere":
        half = np.full(3, float(s[0]))
    elif part.shape in ("cylinder", "capsule"):
        r, hl = float(s[0]), float(s[1])
        along = hl + r if part.shape == "capsule" else hl
        half = np.full(3, r)
        half["xyz".index(part.axis)] = along
    else:  # pragma: no cover - Shape is a closed Literal
        raise ValueError(f"unknown shape {part.shape!r}")
    return pos - half, pos + half


# --------------------------------------------------------------------------------------------
# Colours
# --------------------------------------------------------------------------------------------

# Realistic tones under warm indoor light; each is distinct enough to name by eye.
COLOURS: dict[str, tuple[float, float, float]] = {
    "white": (0.92, 0.92, 0.89),
    "black": (0.07, 0.07, 0.08),
    "grey": (0.45, 0.46, 0.48),
    "silver": (0.76, 0.77, 0.80),
    "brown": (0.45, 0.28, 0.15),
    "beige": (0.84, 0.76, 0.60),
    "red": (0.74, 0.11, 0.10),
    "pink": (0.93, 0.56, 0.68),
    "orange": (0.92, 0.47, 0.10),
    "yellow": (0.93, 0.80, 0.16),
    "green": (0.20, 0.54, 0.24),
    "teal": (0.05, 0.49, 0.50),
    "blue": (0.15, 0.36, 0.76),
    "navy": (0.10, 0.14, 0.36),
    "purple": (0.45, 0.22, 0.60),
}

# Fixed secondary tones.
WOOD: RGBA = (0.55, 0.37, 0.22, 1.0)
DARK_WOOD: RGBA = (0.30, 0.19, 0.11, 1.0)
LIGHT_WOOD: RGBA = (0.78, 0.62, 0.43, 1.0)
CHROME: RGBA = (0.80, 0.81, 0.84, 1.0)
DARK_METAL: RGBA = (0.22, 0.22, 0.24, 1.0)
BLACK_PLASTIC: RGBA = (0.06, 0.06, 0.07, 1.0)
SCREEN: RGBA = (0.03, 0.04, 0.06, 1.0)
PORCELAIN: RGBA = (0.96, 0.96, 0.95, 1.0)
LINEN: RGBA = (0.96, 0.95, 0.91, 1.0)
GLASS: RGBA = (0.75, 0.88, 0.93, 0.3)
MIRROR_GLASS: RGBA = (0.74, 0.82, 0.88, 1.0)
STEEL: RGBA = (0.66, 0.68, 0.71, 1.0)
STONE: RGBA = (0.56, 0.53, 0.49, 1.0)
SOIL: RGBA = (0.24, 0.16, 0.10, 1.0)
GOLD: RGBA = (0.76, 0.60, 0.26, 1.0)
LEAF_GREENS: tuple[RGBA, ...] = (
    (0.14, 0.40, 0.14, 1.0),
    (0.20, 0.50, 0.19, 1.0),
    (0.11, 0.33, 0.13, 1.0),
    (0.28, 0.54, 0.21, 1.0),
)
# Accent colours for secondary, rng-chosen details (books, cushions, painting shapes, clothes).
_ACCENTS: tuple[str, ...] = (
    "red",
    "navy",
    "green",
    "beige",
    "brown",
    "teal",
    "yellow",
    "orange",
    "white",
    "black",
    "blue",
    "purple",
    "pink",
    "grey",
)

ALL_COLOURS: tuple[str, ...] = tuple(COLOURS)
FABRIC_COLOURS: tuple[str, ...] = (
    "grey",
    "beige",
    "brown",
    "black",
    "white",
    "blue",
    "navy",
    "green",
    "teal",
    "red",
    "yellow",
    "orange",
    "pink",
    "purple",
)
WOOD_COLOURS: tuple[str, ...] = ("brown", "white", "black", "beige", "grey")
APPLIANCE_COLOURS: tuple[str, ...] = ("white", "silver", "black")

# Kitchen run: counters, stove, dishwasher and sink share depth and worktop height so adjacent
# units line up; the kitchen sink's height adds its faucet above the worktop.
COUNTER_HEIGHT = 0.90
COUNTER_DEPTH = 0.62
SINK_FAUCET_HEIGHT = 0.30
VANITY_FAUCET_HEIGHT = 0.20


def _rgba(c: Sequence[float], a: float | None = None) -> RGBA:
    alpha = float(c[3]) if a is None and len(c) > 3 else (1.0 if a is None else a)
    r, g, b = (float(np.clip(v, 0.0, 1.0)) for v in c[:3])
    return (r, g, b, float(np.clip(alpha, 0.0, 1.0)))


def _shade(c: Sequence[float], f: float) -> RGBA:
    """Darken (f < 1: multiply) or lighten (f > 1: move (f-1) of the way towards white)."""
    rgb = np.asarray(c[:3], dtype=float)
    rgb = rgb * f if f <= 1.0 else rgb + (1.0 - rgb) * min(f - 1.0, 1.0)
    return _rgba((*rgb, c[3] if len(c) > 3 else 1.0))


def _word(name: str, a: float = 1.0) -> RGBA:
    return _rgba(COLOURS[name], a)


def _luma(c: Sequence[float]) -> float:
    return 0.3 * c[0] + 0.59 * c[1] + 0.11 * c[2]


def _handle_for(c: Sequence[float]) -> RGBA:
    """A handle tone that contrasts with the surface it is mounted on."""
    return DARK_METAL if _luma(c) > 0.55 else CHROME


def _pick(rng: np.random.Generator, seq: Sequence):
    return seq[int(rng.integers(len(seq)))]


def _accent(rng: np.random.Generator, avoid: Sequence[float] | None = None) -> RGBA:
    """A random accent colour that is not too close to ``avoid``."""
    for _ in range(8):
        c = _word(_pick(rng, _ACCENTS))
        if avoid is None or np.linalg.norm(np.subtract(c[:3], avoid[:3])) > 0.25:
            return c
    return c


# --------------------------------------------------------------------------------------------
# Part helpers (all take extents, which makes staying inside the footprint box easy)
# --------------------------------------------------------------------------------------------


def _box(x0: float, x1: float, y0: float, y1: float, z0: float, z1: float, c: Sequence[float]) -> Part:
    return Part(
        "box",
        (abs(x1 - x0) / 2, abs(y1 - y0) / 2, abs(z1 - z0) / 2),
        ((x0 + x1) / 2, (y0 + y1) / 2, (z0 + z1) / 2),
        _rgba(c),
    )


def _cyl_z(x: float, y: float, z0: float, z1: float, r: float, c: Sequence[float]) -> Part:
    return Part("cylinder", (r, abs(z1 - z0) / 2), (x, y, (z0 + z1) / 2), _rgba(c), "z")


def _cyl_y(x: float, z: float, y0: float, y1: float, r: float, c: Sequence[float]) -> Part:
    return Part("cylinder", (r, abs(y1 - y0) / 2), (x, (y0 + y1) / 2, z), _rgba(c), "y")


def _cyl_x(y: float, z: float, x0: float, x1: float, r: float, c: Sequence[float]) -> Part:
    return Part("cylinder", (r, abs(x1 - x0) / 2), ((x0 + x1) / 2, y, z), _rgba(c), "x")


def _sphere(x: float, y: float, z: float, r: float, c: Sequence[float]) -> Part:
    return Part("sphere", (r,), (x, y, z), _rgba(c))


def _ell(x: float, y: float, z: float, rx: float, ry: float, rz: float, c: Sequence[float]) -> Part:
    return Part("ellipsoid", (rx, ry, rz), (x, y, z), _rgba(c))


def _legs(
    x_half: float, y_half: float, z0: float, z1: float, t: float, c: Sequence[float], y_off: float = 0.0
) -> list[Part]:
    """Four square legs of side ``t`` whose outer faces touch |x| = x_half, |y| = y_half."""
    out = []
    for sx in (-1, 1):
        for sy in (-1, 1):
            xa, xb = sorted((sx * x_half, sx * (x_half - t)))
            ya, yb = sorted((y_off + sy * y_half, y_off + sy * (y_half - t)))
            out.append(_box(xa, xb, ya, yb, z0, z1, c))
    return out


PANEL_T = 0.017  # thickness of a door/drawer front
HANDLE_T = 0.016  # how far a handle stands off a front


def _fronts(
    x0: float,
    x1: float,
    z0: float,
    z1: float,
    y_face: float,
    nx: int,
    nz: int,
    c: Sequence[float],
    handle: Sequence[float] | None,
    style: Literal["drawer", "door", "knob"] = "drawer",
    gap: float = 0.008,
    facing: int = 1,
) -> list[Part]:
    """A grid of door/drawer fronts on a face, with handles.

    Fronts occupy y in [y_face, y_face + PANEL_T] and handles [.. + PANEL_T, .. + PANEL_T + HANDLE_T]
    (mirrored when ``facing`` is -1, for a face looking towards -y).
    """
    out: list[Part] = []
    cw, ch = (x1 - x0) / nx, (z1 - z0) / nz
    p0, p1 = y_face, y_face + facing * PANEL_T
    h0, h1 = p1, p1 + facing * HANDLE_T
    for i in range(nx):
        for j in range(nz):
            px0, px1 = x0 + i * cw + gap / 2, x0 + (i + 1) * cw - gap / 2
            pz0, pz1 = z0 + j * ch + gap / 2, z0 + (j + 1) * ch - gap / 2
            out.append(_box(px0, px1, p0, p1, pz0, pz1, c))
            if handle is None:
                continue
            mx, mz = (px0 + px1) / 2, (pz0 + pz1) / 2
            if style == "drawer":
                hw = min(0.3 * (px1 - px0), 0.12)
                hz = min(0.011, 0.2 * (pz1 - pz0))
                out.append(_box(mx - hw, mx + hw, h0, h1, mz - hz, mz + hz, handle))
            elif style == "door":
                # vertical bar near the edge closest to the centre line of the unit
                centre = (x0 + x1) / 2
                hx = px1 - 0.05 if nx == 1 or mx <= centre else px0 + 0.05
                hl = min(0.12, 0.3 * (pz1 - pz0))
                hz = pz1 - max(hl + 0.05, 0.25 * (pz1 - pz0)) if pz1 - pz0 > 0.6 else mz
                out.append(_box(hx - 0.01, hx + 0.01, h0, h1, hz - hl, hz + hl, handle))
            else:
                k = min(0.015, 0.25 * (pz1 - pz0))
                out.append(_box(mx - k, mx + k, h0, h1, mz - k, mz + k, handle))
    return out


# --------------------------------------------------------------------------------------------
# Builders: (w, d, h, main rgba, rng) -> parts
# --------------------------------------------------------------------------------------------

Builder = Callable[[float, float, float, np.ndarray, np.random.Generator], list[Part]]


def _bed(w, d, h, c, rng):
    """Bed with its headboard at the back, a linen mattress and pillows, a blanket in the main colour and
    sometimes a darker cushion."""
    hw, hd = w / 2, d / 2
    frame = _pick(rng, (WOOD, DARK_WOOD, LIGHT_WOOD))
    hb = 0.07  # headboard thickness
    base_top = 0.30
    mat_top = min(0.52, h - 0.2)
    y_pillow = -hd + hb + 0.04
    y_blanket = y_pillow + 0.45
    parts = [
        _box(-hw, hw, -hd, -hd + hb, 0.0, h, frame),  # headboard
        _box(-hw, hw, -hd + hb, hd, 0.0, base_top, _shade(frame, 0.85)),  # base
        _box(-hw + 0.03, hw - 0.03, -hd + hb, hd - 0.03, base_top, mat_top, LINEN),  # mattress
        _box(-hw, hw, y_blanket, hd, mat_top - 0.14, mat_top + 0.03, c),  # blanket (main colour)
        _box(-hw + 0.005, hw - 0.005, y_blanket, y_blanket + 0.16, mat_top + 0.03, mat_top + 0.045, LINEN),
    ]
    n = 1 if w < 1.25 else 2
    pillow = LINEN if rng.random() < 0.6 else _shade(c, 1.55)
    span = (w - 0.14) / n
    for i in range(n):
        cx = -hw + 0.07 + (i + 0.5) * span
        parts.append(_ell(cx, y_pillow + 0.17, mat_top + 0.07, span / 2 - 0.02, 0.17, 0.07, pillow))
    if rng.random() < 0.5:  # decorative cushion in a darker shade of the blanket
        parts.append(_ell(0.0, y_pillow + 0.36, mat_top + 0.09, 0.2, 0.06, 0.09, _shade(c, 0.65)))
    return parts


def _nightstand(w, d, h, c, rng):
    """Bedside cabinet with two knobbed drawers, or one drawer over an open niche."""
    hw, hd = w / 2, d / 2
    yf = hd - PANEL_T - HANDLE_T
    parts = [
        _box(-hw + 0.01, hw - 0.01, -hd, yf, 0.0, h - 0.025, c),
        _box(-hw, hw, -hd, hd, h - 0.025, h, _shade(c, 0.9)),
    ]
    front = _shade(c, 1.08)
    handle = _handle_for(c)
    if rng.random() < 0.5:
        parts += _fronts(-hw + 0.03, hw - 0.03, 0.05, h - 0.04, yf, 1, 2, front, handle, "knob")
    else:  # one drawer over an open niche
        z_mid = 0.55 * h
        parts += _fronts(-hw + 0.03, hw - 0.03, z_mid, h - 0.04, yf, 1, 1, front, handle, "knob")
        parts.append(_box(-hw + 0.03, hw - 0.03, yf - 0.005, yf + 0.001, 0.05, z_mid - 0.02, DARK_WOOD))
    return parts


def _wardrobe(w, d, h, c, rng):
    hw, hd = w / 2, d / 2
    yf = hd - PANEL_T - HANDLE_T
    n = 2 if w < 1.3 else 3
    parts = [
        _box(-hw + 0.02, hw - 0.02, -hd, yf, 0.0, 0.08, _shade(c, 0.55)),  # plinth
        _box(-hw, hw, -hd, yf, 0.08, h, c),  # carcass
    ]
    parts += _fronts(-hw + 0.02, hw - 0.02, 0.1, h - 0.03, yf, n, 1, _shade(c, 1.06), _handle_for(c), "door")
    return parts


def _dresser(w, d, h, c, rng):
    hw, hd = w / 2, d / 2
    yf = hd - PANEL_T - HANDLE_T
    rows = int(rng.integers(3, 5))
    parts = [
        _box(-hw + 0.015, hw - 0.015, -hd, yf, 0.0, h - 0.03, c),
        _box(-hw, hw, -hd, hd, h - 0.03, h, _shade(c, 0.88)),
    ]
    parts += _fronts(-hw + 0.035, hw - 0.035, 0.07, h - 0.045, yf, 1, rows, _shade(c, 1.07), _handle_for(c))
    return parts


def _desk(w, d, h, c, rng):
    """Desk top in the main colour on four legs with a modesty panel, or (wide desks, half the time) a
    drawer pedestal at the +x end in place of two legs."""
    hw, hd = w / 2, d / 2
    top_t = 0.03
    leg_c = _pick(rng, (_shade(c, 0.8), DARK_METAL, CHROME))
    parts = [_box(-hw, hw, -hd, hd, h - top_t, h, c)]
    if rng.random() < 0.5 and w >= 0.95:
        # drawer pedestal on the right, two legs on the left
        px0 = hw - 0.42
        yf = hd - 0.03 - PANEL_T - HANDLE_T
        parts.append(_box(px0, hw - 0.02, -hd + 0.03, yf, 0.0, h - top_t, _shade(c, 0.92)))
        parts += _fronts(
            px0 + 0.02, hw - 0.04, 0.05, h - top_t - 0.02, yf, 1, 3, _shade(c, 1.06), _handle_for(c)
        )
        parts += [p for p in _legs(hw - 0.02, hd - 0.03, 0.0, h - top_t, 0.045, leg_c) if p.pos[0] < 0]
    else:
        parts += _legs(hw - 0.02, hd - 0.03, 0.0, h - top_t, 0.045, leg_c)
        parts.append(_box(-hw + 0.07, hw - 0.07, -hd + 0.04, -hd + 0.06, h - 0.35, h - top_t, leg_c))
    return parts


def _office_chair(w, d, h, c, rng):
    """Swivel chair: a black cross base and chrome post, seat and back in the main colour, usually with
    armrests."""
    hw, hd = w / 2, d / 2
    r = min(hw, hd) - 0.005
    seat_z0, seat_z1 = 0.42, 0.50
    sx = min(hw - 0.02, 0.26)
    parts = [
        _box(-r, r, -0.025, 0.025, 0.0, 0.05, BLACK_PLASTIC),  # star base (cross)
        _box(-0.025, 0.025, -r, r, 0.0, 0.05, BLACK_PLASTIC),
        _cyl_z(0.0, 0.0, 0.05, seat_z0, 0.025, CHROME),  # gas post
        _box(-sx, sx, -hd + 0.06, hd - 0.02, seat_z0, seat_z1, c),  # seat
        _box(-0.03, 0.03, -hd + 0.015, -hd + 0.045, seat_z0, 0.62, BLACK_PLASTIC),  # back strut
        _box(-sx + 0.03, sx - 0.03, -hd, -hd + 0.06, 0.58, h, c),  # back
    ]
    if rng.random() < 0.7:
        for s in (-1, 1):
            x0, x1 = sorted((s * (sx + 0.01), s * (sx - 0.04)))
            x0, x1 = max(x0, -hw), min(x1, hw)
            parts.append(_box(x0, x1, -hd + 0.14, -hd + 0.18, seat_z1, 0.64, BLACK_PLASTIC))
            parts.append(_box(x0, x1, -hd + 0.1, hd - 0.12, 0.64, 0.67, BLACK_PLASTIC))
    return parts


def _bookshelf(w, d, h, c, rng):
    """Open bookcase with three or four compartments, each holding a row of books in mixed tones and
    heights."""
    hw, hd = w / 2, d / 2
    t = 0.02
    n = int(np.clip(round((h - 0.06) / 0.4), 3, 4))
    base = 0.06
    comp = (h - base - t - (n - 1) * t) / n
    parts = [
        _box(-hw, -hw + t, -hd, hd, 0.0, h, c),
        _box(hw - t, hw, -hd, hd, 0.0, h, c),
        _box(-hw + t, hw - t, -hd, -hd + 0.01, 0.0, h, _shade(c, 0.8)),  # back panel
        _box(-hw + t, hw - t, -hd + 0.01, hd, 0.0, base, _shade(c, 0.9)),  # plinth
        _box(-hw + t, hw - t, -hd + 0.01, hd, h - t, h, c),  # top
    ]
    iw = w - 2 * t
    bd = min(0.24, 0.85 * (d - 0.01))
    for i in range(n):
        z0 = base + i * (comp + t)
        if i > 0:
            parts.append(_box(-hw + t, hw - t, -hd + 0.01, hd, z0 - t, z0, c))
        # a row of books: three adjacent runs of spines with different colours and heights
        x = -hw + t + float(rng.uniform(0.0, 0.25)) * iw
        for _ in range(3):
            bw = float(rng.uniform(0.12, 0.24)) * iw
            if x + bw > hw - t - 0.005:
                break
            bh = float(rng.uniform(0.62, 0.9)) * comp
            parts.append(_box(x, x + bw, hd - bd - 0.01, hd - 0.01, z0, z0 + bh, _book(rng)))
            x += bw + (0.003 if rng.random() < 0.7 else float(rng.uniform(0.03, 0.1)) * iw)
    return parts


_BOOK_TONES: tuple[RGBA, ...] = (
    (0.55, 0.12, 0.10, 1.0),
    (0.12, 0.18, 0.38, 1.0),
    (0.16, 0.36, 0.20, 1.0),
    (0.80, 0.72, 0.55, 1.0),
    (0.42, 0.26, 0.14, 1.0),
    (0.08, 0.08, 0.09, 1.0),
    (0.85, 0.62, 0.18, 1.0),
    (0.10, 0.42, 0.45, 1.0),
    (0.90, 0.88, 0.82, 1.0),
    (0.45, 0.20, 0.40, 1.0),
)


def _book(rng: np.random.Generator) -> RGBA:
    return _shade(_pick(rng, _BOOK_TONES), float(rng.uniform(0.85, 1.0)))


def _sofa_like(w, d, h, c, rng, n_cushions: int):
    """Sofa or armchair: arms, back and ``n_cushions`` seat cushions in shades of the main colour, with up
    to two throw pillows near the arms (a sofa) or one centred (an armchair)."""
    hw, hd = w / 2, d / 2
    arm = 0.13 if w < 1.2 else 0.18
    back_t = min(0.22, 0.25 * d)
    base_top, cush_top = 0.40, 0.48
    arm_top = min(0.64, h - 0.12)
    parts = [
        _box(-hw + 0.04, hw - 0.04, -hd + 0.04, hd - 0.04, 0.0, 0.06, DARK_WOOD),  # plinth/feet
        _box(-hw, hw, -hd, hd, 0.06, base_top, _shade(c, 0.85)),
        _box(-hw, hw, -hd, -hd + back_t, base_top, h, c),  # back
        _box(-hw, -hw + arm, -hd, hd, base_top, arm_top, c),  # arms
        _box(hw - arm, hw, -hd, hd, base_top, arm_top, c),
    ]
    span = (w - 2 * arm) / n_cushions
    for i in range(n_cushions):
        x0 = -hw + arm + i * span
        parts.append(
            _box(x0 + 0.005, x0 + span - 0.005, -hd + back_t, hd - 0.01, base_top, cush_top, _shade(c, 1.1))
        )
    # throw pillows leaning on the back: 0-2 on a sofa (near the arms), 0-1 on an armchair (centred)
    n_p = int(rng.integers(0, 3 if n_cushions > 1 else 2))
    rz = min(0.17, (h - cush_top) / 2 - 0.01)
    pc = _accent(rng, c)
    xs = [0.0] if n_cushions == 1 else [-(hw - arm - 0.25), hw - arm - 0.25]
    for cx in xs[:n_p]:
        parts.append(
            _box(cx - 0.19, cx + 0.19, -hd + back_t, -hd + back_t + 0.1, cush_top, cush_top + 2 * rz, pc)
        )
    return parts


def _sofa(w, d, h, c, rng):
    return _sofa_like(w, d, h, c, rng, 3 if w >= 2.0 else 2)


def _armchair(w, d, h, c, rng):
    return _sofa_like(w, d, h, c, rng, 1)


def _table(w, d, h, c, rng, top_t=0.04, leg=0.05, shelf: bool = False, inset: float = 0.04):
    hw, hd = w / 2, d / 2
    leg_c = _shade(c, 0.85)
    parts = [_box(-hw, hw, -hd, hd, h - top_t, h, c)]
    parts += _legs(hw - inset, hd - inset, 0.0, h - top_t, leg, leg_c)
    if shelf:
        parts.append(_box(-hw + inset, hw - inset, -hd + inset, hd - inset, 0.1, 0.125, leg_c))
    return parts


def _coffee_table(w, d, h, c, rng):
    return _table(w, d, h, c, rng, top_t=0.04, leg=0.05, shelf=rng.random() < 0.5)


def _side_table(w, d, h, c, rng):
    hw, hd = w / 2, d / 2
    if rng.random() < 0.5:
        return _table(w, d, h, c, rng, top_t=0.03, leg=0.035, shelf=True, inset=0.02)
    r = min(hw, hd)
    return [
        _cyl_z(0.0, 0.0, h - 0.03, h, r, c),
        _cyl_z(0.0, 0.0, 0.02, h - 0.03, 0.03, _shade(c, 0.8)),
        _cyl_z(0.0, 0.0, 0.0, 0.02, 0.6 * r, _shade(c, 0.8)),
    ]


def _console_table(w, d, h, c, rng):
    return _table(w, d, h, c, rng, top_t=0.03, leg=0.035, shelf=True, inset=0.02)


def _dining_table(w, d, h, c, rng):
    hw, hd = w / 2, d / 2
    parts = [
        _box(-hw, hw, -hd, hd, h - 0.04, h, c),
        _box(-hw + 0.08, hw - 0.08, -hd + 0.08, hd - 0.08, h - 0.13, h - 0.04, _shade(c, 0.85)),  # apron
    ]
    parts += _legs(hw - 0.06, hd - 0.06, 0.0, h - 0.04, 0.065, _shade(c, 0.85))
    return parts


def _chair(w, d, h, c, rng):
    """Wooden dining chair in the main colour, its seat a lighter shade or an accent colour and its back
    posts continuing the back legs."""
    hw, hd = w / 2, d / 2
    seat_z = 0.46
    leg = 0.035
    seat_c = _shade(c, 1.12) if rng.random() < 0.5 else _accent(rng, c)
    parts = [_box(-hw, hw, -hd, hd, seat_z - 0.045, seat_z, seat_c)]
    parts += _legs(hw, hd, 0.0, seat_z - 0.045, leg, c)
    for s in (-1, 1):  # back posts continue the back legs up
        x0, x1 = sorted((s * hw, s * (hw - leg)))
        parts.append(_box(x0, x1, -hd, -hd + leg, seat_z, h, c))
    parts.append(_box(-hw + leg, hw - leg, -hd, -hd + 0.025, max(seat_z + 0.15, h - 0.3), h - 0.01, c))
    return parts


def _refrigerator(w, d, h, c, rng):
    """Refrigerator with side-by-side doors (some wide units) or a fridge door over a freezer door."""
    hw, hd = w / 2, d / 2
    yf = hd - PANEL_T - HANDLE_T - 0.005
    seam_c = DARK_METAL
    handle = _handle_for(c)
    parts = [
        _box(-hw, hw, -hd, yf, 0.0, h, _shade(c, 0.92)),
        _box(-hw + 0.02, hw - 0.02, yf, yf + 0.01, 0.0, 0.07, DARK_METAL),  # kick plate
    ]
    g = 0.012
    p0, p1 = yf, yf + PANEL_T
    h0, h1 = p1, hd
    if w >= 0.8 and rng.random() < 0.6:  # side-by-side
        parts.append(_box(-0.004, 0.004, yf - 0.01, yf + 0.005, 0.08, h - 0.01, seam_c))
        parts.append(_box(-hw + 0.005, -g / 2, p0, p1, 0.08, h - 0.01, c))
        parts.append(_box(g / 2, hw - 0.005, p0, p1, 0.08, h - 0.01, c))
        for x in (-0.05, 0.03):
            parts.append(_box(x, x + 0.02, h0, h1, h * 0.45, h * 0.75, handle))
    else:  # fridge above, freezer below
        zs = 0.36 * h
        parts.append(_box(-hw + 0.01, hw - 0.01, yf - 0.01, yf + 0.005, zs - 0.006, zs + 0.006, seam_c))
        parts.append(_box(-hw + 0.005, hw - 0.005, p0, p1, 0.08, zs - g / 2, c))
        parts.append(_box(-hw + 0.005, hw - 0.005, p0, p1, zs + g / 2, h - 0.01, c))
        parts.append(_box(-hw + 0.04, -hw + 0.06, h0, h1, zs + 0.08, zs + 0.45, handle))
        parts.append(_box(-hw + 0.08, hw - 0.08, h0, h1, zs - 0.06, zs - 0.04, handle))
    return parts


def _worktop_unit(w, d, top_z, c, n_doors: int, drawers: bool) -> list[Part]:
    """Base cabinet with plinth, fronts and a stone worktop whose top is at ``top_z``."""
    hw, hd = w / 2, d / 2
    yf = hd - 0.025 - PANEL_T - HANDLE_T
    handle = _handle_for(c)
    parts = [
        _box(-hw, hw, -hd, hd, top_z - 0.04, top_z, STONE),
        _box(-hw, hw, -hd, yf - 0.04, 0.0, 0.1, _shade(c, 0.35)),  # recessed plinth
        _box(-hw, hw, -hd, yf, 0.1, top_z - 0.04, _shade(c, 0.9)),
    ]
    z_door_top = top_z - 0.045
    if drawers:
        zd = top_z - 0.045 - 0.17
        parts += _fronts(-hw + 0.005, hw - 0.005, zd, z_door_top, yf, n_doors, 1, c, handle, "drawer")
        z_door_top = zd
    parts += _fronts(-hw + 0.005, hw - 0.005, 0.105, z_door_top, yf, n_doors, 1, c, handle, "door")
    return parts


def _kitchen_counter(w, d, h, c, rng):
    return _worktop_unit(w, d, h, c, 1 if w < 0.75 else 2, drawers=True)


def _kitchen_island(w, d, h, c, rng):
    """Island with a stone top that overhangs the +y side for seating and cabinet doors facing -y (the
    kitchen side)."""
    hw, hd = w / 2, d / 2
    over = 0.25  # seating overhang on the +y side
    yb = -hd + 0.025 + PANEL_T + HANDLE_T  # fronts face -y (the kitchen side)
    handle = _handle_for(c)
    parts = [
        _box(-hw, hw, -hd, hd, h - 0.04, h, STONE),
        _box(-hw + 0.03, hw - 0.03, yb + 0.04, hd - over, 0.0, 0.1, _shade(c, 0.35)),
        _box(-hw + 0.03, hw - 0.03, yb, hd - over, 0.1, h - 0.04, _shade(c, 0.92)),
    ]
    n = 2 if w < 1.5 else 3
    parts += _fronts(-hw + 0.035, hw - 0.035, 0.105, h - 0.045, yb, n, 1, c, handle, "door", facing=-1)
    return parts


def _kitchen_sink(w, d, h, c, rng):
    """Sink unit: a base cabinet with a steel basin and a chrome faucet, its worktop SINK_FAUCET_HEIGHT
    below ``h`` so that it lines up with the counters."""
    hw, hd = w / 2, d / 2
    top = h - SINK_FAUCET_HEIGHT
    parts = _worktop_unit(w, d, top, c, 2 if w >= 0.7 else 1, drawers=False)
    bw = min(hw - 0.06, 0.4)
    by0, by1 = -hd + 0.14, hd - 0.08
    parts.append(_box(-bw, bw, by0, by1, top, top + 0.008, STEEL))  # basin rim
    parts.append(
        _box(-bw + 0.03, bw - 0.03, by0 + 0.03, by1 - 0.03, top + 0.008, top + 0.01, (0.38, 0.4, 0.43, 1))
    )
    fy = -hd + 0.07
    zt = h - 0.025
    parts.append(_cyl_z(0.0, fy, top, zt + 0.012, 0.016, CHROME))  # faucet pipe
    parts.append(_cyl_y(0.0, zt, fy, fy + 0.2, 0.012, CHROME))  # spout towards +y
    parts.append(_box(0.03, 0.09, fy - 0.012, fy + 0.012, top + 0.12, top + 0.14, CHROME))  # lever
    return parts


def _stove(w, d, h, c, rng):
    """Freestanding cooker: a black cooktop with four burners over an oven door with a window, and a
    control strip of knobs."""
    hw, hd = w / 2, d / 2
    yf = hd - 0.04
    parts = [
        _box(-hw, hw, -hd, hd - 0.01, h - 0.03, h - 0.008, (0.05, 0.05, 0.06, 1)),  # black cooktop
        _box(-hw + 0.005, hw - 0.005, -hd, yf, 0.0, h - 0.03, c),
    ]
    r_big, r_small = min(0.1, w / 7), min(0.075, w / 9)
    for i, (sx, sy) in enumerate(((-1, -1), (1, -1), (-1, 1), (1, 1))):
        r = r_big if i in (0, 3) else r_small
        parts.append(_cyl_z(sx * w / 4.4, sy * d / 4.6 - 0.01, h - 0.008, h, r, (0.38, 0.38, 0.4, 1)))
    parts.append(_box(-hw + 0.01, hw - 0.01, yf, yf + 0.015, 0.08, h - 0.15, _shade(c, 1.04)))  # oven door
    parts.append(_box(-hw + 0.08, hw - 0.08, yf + 0.015, yf + 0.02, 0.2, h - 0.28, (0.08, 0.08, 0.1, 1)))
    parts.append(_cyl_x(hd - 0.012, h - 0.2, -hw + 0.07, hw - 0.07, 0.012, _handle_for(c)))
    parts.append(_box(-hw + 0.01, hw - 0.01, yf, yf + 0.012, h - 0.135, h - 0.04, (0.12, 0.12, 0.13, 1)))
    for x in (-0.6, -0.2, 0.2, 0.6):  # knobs on the control strip
        parts.append(_cyl_y(x * (hw - 0.06), h - 0.087, yf + 0.012, yf + 0.03, 0.018, CHROME))
    return parts


def _dishwasher(w, d, h, c, rng):
    """Built-in dishwasher under a stone worktop like the counters', with a control strip and a bar handle."""
    hw, hd = w / 2, d / 2
    yf = hd - 0.025 - PANEL_T - HANDLE_T
    return [
        _box(-hw, hw, -hd, hd, h - 0.04, h, STONE),
        _box(-hw, hw, -hd, yf - 0.04, 0.0, 0.1, DARK_METAL),
        _box(-hw + 0.005, hw - 0.005, -hd, yf, 0.1, h - 0.04, _shade(c, 0.9)),
        _box(-hw + 0.008, hw - 0.008, yf, yf + PANEL_T, 0.105, h - 0.05, c),
        _box(
            -hw + 0.008,
            hw - 0.008,
            yf + PANEL_T,
            yf + PANEL_T + 0.004,
            h - 0.13,
            h - 0.05,
            (0.15, 0.15, 0.17, 1),
        ),
        _cyl_x(yf + PANEL_T + 0.01, h - 0.17, -hw + 0.1, hw - 0.1, 0.01, _handle_for(c)),
    ]


def _microwave(w, d, h, c, rng):
    """Microwave with a dark window in its door and a control panel with a display at the +x side."""
    hw, hd = w / 2, d / 2
    yf = hd - 0.01
    panel_w = min(0.12, 0.25 * w)
    return [
        _box(-hw, hw, -hd, yf, 0.0, h, c),
        _box(-hw + 0.01, hw - panel_w - 0.01, yf, yf + 0.006, 0.015, h - 0.015, _shade(c, 0.85)),  # door
        _box(
            -hw + 0.04, hw - panel_w - 0.06, yf + 0.006, hd, 0.045, h - 0.045, (0.05, 0.05, 0.06, 1)
        ),  # window
        _box(hw - panel_w, hw - 0.01, yf, yf + 0.006, 0.015, h - 0.015, (0.16, 0.16, 0.18, 1)),  # controls
        _box(
            hw - panel_w + 0.02, hw - 0.03, yf + 0.006, hd, h - 0.07, h - 0.035, (0.1, 0.45, 0.55, 1)
        ),  # display
    ]


def _toaster(w, d, h, c, rng):
    hw, hd = w / 2, d / 2
    return [
        _box(-hw + 0.012, hw - 0.012, -hd, hd, 0.015, h - 0.006, c),
        _box(-hw + 0.01, hw - 0.01, -hd + 0.005, hd - 0.005, 0.0, 0.015, BLACK_PLASTIC),
        _box(-hw + 0.04, hw - 0.04, -hd * 0.55 - 0.015, -hd * 0.55 + 0.015, h - 0.01, h, BLACK_PLASTIC),
        _box(-hw + 0.04, hw - 0.04, hd * 0.55 - 0.015, hd * 0.55 + 0.015, h - 0.01, h, BLACK_PLASTIC),
        _box(hw - 0.012, hw, -0.015, 0.015, h - 0.06, h - 0.035, BLACK_PLASTIC),  # lever
    ]


def _coffee_machine(w, d, h, c, rng):
    hw, hd = w / 2, d / 2
    r = min(hw - 0.03, 0.07)
    return [
        _box(-hw, hw, -hd, hd, 0.0, 0.03, BLACK_PLASTIC),  # drip base
        _box(-hw, hw, -hd, -hd + 0.45 * d, 0.03, h, c),  # column
        _box(-hw, hw, -hd + 0.45 * d, hd - 0.01, h - 0.07, h, c),  # head
        _cyl_z(0.0, 0.1 * d, 0.03, 0.03 + 0.55 * (h - 0.1), r, (0.22, 0.13, 0.08, 0.85)),  # carafe
        _box(-0.6 * hw, 0.6 * hw, hd - 0.01, hd, h - 0.05, h - 0.02, CHROME),
    ]


def _toilet(w, d, h, c, rng):
    """Toilet with its cistern at the back, a bowl and seat on a pedestal and a chrome flush button."""
    hw, hd = w / 2, d / 2
    tank_d = 0.19
    rim_z = 0.40
    bowl_ry = min(0.24, (d - tank_d) / 2 + 0.02)
    by = hd - bowl_ry
    return [
        _box(-0.11, 0.11, -hd + 0.08, by + 0.05, 0.0, rim_z - 0.1, c),  # pedestal
        _ell(0.0, by, rim_z - 0.08, hw - 0.01, bowl_ry, 0.13, c),  # bowl
        _ell(0.0, by, rim_z + 0.05, hw, bowl_ry, 0.025, _shade(c, 0.93)),  # seat + lid
        _box(-hw + 0.02, hw - 0.02, -hd, -hd + tank_d, rim_z - 0.02, h - 0.03, c),  # tank
        _box(
            -hw + 0.01, hw - 0.01, -hd, -hd + tank_d + 0.01, h - 0.03, h - 0.01, _shade(c, 0.97)
        ),  # tank lid
        _cyl_z(0.0, -hd + tank_d / 2, h - 0.01, h, 0.022, CHROME),  # flush button
    ]


def _bathtub(w, d, h, c, rng):
    """Bathtub: four walls round a paler inner floor, so the hollow reads, with a spout and taps at the -x
    end."""
    hw, hd = w / 2, d / 2
    t = 0.08
    inner = (0.80, 0.84, 0.87, 1.0)  # cooler tone so the hollow reads
    return [
        _box(-hw, hw, -hd, -hd + t, 0.0, h, c),
        _box(-hw, hw, hd - t, hd, 0.0, h, c),
        _box(-hw, -hw + t, -hd + t, hd - t, 0.0, h, c),
        _box(hw - t, hw, -hd + t, hd - t, 0.0, h, c),
        _box(-hw + t, hw - t, -hd + t, hd - t, 0.0, 0.14, inner),  # inner floor
        _box(-hw + 0.01, -hw + t + 0.08, -0.02, 0.02, h - 0.035, h, CHROME),  # spout at the -x end
        _cyl_z(-hw + t / 2, 0.09, h - 0.02, h, 0.02, CHROME),  # tap
        _cyl_z(-hw + t / 2, -0.09, h - 0.02, h, 0.02, CHROME),  # tap
    ]


def _shower(w, d, h, c, rng):
    """Shower enclosure: a tray, a tiled back wall in the main colour, glass panels leaving a door gap at
    +x, and a chrome head."""
    hw, hd = w / 2, d / 2
    gt = 0.01
    tray_h = 0.07
    door_gap = 0.45 * w
    return [
        _box(-hw, hw, -hd, hd, 0.0, tray_h, PORCELAIN),  # tray
        _box(-hw, hw, -hd, -hd + 0.02, tray_h, h, c),  # tiled back wall
        _box(-hw, hw - door_gap, hd - gt, hd, tray_h, h - 0.05, GLASS),  # front panel (door gap at +x)
        _box(-hw, -hw + gt, -hd + 0.02, hd - gt, tray_h, h - 0.05, GLASS),  # side panels
        _box(hw - gt, hw, -hd + 0.02, hd - gt, tray_h, h - 0.05, GLASS),
        _box(-hw, hw - door_gap, hd - gt - 0.01, hd, h - 0.07, h - 0.05, CHROME),  # top rail
        _cyl_z(0.0, -hd + 0.035, 0.9, h - 0.1, 0.012, CHROME),  # riser
        _cyl_y(0.0, h - 0.1, -hd + 0.035, -hd + 0.23, 0.012, CHROME),  # arm
        _cyl_z(0.0, -hd + 0.23, h - 0.125, h - 0.105, 0.08, CHROME),  # head
    ]


def _bathroom_sink(w, d, h, c, rng):
    """Vanity unit with a porcelain countertop, vessel basin and faucet; the countertop is
    VANITY_FAUCET_HEIGHT below ``h``."""
    hw, hd = w / 2, d / 2
    top = h - VANITY_FAUCET_HEIGHT
    yf = hd - 0.02 - PANEL_T - HANDLE_T
    r = min(0.2, hw - 0.05, hd - 0.12)
    by = hd - 0.06 - r
    fy = by - r - 0.035
    zt = h - 0.02
    n = 2 if w >= 0.7 else 1
    parts = [
        _box(-hw, hw, -hd, hd, top - 0.03, top, PORCELAIN),  # countertop
        _box(-hw + 0.01, hw - 0.01, -hd, yf, 0.0, top - 0.03, c),  # vanity
        _cyl_z(0.0, by, top, top + 0.13, r, PORCELAIN),  # vessel basin
        _cyl_z(0.0, by, top + 0.03, top + 0.1305, r - 0.025, (0.78, 0.8, 0.82, 1)),  # its hollow
        _cyl_z(0.0, fy, top, zt + 0.012, 0.014, CHROME),  # faucet
        _cyl_y(0.0, zt, fy, fy + 0.14, 0.011, CHROME),  # spout
    ]
    parts += _fronts(
        -hw + 0.015, hw - 0.015, 0.06, top - 0.035, yf, n, 1, _shade(c, 1.07), _handle_for(c), "door"
    )
    return parts


def _mirror(w, d, h, c, rng):
    """Mirror in a frame of the main colour, with a pale streak that reads as a reflection."""
    hw, hd = w / 2, d / 2
    f = min(0.04, 0.1 * min(w, h))
    return [
        _box(-hw, hw, -hd, hd - 0.004, 0.0, h, c),  # frame
        _box(-hw + f, hw - f, -hd, hd, f, h - f, MIRROR_GLASS),
        _box(
            -hw + f + 0.08 * w,
            -hw + f + 0.13 * w,
            hd - 0.001,
            hd,
            f + 0.1 * h,
            h - f - 0.1 * h,
            (0.9, 0.94, 0.97, 1),
        ),
    ]


def _painting(w, d, h, c, rng):
    """Framed canvas in the main colour with either a landscape (a ground band and a sun) or two or three
    abstract blocks in accent colours."""
    hw, hd = w / 2, d / 2
    f = min(0.045, 0.08 * min(w, h))
    frame = _pick(rng, (DARK_WOOD, BLACK_PLASTIC, GOLD, LINEN, WOOD))
    parts = [
        _box(-hw, hw, -hd, hd - 0.006, 0.0, h, frame),
        _box(-hw + f, hw - f, -hd, hd - 0.003, f, h - f, c),  # canvas in the main colour
    ]
    iw, ih = w - 2 * f, h - 2 * f
    y0, y1 = hd - 0.003, hd
    if rng.random() < 0.5:  # landscape: ground band and a sun
        gz = f + float(rng.uniform(0.2, 0.4)) * ih
        parts.append(_box(-hw + f, hw - f, y0, y1, f, gz, _accent(rng, c)))
        r = min(0.12 * min(iw, ih) + 0.01, 0.2 * ih)
        sx = float(rng.uniform(-0.3, 0.3)) * iw
        parts.append(_cyl_y(sx, h - f - 0.15 * ih - r, y0, y1, r, _accent(rng, c)))
    else:  # abstract blocks
        for _ in range(int(rng.integers(2, 4))):
            bw, bh = float(rng.uniform(0.15, 0.4)) * iw, float(rng.uniform(0.15, 0.4)) * ih
            bx = float(rng.uniform(-hw + f, hw - f - bw))
            bz = float(rng.uniform(f, h - f - bh))
            parts.append(_box(bx, bx + bw, y0, y1, bz, bz + bh, _accent(rng, c)))
    return parts


def _television(w, d, h, c, rng):
    hd = d / 2
    tw = min(w, h * 16 / 9)
    th = tw * 9 / 16
    b = 0.012
    return [
        _box(-tw / 2, tw / 2, -hd, hd - 0.003, 0.0, th, c),  # bezel/body
        _box(-tw / 2 + b, tw / 2 - b, hd - 0.003, hd, b, th - b, SCREEN),
    ]


def _tv_stand(w, d, h, c, rng):
    """Low cabinet with an open niche between two doors, carrying a television on a foot sized to fit
    within ``h``."""
    hw, hd = w / 2, d / 2
    hs = min(0.5, 0.4 * h)
    yf = hd - PANEL_T - HANDLE_T
    parts = [
        _box(-hw + 0.03, hw - 0.03, -hd + 0.03, yf - 0.02, 0.0, 0.05, DARK_METAL),
        _box(-hw, hw, -hd, yf, 0.05, hs, c),
        _box(-0.22 * w, 0.22 * w, yf - 0.02, yf + 0.001, 0.08, hs - 0.04, (0.1, 0.08, 0.07, 1)),  # open niche
    ]
    parts += _fronts(
        -hw + 0.01, -0.22 * w - 0.01, 0.08, hs - 0.02, yf, 1, 1, _shade(c, 1.07), _handle_for(c), "knob"
    )
    parts += _fronts(
        0.22 * w + 0.01, hw - 0.01, 0.08, hs - 0.02, yf, 1, 1, _shade(c, 1.07), _handle_for(c), "knob"
    )
    # television on its foot
    neck = 0.07
    tw = min(0.92 * w, (h - hs - neck) * 16 / 9)
    th = tw * 9 / 16
    ty = -0.25 * hd
    parts += [
        _box(-0.15 * tw, 0.15 * tw, ty - 0.1, ty + 0.1, hs, hs + 0.015, BLACK_PLASTIC),
        _box(-0.03, 0.03, ty - 0.03, ty, hs + 0.015, hs + neck + 0.02, BLACK_PLASTIC),
        _box(-tw / 2, tw / 2, ty, ty + 0.04, hs + neck, hs + neck + th, BLACK_PLASTIC),
        _box(
            -tw / 2 + 0.012,
            tw / 2 - 0.012,
            ty + 0.04,
            ty + 0.043,
            hs + neck + 0.012,
            hs + neck + th - 0.012,
            SCREEN,
        ),
    ]
    return parts


def _rug(w, d, h, c, rng):
    hw, hd = w / 2, d / 2
    b = 0.08 * min(w, d)
    border = _shade(c, 0.55) if rng.random() < 0.5 else LINEN
    parts = [
        _box(-hw, hw, -hd, hd, 0.0, 0.7 * h, border),
        _box(-hw + b, hw - b, -hd + b, hd - b, 0.0, 0.9 * h, c),
    ]
    if rng.random() < 0.5:
        parts.append(_box(-hw + 2.5 * b, hw - 2.5 * b, -hd + 2.5 * b, hd - 2.5 * b, 0.0, h, border))
    return parts


def _bath_mat(w, d, h, c, rng):
    hw, hd = w / 2, d / 2
    return [
        _box(-hw, hw, -hd, hd, 0.0, 0.8 * h, _shade(c, 0.8)),
        _box(-hw + 0.03, hw - 0.03, -hd + 0.03, hd - 0.03, 0.0, h, c),
    ]


def _floor_lamp(w, d, h, c, rng):
    hw, hd = w / 2, d / 2
    r = min(hw, hd)
    metal = _pick(rng, (BLACK_PLASTIC, CHROME, GOLD))
    shade_h = min(0.35, 0.22 * h)
    return [
        _cyl_z(0.0, 0.0, 0.0, 0.03, 0.65 * r, metal),
        _cyl_z(0.0, 0.0, 0.03, h - 0.6 * shade_h, 0.012, metal),
        _cyl_z(0.0, 0.0, h - shade_h, h, r, _shade(c, 1.15)),  # shade, lighter: looks lit
        _sphere(0.0, 0.0, h - shade_h - 0.02, 0.035, (1.0, 0.97, 0.85, 1)),  # bulb glow below
    ]


def _table_lamp(w, d, h, c, rng):
    """Table lamp: a ceramic body in the main colour on a base, under a pale or lighter-toned shade."""
    hw, hd = w / 2, d / 2
    r = min(hw, hd)
    shade_h = 0.38 * h
    body_r = 0.45 * r
    body_h = 0.35 * h
    shade_c = _pick(rng, (LINEN, (0.98, 0.93, 0.8, 1), _shade(c, 1.5)))
    return [
        _cyl_z(0.0, 0.0, 0.0, 0.02, 0.55 * r, _shade(c, 0.8)),
        _ell(0.0, 0.0, 0.02 + body_h / 2, body_r, body_r, body_h / 2, c),  # ceramic body
        _cyl_z(0.0, 0.0, 0.02 + body_h, h - shade_h + 0.02, 0.01, CHROME),
        _cyl_z(0.0, 0.0, h - shade_h, h, r, shade_c),
    ]


def _potted_plant(w, d, h, c, rng):
    """Pot in the main colour with soil and three to five leaf clusters; plants over 0.9 m tall get a
    trunk."""
    hw, hd = w / 2, d / 2
    R = min(hw, hd)
    rp = 0.6 * R
    pot_h = float(np.clip(0.28 * h, 0.15, 0.38))
    parts = [
        _cyl_z(0.0, 0.0, 0.0, pot_h, rp, c),
        _cyl_z(0.0, 0.0, pot_h - 0.03, pot_h, min(1.1 * rp, R), _shade(c, 0.85)),  # rim
        _cyl_z(0.0, 0.0, pot_h - 0.02, pot_h + 0.003, 0.92 * rp, SOIL),
    ]
    tall = h > 0.9
    if tall:
        parts.append(_cyl_z(0.0, 0.0, pot_h, 0.6 * h, 0.018, DARK_WOOD))
    lo = 0.45 * h if tall else pot_h
    span = h - lo
    k = int(rng.integers(3, 6))
    for i in range(k):
        rz = float(rng.uniform(0.22, 0.34)) * span if i else 0.3 * span
        rx = float(rng.uniform(0.45, 0.85)) * R
        ry = float(rng.uniform(0.45, 0.85)) * R
        cx = float(rng.uniform(-1.0, 1.0)) * (hw - rx) * 0.8
        cy = float(rng.uniform(-1.0, 1.0)) * (hd - ry) * 0.8
        cz = h - rz if i == 0 else float(rng.uniform(lo + 0.6 * rz, h - rz))
        parts.append(_ell(cx, cy, cz, rx, ry, rz, _pick(rng, LEAF_GREENS)))
    return parts


def _wall_clock(w, d, h, c, rng):
    """Round wall clock with a rim in the main colour, a pale face, four hour ticks and its hands at three
    o'clock."""
    hd = d / 2
    r = min(w, h) / 2
    zc = h / 2
    yf = hd - 0.004
    ticks = []
    for dx, dz in ((0, 1), (1, 0), (0, -1), (-1, 0)):
        ex, ez = (0.01, 0.03) if dx == 0 else (0.03, 0.01)
        cx, cz = dx * 0.72 * r, zc + dz * 0.72 * r
        ticks.append(_box(cx - ex / 2, cx + ex / 2, yf, hd, cz - ez / 2, cz + ez / 2, BLACK_PLASTIC))
    return [
        _cyl_y(0.0, zc, -hd, yf - 0.002, r, c),
        _cyl_y(0.0, zc, yf - 0.002, yf, 0.86 * r, LINEN),
        *ticks,
        _box(-0.006, 0.006, yf, hd, zc, zc + 0.62 * r, BLACK_PLASTIC),  # minute hand at 12
        _box(0.0, 0.42 * r, yf, hd, zc - 0.008, zc + 0.008, BLACK_PLASTIC),  # hour hand at 3
    ]


def _towel_rack(w, d, h, c, rng):
    """Chrome towel bar on two brackets with a towel in the main colour hanging over it."""
    hw, hd = w / 2, d / 2
    bar_r = 0.012
    bar_y = hd - bar_r - 0.02
    bar_z = h - bar_r
    tw = 0.8 * w
    return [
        _box(-hw, -hw + 0.03, -hd, bar_y, bar_z - 0.02, h, CHROME),  # brackets
        _box(hw - 0.03, hw, -hd, bar_y, bar_z - 0.02, h, CHROME),
        _cyl_x(bar_y, bar_z, -hw + 0.01, hw - 0.01, bar_r, CHROME),
        _box(-tw / 2, tw / 2, bar_y + bar_r, hd, 0.0, bar_z, c),  # towel hanging in front
        _box(-tw / 2, tw / 2, bar_y - bar_r - 0.012, bar_y - bar_r, 0.25 * h, bar_z, _shade(c, 0.85)),
        _box(-tw / 2, tw / 2, bar_y - bar_r - 0.012, hd, 0.1 * h, 0.1 * h + 0.03, _shade(c, 0.75)),  # stripe
    ]


def _washer_like(w, d, h, c, rng, dryer: bool):
    """Front-loading washing machine or dryer with a round door, a dial and a display; the dryer has duller
    door tones and a vent, the washer a drawer in its control panel."""
    hw, hd = w / 2, d / 2
    yf = hd - 0.012
    panel_z0 = h - 0.13
    rd = min(0.2, hw - 0.07, (panel_z0 - 0.08) / 2 - 0.02)
    zc = (panel_z0 + 0.06) / 2 + (0.02 if dryer else 0.0)
    ring = (0.72, 0.73, 0.76, 1) if not dryer else _shade(c, 0.9)
    glass = (0.14, 0.17, 0.22, 1) if not dryer else (0.32, 0.34, 0.38, 1)
    parts = [
        _box(-hw, hw, -hd, yf, 0.0, h, c),
        _box(-hw + 0.01, hw - 0.01, yf, yf + 0.004, panel_z0, h - 0.012, _shade(c, 0.93)),
        _cyl_y(hw - 0.11, (panel_z0 + h) / 2, yf, hd, 0.032, CHROME),  # dial
        _box(
            0.0, hw - 0.2, yf + 0.004, yf + 0.008, panel_z0 + 0.03, h - 0.04, (0.1, 0.12, 0.14, 1)
        ),  # display
        _cyl_y(0.0, zc, yf, yf + 0.008, rd, ring),  # round door, axis y
        _cyl_y(0.0, zc, yf + 0.008, hd, 0.72 * rd, glass),
    ]
    if dryer:
        parts.append(_box(-hw + 0.08, hw - 0.08, yf, yf + 0.004, 0.03, 0.06, (0.3, 0.3, 0.32, 1)))  # vent
    else:
        parts.append(
            _box(-hw + 0.03, -hw + 0.2, yf + 0.004, hd, panel_z0 + 0.025, h - 0.035, _shade(c, 0.85))
        )
    return parts


def _washing_machine(w, d, h, c, rng):
    return _washer_like(w, d, h, c, rng, dryer=False)


def _dryer(w, d, h, c, rng):
    return _washer_like(w, d, h, c, rng, dryer=True)


def _laundry_basket(w, d, h, c, rng):
    """Open basket with a heap of clothes in accent colours bulging over the rim."""
    hw, hd = w / 2, d / 2
    t = 0.015
    rim = h - 0.07
    parts = [
        _box(-hw, hw, -hd, -hd + t, 0.0, rim, c),
        _box(-hw, hw, hd - t, hd, 0.0, rim, c),
        _box(-hw, -hw + t, -hd + t, hd - t, 0.0, rim, _shade(c, 0.9)),
        _box(hw - t, hw, -hd + t, hd - t, 0.0, rim, _shade(c, 0.9)),
    ]
    for i in range(3):  # a heap of clothes bulging over the rim
        rx = float(rng.uniform(0.3, 0.45)) * (w - 2 * t)
        ry = float(rng.uniform(0.3, 0.45)) * (d - 2 * t)
        rz = 0.09 if i == 0 else float(rng.uniform(0.05, 0.08))
        cx = float(rng.uniform(-1, 1)) * (hw - t - rx)
        cy = float(rng.uniform(-1, 1)) * (hd - t - ry)
        parts.append(_ell(cx, cy, h - rz - (0.0 if i == 0 else 0.02), rx, ry, rz, _accent(rng, c)))
    return parts


def _shoe_rack(w, d, h, c, rng):
    """Open rack with two or three shelves (three from 0.7 m tall), each holding one or two pairs of shoes."""
    hw, hd = w / 2, d / 2
    t = 0.02
    levels = 2 if h < 0.7 else 3
    step = (h - t) / levels
    parts = [
        _box(-hw, -hw + t, -hd, hd, 0.0, h, c),
        _box(hw - t, hw, -hd, hd, 0.0, h, c),
        _box(-hw + t, hw - t, -hd, hd, h - t, h, c),
    ]
    iw = w - 2 * t
    for lv in range(levels):
        z0 = lv * step + 0.03
        parts.append(_box(-hw + t, hw - t, -hd, hd, z0 - 0.02, z0, _shade(c, 0.9)))
        for p in range(int(rng.integers(1, 3))):
            sc = _accent(rng, c)
            rz = min(0.05, 0.3 * step)
            ry = min(0.13, hd - 0.01)
            px = -hw + t + (p + 0.5) * iw / 2
            for s in (-1, 1):
                parts.append(_ell(px + s * 0.05, 0.0, z0 + rz, 0.042, ry, rz, sc))
    return parts


def _coat_rack(w, d, h, c, rng):
    """Coat stand: a pole on a round base with crossed hooks, hung with one or two coats in accent colours."""
    hw, hd = w / 2, d / 2
    r = min(hw, hd)
    arm = min(0.17, r - 0.01)
    parts = [
        _cyl_z(0.0, 0.0, 0.0, 0.03, 0.8 * r, c),
        _cyl_z(0.0, 0.0, 0.03, h - 0.04, 0.018, c),
        _sphere(0.0, 0.0, h - 0.04, 0.04, c),
        _box(-arm, arm, -0.012, 0.012, h - 0.26, h - 0.235, c),  # hooks
        _box(-0.012, 0.012, -arm, arm, h - 0.22, h - 0.195, c),
    ]
    top = h - 0.235  # coats hang from the hooks, one in front of the pole and one behind it
    for s in (1, -1)[: int(rng.integers(1, 3))]:
        cc = _accent(rng, c)
        half_w = min(0.15, hw - 0.05)
        cx, cy = s * 0.04, s * min(0.06, hd - 0.06)
        length = float(rng.uniform(0.6, 0.85))
        parts.append(_ell(cx, cy, top - 0.06, half_w, 0.05, 0.06, cc))  # shoulders
        parts.append(
            _box(cx - half_w + 0.01, cx + half_w - 0.01, cy - 0.045, cy + 0.045, top - length, top - 0.06, cc)
        )
    return parts


def _bench(w, d, h, c, rng):
    hw, hd = w / 2, d / 2
    frame = _pick(rng, (WOOD, DARK_WOOD, LIGHT_WOOD, LINEN))
    return [
        _box(-hw, hw, -hd, hd, h - 0.1, h - 0.06, frame),
        _box(-hw + 0.01, hw - 0.01, -hd + 0.01, hd - 0.01, h - 0.06, h, c),  # cushion
        _box(-hw, -hw + 0.04, -hd, hd, 0.0, h - 0.1, frame),
        _box(hw - 0.04, hw, -hd, hd, 0.0, h - 0.1, frame),
        _box(-hw + 0.04, hw - 0.04, -hd + 0.02, hd - 0.02, 0.08, 0.1, frame),  # lower shelf
    ]


def _trash_can(w, d, h, c, rng):
    hd = d / 2
    r = min(w, d) / 2
    lid = _pick(rng, (_shade(c, 0.7), CHROME, BLACK_PLASTIC))
    return [
        _cyl_z(0.0, 0.0, 0.0, h - 0.03, r - 0.005, c),
        _cyl_z(0.0, 0.0, h - 0.03, h, r, lid),
        _box(-0.04, 0.04, hd - 0.045, hd, 0.005, 0.025, BLACK_PLASTIC),  # pedal
    ]


def _piano(w, d, h, c, rng):
    """Upright piano with its keyboard projecting at the front: white keys, ten black keys and a fallboard
    rail."""
    hw, hd = w / 2, d / 2
    kd = 0.28  # keyboard depth in front of the cabinet
    kz = 0.70
    ivory = (0.95, 0.94, 0.9, 1)
    parts = [
        _box(-hw, hw, -hd, hd - kd, 0.0, h, c),  # cabinet
        _box(-hw, hw, -hd, hd - kd + 0.02, h - 0.025, h, _shade(c, 1.1)),  # lid
        _box(-hw, -hw + 0.05, hd - kd, hd, 0.0, kz + 0.08, c),  # cheeks
        _box(hw - 0.05, hw, hd - kd, hd, 0.0, kz + 0.08, c),
        _box(-hw + 0.05, hw - 0.05, hd - kd, hd, kz - 0.07, kz, c),  # key bed
        _box(-hw + 0.05, hw - 0.05, hd - 0.16, hd - 0.005, kz, kz + 0.02, ivory),  # white keys
        _box(-hw + 0.05, hw - 0.05, hd - kd, hd - 0.16, kz, kz + 0.045, _shade(c, 0.8)),  # fallboard rail
    ]
    kw = w - 0.1
    n = 10
    for i in range(n):
        x = -hw + 0.05 + (i + 0.5) * kw / n
        parts.append(_box(x - 0.012, x + 0.012, hd - 0.16, hd - 0.07, kz + 0.02, kz + 0.035, BLACK_PLASTIC))
    return parts


def _fireplace(w, d, h, c, rng):
    """Brick surround in a shade of the main colour round a black opening with logs and a flame, on a stone
    hearth under a mantel shelf."""
    hw, hd = w / 2, d / 2
    brick = _shade(c, 0.85)
    pw = float(np.clip(0.2 * w, 0.18, 0.3))
    sf = hd - 0.14  # surround front
    open_top = min(0.75, h - 0.25)
    hearth_h = 0.08
    mantel = _pick(rng, (DARK_WOOD, WOOD, LINEN))
    fx0, fx1 = -hw + 0.03 + pw, hw - 0.03 - pw
    fy1 = sf - 0.06
    fyc = (-hd + fy1) / 2
    return [
        _box(-hw, hw, -hd, hd, 0.0, hearth_h, STONE),  # hearth
        _box(-hw + 0.03, fx0, -hd, sf, hearth_h, h - 0.06, brick),  # pillars
        _box(fx1, hw - 0.03, -hd, sf, hearth_h, h - 0.06, brick),
        _box(fx0, fx1, -hd, sf, open_top, h - 0.06, brick),  # lintel
        _box(-hw, hw, -hd, hd - 0.07, h - 0.06, h, mantel),  # mantel shelf
        _box(fx0, fx1, -hd, fy1, hearth_h, open_top, (0.04, 0.04, 0.04, 1)),  # black opening
        _cyl_x(fyc, hearth_h + 0.05, fx0 + 0.05, fx1 - 0.05, 0.045, (0.35, 0.2, 0.1, 1)),  # logs
        _cyl_x(fyc + 0.06, hearth_h + 0.05, fx0 + 0.1, fx1 - 0.1, 0.04, (0.3, 0.18, 0.09, 1)),
        _ell(0.0, fyc + 0.06, hearth_h + 0.17, 0.3 * (fx1 - fx0), 0.03, 0.11, (1.0, 0.55, 0.1, 1)),  # flame
    ]


def _sideboard(w, d, h, c, rng):
    hw, hd = w / 2, d / 2
    yf = hd - PANEL_T - HANDLE_T
    n = 3 if w > 1.4 else 2
    parts = [
        _box(-hw + 0.03, hw - 0.03, -hd + 0.03, yf - 0.03, 0.0, 0.1, _shade(c, 0.5)),
        _box(-hw + 0.01, hw - 0.01, -hd, yf, 0.1, h - 0.03, c),
        _box(-hw, hw, -hd, hd, h - 0.03, h, _shade(c, 0.88)),
    ]
    parts += _fronts(-hw + 0.02, hw - 0.02, 0.11, h - 0.04, yf, n, 1, _shade(c, 1.07), _handle_for(c), "door")
    return parts


def _filing_cabinet(w, d, h, c, rng):
    hw, hd = w / 2, d / 2
    yf = hd - PANEL_T - HANDLE_T
    n = 2 if h < 0.9 else (3 if h < 1.15 else 4)
    parts = [_box(-hw, hw, -hd, yf, 0.0, h, c)]
    parts += _fronts(-hw + 0.015, hw - 0.015, 0.03, h - 0.015, yf, 1, n, _shade(c, 1.06), _handle_for(c))
    return parts


def _monitor(w, d, h, c, rng):
    hw, hd = w / 2, d / 2
    ty = -0.2 * hd
    return [
        _box(-0.12, 0.12, -hd, hd, 0.0, 0.015, c),  # foot
        _box(-0.025, 0.025, ty - 0.04, ty, 0.015, 0.22, c),  # neck
        _box(-hw, hw, ty, ty + 0.025, 0.1, h, c),  # bezel
        _box(-hw + 0.01, hw - 0.01, ty + 0.025, ty + 0.028, 0.11, h - 0.01, SCREEN),
    ]


def _storage_shelf(w, d, h, c, rng):
    """Open shelving unit with four posts and three or four shelves (four from 1.5 m tall), up to two bins
    on each but the top one."""
    hw, hd = w / 2, d / 2
    t = 0.03
    n = 4 if h >= 1.5 else 3
    parts = _legs(hw, hd, 0.0, h, t, c)
    step = (h - 0.1) / (n - 1)
    for i in range(n):
        z = 0.1 + i * step
        parts.append(_box(-hw + 0.005, hw - 0.005, -hd + 0.005, hd - 0.005, z - 0.02, z, _shade(c, 0.9)))
        if i == n - 1:
            continue
        room = step - 0.04
        x = -hw + t + 0.02
        for _ in range(int(rng.integers(1, 3))):  # storage bins / detergent
            bw = float(rng.uniform(0.2, 0.35)) * w
            if x + bw > hw - t - 0.01:
                break
            bh = float(rng.uniform(0.45, 0.85)) * room
            parts.append(_box(x, x + bw, -hd + 0.04, hd - 0.04, z, z + bh, _accent(rng, c)))
            x += bw + 0.05
    return parts


# --------------------------------------------------------------------------------------------
# Kinds
# --------------------------------------------------------------------------------------------


@dataclass(frozen=True, kw_only=True)
class ObjectKind:
    category: str  # canonical snake_case name, e.g. "refrigerator", "sofa", "potted_plant"
    rooms: Mapping[str, int]  # room type -> weight 2 common, 1 occasional (absent = never)
    anchor: Anchor
    width: tuple[float, float]  # metres, range along local x
    depth: tuple[float, float]  # along local y
    height: tuple[float, float]
    colours: tuple[str, ...]  # allowed colour words, keys of COLOURS
    blocks: bool = True  # whether the agent collides with its footprint
    mount_height: tuple[float, float] = (0.0, 0.0)  # wall_mount: bottom edge above the floor
    multiple: bool = False  # may appear more than once per room
    priority: bool = False  # placed first in its room (where its weight there is 2)
    build: Builder  # (w, d, h, main rgba, rng) -> parts

    def __post_init__(self) -> None:
        """Freezes ``rooms`` and ``colours`` and refuses unknown rooms, weights other than 1 or 2, unknown
        colours and bad size ranges."""
        object.__setattr__(self, "rooms", MappingProxyType(dict(self.rooms)))
        object.__setattr__(self, "colours", tuple(self.colours))
        bad_rooms = [r for r, wt in self.rooms.items() if r not in ROOM_TYPES or wt not in (1, 2)]
        if bad_rooms:
            raise ValueError(f"{self.category}: bad room entries {bad_rooms}")
        bad_colours = [c for c in self.colours if c not in COLOURS]
        if bad_colours or not self.colours:
            raise ValueError(f"{self.category}: bad colours {bad_colours}")
        for name in ("width", "depth", "height", "mount_height"):
            lo, hi = getattr(self, name)
            if not 0 <= lo <= hi or (name != "mount_height" and lo <= 0):
                raise ValueError(f"{self.category}: bad {name} range {(lo, hi)}")

    def __hash__(self) -> int:  # rooms is a mapping; kinds are identified by category
        return hash(self.category)


def _k(category: str, rooms: Mapping[str, int], anchor: Anchor, w, d, h, colours, build: Builder, **kw):
    """Shorthand for an ObjectKind in the table below, its main fields given by position."""
    return ObjectKind(
        category=category,
        rooms=rooms,
        anchor=anchor,
        width=w,
        depth=d,
        height=h,
        colours=tuple(colours),
        build=build,
        **kw,
    )


_C = COUNTER_HEIGHT
_D = COUNTER_DEPTH
_S = COUNTER_HEIGHT + SINK_FAUCET_HEIGHT
# fmt: off
# category, rooms, anchor, width, depth, height, colours, build, options
_KINDS: list[ObjectKind] = [
    # --- bedroom ---
    _k("bed", {"bedroom": 2}, "wall", (1.4, 1.8), (2.0, 2.1), (0.9, 1.1), FABRIC_COLOURS, _bed,
       priority=True),
    _k("nightstand", {"bedroom": 2}, "wall", (0.4, 0.55), (0.35, 0.45), (0.5, 0.65), WOOD_COLOURS,
       _nightstand, multiple=True),
    _k("wardrobe", {"bedroom": 2, "hallway": 1}, "wall", (0.9, 1.6), (0.55, 0.65), (1.9, 2.2), WOOD_COLOURS,
       _wardrobe),
    _k("dresser", {"bedroom": 2, "living_room": 1}, "wall", (0.8, 1.4), (0.45, 0.55), (0.75, 0.95),
       WOOD_COLOURS, _dresser),
    # --- office ---
    _k("desk", {"office": 2, "bedroom": 1, "living_room": 1}, "wall", (1.0, 1.6), (0.55, 0.75), (0.72, 0.76),
       WOOD_COLOURS, _desk, priority=True),
    _k("office_chair", {"office": 2, "bedroom": 1}, "middle", (0.55, 0.65), (0.55, 0.65), (0.9, 1.15),
       ("black", "grey", "blue", "navy", "red", "white", "green"), _office_chair),
    _k("bookshelf", {"office": 2, "living_room": 2, "bedroom": 1, "hallway": 1}, "wall", (0.6, 1.2),
       (0.28, 0.4), (1.4, 2.0), WOOD_COLOURS, _bookshelf, multiple=True),
    _k("filing_cabinet", {"office": 2}, "wall", (0.4, 0.5), (0.5, 0.65), (0.7, 1.35), ("grey", "silver",
       "black", "white", "beige"), _filing_cabinet),
    _k("monitor", {"office": 2, "bedroom": 1}, "on_counter", (0.5, 0.7), (0.18, 0.25), (0.38, 0.5), ("black",
       "silver", "white"), _monitor, blocks=False),
    # --- living room ---
    _k("sofa", {"living_room": 2, "bedroom": 1}, "wall", (1.8, 2.4), (0.85, 0.95), (0.8, 0.9), FABRIC_COLOURS,
       _sofa, priority=True),
    _k("armchair", {"living_room": 2, "bedroom": 1, "office": 1}, "corner", (0.75, 0.95), (0.75, 0.9),
       (0.8, 1.0), FABRIC_COLOURS, _armchair, multiple=True),
    _k("coffee_table", {"living_room": 2}, "middle", (0.9, 1.3), (0.5, 0.7), (0.4, 0.48), WOOD_COLOURS,
       _coffee_table),
    _k("side_table", {"living_room": 2, "bedroom": 1, "hallway": 1}, "wall", (0.4, 0.55), (0.4, 0.55),
       (0.5, 0.65), WOOD_COLOURS, _side_table, multiple=True),
    _k("tv_stand", {"living_room": 2, "bedroom": 1}, "wall", (1.2, 1.8), (0.4, 0.5), (1.1, 1.35),
       WOOD_COLOURS, _tv_stand, priority=True),
    _k("television", {"living_room": 2, "bedroom": 1, "kitchen": 1}, "wall_mount", (0.9, 1.6), (0.05, 0.08),
       (0.55, 0.95), ("black", "grey", "silver"), _television, blocks=False, mount_height=(0.9, 1.2)),
    _k("rug", {"living_room": 2, "bedroom": 2, "dining_room": 1, "office": 1, "hallway": 1}, "middle",
       (1.2, 2.4), (0.8, 1.8), (0.01, 0.02), FABRIC_COLOURS, _rug, blocks=False),
    _k("floor_lamp", {"living_room": 2, "bedroom": 1, "office": 1}, "corner", (0.3, 0.45), (0.3, 0.45),
       (1.5, 1.8), ("white", "beige", "yellow", "orange", "red", "green", "teal", "grey", "pink"),
       _floor_lamp),
    _k("table_lamp", {"bedroom": 2, "living_room": 1, "office": 1, "hallway": 1}, "on_counter", (0.2, 0.3),
       (0.2, 0.3), (0.35, 0.55), ("white", "beige", "grey", "black", "blue", "teal", "green", "yellow",
       "red"), _table_lamp, blocks=False, multiple=True),
    _k("piano", {"living_room": 1}, "wall", (1.4, 1.55), (0.55, 0.65), (1.1, 1.3), ("black", "brown",
       "white"), _piano),
    _k("fireplace", {"living_room": 1}, "wall", (1.2, 1.6), (0.35, 0.45), (1.0, 1.2), ("red", "white", "grey",
       "beige", "brown"), _fireplace),
    _k("console_table", {"hallway": 2, "living_room": 1}, "wall", (0.8, 1.2), (0.3, 0.4), (0.75, 0.85),
       WOOD_COLOURS, _console_table),
    # --- everywhere ---
    _k("potted_plant", {"living_room": 2, "dining_room": 1, "office": 1, "hallway": 1, "bedroom": 1,
       "bathroom": 1, "kitchen": 1}, "corner", (0.3, 0.5), (0.3, 0.5), (0.5, 1.4), ("white", "grey", "black",
       "brown", "beige", "orange", "blue", "teal", "red", "yellow"), _potted_plant, multiple=True),
    _k("painting", {"living_room": 2, "bedroom": 2, "dining_room": 2, "hallway": 2, "office": 1, "kitchen": 1,
       "bathroom": 1}, "wall_mount", (0.4, 1.2), (0.03, 0.05), (0.3, 0.9), ALL_COLOURS, _painting,
       blocks=False, mount_height=(1.0, 1.4), multiple=True),
    _k("mirror", {"bathroom": 2, "hallway": 2, "bedroom": 1}, "wall_mount", (0.45, 0.9), (0.02, 0.04),
       (0.6, 1.0), ("silver", "black", "white", "brown", "beige"), _mirror, blocks=False,
       mount_height=(1.0, 1.3)),
    _k("wall_clock", {"kitchen": 2, "dining_room": 1, "living_room": 1, "office": 1, "hallway": 1},
       "wall_mount", (0.25, 0.4), (0.04, 0.06), (0.25, 0.4), ("black", "white", "silver", "brown", "red",
       "blue"), _wall_clock, blocks=False, mount_height=(1.7, 1.9)),
    _k("trash_can", {"kitchen": 2, "bathroom": 2, "office": 2, "bedroom": 1, "living_room": 1, "laundry": 1},
       "corner", (0.25, 0.35), (0.25, 0.35), (0.35, 0.6), ("silver", "black", "white", "grey", "blue",
       "green"), _trash_can),
    # --- dining room ---
    _k("dining_table", {"dining_room": 2, "kitchen": 1, "living_room": 1}, "middle", (1.2, 1.8), (0.8, 1.0),
       (0.74, 0.76), WOOD_COLOURS, _dining_table, priority=True),
    _k("chair", {"dining_room": 2, "kitchen": 1, "bedroom": 1, "living_room": 1}, "middle", (0.42, 0.48),
       (0.45, 0.52), (0.85, 0.95), WOOD_COLOURS, _chair, multiple=True),
    _k("sideboard", {"dining_room": 2, "living_room": 1}, "wall", (1.2, 1.8), (0.4, 0.5), (0.75, 0.9),
       WOOD_COLOURS, _sideboard),
    # --- kitchen ---
    _k("refrigerator", {"kitchen": 2}, "wall", (0.6, 0.9), (0.6, 0.75), (1.7, 1.9), APPLIANCE_COLOURS,
       _refrigerator, priority=True),
    _k("stove", {"kitchen": 2}, "wall", (0.6, 0.76), (_D, _D), (_C, _C), APPLIANCE_COLOURS, _stove,
       priority=True),
    _k("kitchen_sink", {"kitchen": 2}, "wall", (0.6, 1.0), (_D, _D), (_S, _S), ("white", "grey", "beige",
       "navy", "green", "brown", "black"), _kitchen_sink, priority=True),
    _k("kitchen_counter", {"kitchen": 2}, "wall", (0.6, 1.2), (_D, _D), (_C, _C), ("white", "grey", "beige",
       "navy", "green", "brown", "black"), _kitchen_counter, multiple=True),
    _k("dishwasher", {"kitchen": 1}, "wall", (0.6, 0.6), (_D, _D), (_C, _C), APPLIANCE_COLOURS, _dishwasher),
    _k("kitchen_island", {"kitchen": 1}, "middle", (1.2, 2.0), (0.85, 1.0), (_C, _C), ("white", "grey",
       "navy", "green", "brown", "beige", "black"), _kitchen_island),
    _k("microwave", {"kitchen": 2}, "on_counter", (0.45, 0.55), (0.33, 0.4), (0.26, 0.32), APPLIANCE_COLOURS,
       _microwave, blocks=False),
    _k("toaster", {"kitchen": 1}, "on_counter", (0.25, 0.3), (0.16, 0.2), (0.18, 0.22), ("silver", "white",
       "black", "red"), _toaster, blocks=False),
    _k("coffee_machine", {"kitchen": 1}, "on_counter", (0.22, 0.3), (0.25, 0.35), (0.3, 0.4), ("black",
       "silver", "red", "white"), _coffee_machine, blocks=False),
    # --- bathroom ---
    _k("toilet", {"bathroom": 2}, "wall", (0.36, 0.4), (0.65, 0.7), (0.74, 0.8), ("white",), _toilet,
       priority=True),
    _k("bathroom_sink", {"bathroom": 2}, "wall", (0.5, 1.0), (0.45, 0.55), (1.0, 1.1), ("white", "grey",
       "brown", "navy", "beige", "black", "green"), _bathroom_sink, priority=True),
    _k("bathtub", {"bathroom": 2}, "corner", (1.5, 1.8), (0.7, 0.8), (0.5, 0.6), ("white", "beige", "grey"),
       _bathtub),
    _k("shower", {"bathroom": 1}, "corner", (0.8, 1.0), (0.8, 1.0), (1.9, 2.1), ("white", "grey", "beige",
       "blue", "teal", "green", "black"), _shower),
    _k("towel_rack", {"bathroom": 2}, "wall_mount", (0.45, 0.7), (0.06, 0.1), (0.4, 0.6), ("white", "blue",
       "navy", "grey", "beige", "green", "teal", "pink", "yellow", "red"), _towel_rack, blocks=False,
       mount_height=(0.8, 1.1)),
    _k("bath_mat", {"bathroom": 2}, "middle", (0.5, 0.8), (0.4, 0.55), (0.01, 0.02), ("white", "blue", "navy",
       "grey", "beige", "green", "teal", "pink", "yellow"), _bath_mat, blocks=False),
    # --- laundry ---
    _k("washing_machine", {"laundry": 2, "bathroom": 1}, "wall", (0.6, 0.6), (0.55, 0.65), (0.82, 0.88),
       ("white", "silver", "grey", "black"), _washing_machine, priority=True),
    _k("dryer", {"laundry": 2}, "wall", (0.6, 0.6), (0.55, 0.65), (0.82, 0.88), ("white", "silver", "grey"),
       _dryer),
    _k("laundry_basket", {"laundry": 2, "bathroom": 1, "bedroom": 1}, "corner", (0.4, 0.55), (0.35, 0.45),
       (0.45, 0.6), ("white", "beige", "brown", "grey", "blue", "teal", "pink"), _laundry_basket),
    _k("storage_shelf", {"laundry": 2, "office": 1}, "wall", (0.8, 1.2), (0.35, 0.5), (1.5, 1.9), ("silver",
       "black", "white", "grey"), _storage_shelf, multiple=True),
    # --- hallway ---
    _k("shoe_rack", {"hallway": 2}, "wall", (0.6, 1.0), (0.28, 0.35), (0.45, 0.9), WOOD_COLOURS, _shoe_rack),
    _k("coat_rack", {"hallway": 2, "bedroom": 1}, "corner", (0.45, 0.55), (0.45, 0.55), (1.7, 1.9), ("brown",
       "black", "white", "silver"), _coat_rack),
    _k("bench", {"hallway": 2, "bedroom": 1}, "wall", (0.9, 1.4), (0.35, 0.45), (0.42, 0.48), FABRIC_COLOURS,
       _bench),
]
# fmt: on

CATALOGUE: dict[str, ObjectKind] = {k.category: k for k in _KINDS}
assert len(CATALOGUE) == len(_KINDS), "duplicate category"

# For each on_counter kind, the categories it may stand on (each host's top surface is at z = h).
ON_COUNTER_HOSTS: dict[str, tuple[str, ...]] = {
    "table_lamp": ("nightstand", "side_table", "desk", "dresser", "console_table", "sideboard"),
    "monitor": ("desk",),
    "microwave": ("kitchen_counter", "kitchen_island"),
    "toaster": ("kitchen_counter", "kitchen_island"),
    "coffee_machine": ("kitchen_counter", "kitchen_island"),
}


def priority_in(kind: ObjectKind, room_type: str) -> bool:
    """Whether ``kind`` is placed first in ``room_type`` (priority kinds only where common)."""
    return kind.priority and kind.rooms.get(room_type, 0) == 2


def kinds_for_room(room_type: str) -> list[ObjectKind]:
    """Kinds that may appear in ``room_type``: priority ones first, then catalogue order."""
    if room_type not in ROOM_TYPES:
        raise ValueError(f"unknown room type {room_type!r}; expected one of {ROOM_TYPES}")
    kinds = [k for k in CATALOGUE.values() if room_type in k.rooms]
    return sorted(kinds, key=lambda k: not priority_in(k, room_type))


def sample_dims(kind: ObjectKind, rng: np.random.Generator) -> tuple[float, float, float]:
    """Uniform (w, d, h) within the kind's size ranges."""
    return tuple(float(rng.uniform(*r)) for r in (kind.width, kind.depth, kind.height))  # type: ignore[return-value]


def build_parts(
    kind: ObjectKind, w: float, d: float, h: float, colour: str, rng: np.random.Generator | int | None
) -> list[Part]:
    """The kind's parts for size (w, d, h) and a colour word (a key of COLOURS)."""
    if colour not in COLOURS:
        raise ValueError(f"unknown colour {colour!r}; expected one of {tuple(COLOURS)}")
    if min(w, d, h) <= 0 or not all(math.isfinite(v) for v in (w, d, h)):
        raise ValueError(f"bad size {(w, d, h)}")
    rgba = np.array([*COLOURS[colour], 1.0])
    return kind.build(float(w), float(d), float(h), rgba, np.random.default_rng(rng))

"""The pictures a page shows: a house's map with the frame that places metres on it, and panorama strips.

The map is drawn once per house (`tsnav.world.topdown.draw_house`); paths are drawn over it by the
page, which turns metres into pixels with the `frame` (`MapPicture.frame`), so a path can grow without
drawing the map again.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import cv2

from tsnav.world.generator import MAX_SEED, generate_house
from tsnav.world.house import House
from tsnav.world.topdown import draw_house

MAP_PPM = 40  # pixels per metre: a 12 x 8 m house is about 500 x 350 pixels


@dataclass(frozen=True)
class MapPicture:
    """A house's map as PNG, and how a page places a house-frame point on it."""

    png: bytes
    frame: dict[str, float]  # width, height (pixels), ppm, x0, y1 (house outline), margin (metres)


def map_picture(house: House, ppm: int = MAP_PPM) -> MapPicture:
    """The map of `house` and its frame: pixel (u, v) = ((x - x0 + margin) ppm, (y1 - y + margin) ppm)."""
    canvas = draw_house(house, ppm=ppm)
    ok, png = cv2.imencode(".png", canvas.bgr())
    if not ok:
        raise ValueError("the map could not be encoded as PNG")
    o = house.outline
    frame = {
        "width": canvas.width,
        "height": canvas.height,
        "ppm": ppm,
        "x0": o.x0,
        "y1": o.y1,
        "margin": canvas.margin,
    }
    return MapPicture(png.tobytes(), frame)


def house_of(scene: Any, files: bool = True) -> House | None:
    """The house a `start` event names: a seed's generated house, or with `files` a house file readable
    here (the viewer, on the user's own run folder; never for what arrives over the bus); None for
    anything else (the page then draws the path without the house)."""
    text = str(scene).strip()
    if text.isascii() and text.isdigit() and len(text) <= 19:
        seed = int(text)
        return generate_house(seed) if seed <= MAX_SEED else None
    if not files:
        return None
    path = Path(text)
    try:
        return House.from_dict(json.loads(path.read_text())) if path.is_file() else None
    except (OSError, ValueError, KeyError, TypeError):
        return None

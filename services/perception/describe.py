"""The `semantic` describer: what the segmentation and depth views show towards a candidate.

Only what the sensor saw goes in: objects whose pixels lie within ±25° of the candidate's heading,
named by the labels the sim's semantic sensor attached to the ids in view (colour, category), with
their bearing from the agent and their metric distance; and the room the candidate lies in or leads
to, when another room's floor and walls fill a share of that direction (``DOORWAY_SHARE``: "a doorway into
a kitchen 2.1 m ahead").
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np

from tsnav.kernel.descriptions import description

WINDOW = math.radians(25)
MIN_PIXELS = 12
# another room this share of the window's room pixels is a doorway into it; at 0.2 a door seen from down
# a hallway or at an angle went unmentioned, and the agent wandered looking for it
DOORWAY_SHARE = 0.1
# the largest in the window, by pixels: at 3 a small goal (a sink) often lost to a bed and a rug
MAX_OBJECTS = 5


@dataclass(frozen=True)
class SeenObject:
    id: int
    name: str
    heading: float  # clockwise-positive from the agent
    distance: float  # metres, horizontal


CACHED_SIZE = 256  # views up to this size keep their geometry (a sensor's; a request's may be larger)


def _pixel_geometry(views: int, size: int, hfov: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Azimuth (V, S, S), 1/cos factor and tan of elevation (1, S, S) of every pixel, read-only: the
    same for every panorama of a sensor, so made once each. Larger views, which only a request
    can bring, are not kept: a few would hold gigabytes."""
    return (_kept_geometry if size <= CACHED_SIZE else _geometry)(views, size, hfov)


def _geometry(views: int, size: int, hfov: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    t = math.tan(math.radians(hfov) / 2)
    x = (2 * (np.arange(size) + 0.5) / size - 1) * t
    y = (1 - 2 * (np.arange(size) + 0.5) / size) * t
    xx, yy = np.meshgrid(x, y)
    azimuth = (2 * math.pi * np.arange(views) / views)[:, None, None] + np.arctan(xx)[None]
    out = ((azimuth + math.pi) % (2 * math.pi) - math.pi, np.sqrt(1 + xx**2)[None], yy[None])
    for a in out:
        a.flags.writeable = False
    return out


_kept_geometry = functools.lru_cache(maxsize=8)(_geometry)


def describe(
    heading: float,
    distance: float,
    depth: np.ndarray,
    objects: np.ndarray,
    rooms: np.ndarray,
    labels: dict,
    hfov: float = 90.0,
    camera_height: float = 1.25,
) -> tuple[str, list[SeenObject], str | None, str | None]:
    """(text, objects towards the candidate, the agent's room, the room the candidate leads into)."""
    views, size = objects.shape[0], objects.shape[1]
    step = depth.shape[1] / size
    idx = (np.arange(size) * step + step / 2).astype(int)
    z = depth[:, idx][:, :, idx]
    azimuth, horiz, up = _pixel_geometry(views, size, hfov)
    dist = z * horiz
    names = {
        int(k): (" ".join(v) if isinstance(v, list | tuple) else str(v)).replace("_", " ")
        for k, v in labels.get("objects", {}).items()
    }
    room_names = {int(k): str(v).replace("_", " ") for k, v in labels.get("rooms", {}).items()}
    # the agent's room: the floor right around it
    floor = (camera_height + z * up < 0.05) & (dist < 1.5) & (rooms >= 0)
    here_ids = rooms[floor]
    here = int(np.bincount(here_ids).argmax()) if here_ids.size else None
    near = np.abs((azimuth - heading + math.pi) % (2 * math.pi) - math.pi) <= WINDOW
    seen: list[SeenObject] = []
    ids, counts = np.unique(objects[near], return_counts=True)
    for i, c in sorted(zip(ids.tolist(), counts.tolist(), strict=True), key=lambda p: -p[1]):
        if i < 0 or c < MIN_PIXELS or i not in names:
            continue
        mask = near & (objects == i)
        bearing = float(np.angle(np.mean(np.exp(1j * azimuth[mask]))))
        seen.append(SeenObject(i, names[i], bearing, float(np.median(dist[mask]))))
        if len(seen) == MAX_OBJECTS:
            break
    leads = None
    window_rooms = rooms[near & (rooms >= 0)]
    if window_rooms.size:
        counts_r = np.bincount(window_rooms)
        other = [
            (c, r) for r, c in enumerate(counts_r) if r != here and c >= DOORWAY_SHARE * window_rooms.size
        ]
        if other:
            _, leads = max(other)
    here_name = room_names.get(here) if here is not None else None
    leads_name = room_names.get(leads) if leads is not None else None
    door = None if leads_name is None else (leads_name, float(np.min(dist[near & (rooms == leads)])))
    return description(heading, distance, seen, here_name, door), seen, here_name, leads_name

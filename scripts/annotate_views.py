"""Pictures for writing an instruction by hand: what an annotator walking an episode's path sees.

For each episode id of a split, writes into OUT/<episode_id>/ (default runs/annotate/):

- `map.png`: the house from above, rooms and objects labelled (with their colours), the reference path
  in green, the start as a blue arrow along the start heading, the goal as a red ring, and the
  points P1..Pn where the panoramas along the way were taken, each with the walking direction;
- `pano_0_start.png`, `pano_1_P1.png`, …, `pano_N_goal.png`: the 12-view panorama strip (straight
  ahead in the middle, left to the left, behind at the right end), at the start facing the start
  heading, along the path facing the way it goes, and at the goal facing the last stretch's direction;
- `views.png`: those strips at half size stacked in one sheet, each row named;
- `info.json`: the episode's house, path length and the rooms the path walks through, in order.

It never prints or writes the episode's instruction: the point is to write one without it.

    MUJOCO_GL=egl python scripts/annotate_views.py val_seen val_seen_0003 val_seen_0042
"""

from __future__ import annotations

import json
import math
import os
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")

import cv2
import numpy as np
import typer

from tsnav.dataset.episodes import Episode, load_split
from tsnav.kernel.errors import UserError
from tsnav.services.sim.scenes import load_scene
from tsnav.services.sim.world import World
from tsnav.world.house import House
from tsnav.world.topdown import MapCanvas, draw_house, panorama_strip

# left to right as panorama_strip lays the views out: degrees clockwise from straight ahead
STRIP_HEADINGS = (-150, -120, -90, -60, -30, 0, 30, 60, 90, 120, 150, 180)


def _label(deg: int) -> str:
    if deg == 0:
        return "AHEAD"
    if deg == 180:
        return "BEHIND"
    return f"{'L' if deg < 0 else 'R'}{abs(deg)}"


def _heading_along(path: np.ndarray, i: int, look: float = 1.0) -> float:
    """The walking direction at path point i: towards the point about `look` metres further on
    (from the point that far back, at the end of the path)."""
    k = max(round(look / 0.25), 1)
    a, b = (path[i], path[min(i + k, len(path) - 1)]) if i < len(path) - 1 else (path[max(i - k, 0)], path[i])
    return math.atan2(b[1] - a[1], b[0] - a[0])


def _rooms_along(house: House, path: np.ndarray) -> list[str]:
    """Rooms the path is in, in order, each run of points in one room named once."""
    names: list[str] = []
    for x, y in path:
        here = [r for r in house.rooms if r.rect.contains(x, y)]
        if len(here) == 1 and (not names or names[-1] != f"{here[0].name} #{here[0].id}"):
            names.append(f"{here[0].name} #{here[0].id}")
    return names


def _map(house: House, ep: Episode, points: list[tuple[str, np.ndarray, float]], ppm: int) -> MapCanvas:
    canvas = draw_house(house, ppm, labels=False)
    path = np.asarray(ep.reference_path)
    canvas.polyline(path, (60, 170, 60), 4)
    for obj in house.objects:
        if obj.category == "rug":
            continue
        wall = obj.z > 0.3 and obj.on is None
        canvas.text(obj.x, obj.y, obj.name + (" (wall)" if wall else ""), 0.3, (70, 50, 30))
    for room in house.rooms:
        cx, cy = room.rect.centre
        canvas.text(cx, cy + 0.35, f"{room.name.upper()} #{room.id}", 0.5, (0, 0, 0), 2)
    for name, (x, y), heading in points[1:-1]:
        canvas.agent(x, y, heading, (200, 120, 0))
        canvas.text(x + 0.35, y + 0.3, name, 0.45, (200, 120, 0), 2)
    gx, gy = ep.goal_position
    cv2.circle(canvas.image, canvas.px(gx, gy), int(0.35 * ppm), (220, 40, 40), 3, cv2.LINE_AA)
    canvas.text(gx, gy - 0.55, "GOAL", 0.5, (220, 40, 40), 2)
    sx, sy = ep.start_position
    canvas.agent(sx, sy, ep.start_heading, (30, 90, 220))
    canvas.text(sx, sy - 0.5, "START", 0.5, (30, 90, 220), 2)
    return canvas


def _with_header(strip: np.ndarray, title: str) -> np.ndarray:
    """The strip (RGB) under a white band naming the row and each view's direction."""
    n = len(STRIP_HEADINGS)
    w = (strip.shape[1] + 2) // n
    band = np.full((48, strip.shape[1], 3), 255, np.uint8)
    cv2.putText(band, title, (6, 18), cv2.FONT_HERSHEY_SIMPLEX, 0.6, (0, 0, 160), 2, cv2.LINE_AA)
    for k, deg in enumerate(STRIP_HEADINGS):
        colour = (200, 0, 0) if deg == 0 else (40, 40, 40)
        cv2.putText(
            band, _label(deg), (k * w + 6, 42), cv2.FONT_HERSHEY_SIMPLEX, 0.55, colour, 1, cv2.LINE_AA
        )
    return np.vstack([band, strip])


def annotate(ep: Episode, out: Path, n_points: int | None, ppm: int) -> Path:
    house = load_scene(ep.scene)
    path = np.asarray(ep.reference_path)
    length = float(np.sum(np.linalg.norm(np.diff(path, axis=0), axis=1)))
    n = n_points if n_points is not None else int(np.clip(round(length / 3.5), 2, 4))
    inner = [round(len(path) * (k + 1) / (n + 1)) for k in range(n)]
    points = [("start", path[0], ep.start_heading)]
    points += [(f"P{k + 1}", path[i], _heading_along(path, i)) for k, i in enumerate(inner)]
    points.append(("goal", path[-1], _heading_along(path, len(path) - 1)))

    folder = out / ep.episode_id
    folder.mkdir(parents=True, exist_ok=True)
    cv2.imwrite(str(folder / "map.png"), _map(house, ep, points, ppm).bgr())
    world = World(house)
    rows = []
    try:
        for k, (name, (x, y), heading) in enumerate(points):
            world.reset(float(x), float(y), float(heading))
            strip = panorama_strip(world.panorama(segmentation=False).rgb)
            cv2.imwrite(str(folder / f"pano_{k}_{name}.png"), cv2.cvtColor(strip, cv2.COLOR_RGB2BGR))
            half = cv2.resize(strip, (strip.shape[1] // 2, strip.shape[0] // 2), interpolation=cv2.INTER_AREA)
            rows.append(_with_header(half, name))
    finally:
        world.close()
    sheet = np.vstack([np.vstack([r, np.full((6, r.shape[1], 3), 255, np.uint8)]) for r in rows])
    cv2.imwrite(str(folder / "views.png"), cv2.cvtColor(sheet, cv2.COLOR_RGB2BGR))
    info = {
        "episode_id": ep.episode_id,
        "split": ep.split,
        "scene": ep.scene,
        "path_length_m": round(length, 2),
        "geodesic_distance_m": ep.geodesic_distance,
        "rooms_along_path": _rooms_along(house, path),
        "views": [name for name, _, _ in points],
    }
    (folder / "info.json").write_text(json.dumps(info, indent=1) + "\n")
    return folder


def main(
    split: str = typer.Argument(..., help="The split the episodes come from, e.g. val_seen."),
    episode_ids: list[str] = typer.Argument(..., help="Episode ids (or indices) of that split."),
    out: Path = typer.Option(Path("runs/annotate"), "--out", "-o", help="Folder for the episode folders."),
    points: int | None = typer.Option(
        None, "--points", min=0, help="Panoramas between start and goal (default: one per ~3.5 m, 2-4)."
    ),
    ppm: int = typer.Option(70, help="Pixels per metre of the map."),
) -> None:
    """Write a labelled map with the reference path and first-person panoramas along it, per episode."""
    try:
        episodes = load_split(split)
        by_id = {e.episode_id: e for e in episodes}
        for key in episode_ids:
            ep = by_id.get(key) or (
                episodes[int(key)] if key.isdigit() and int(key) < len(episodes) else None
            )
            if ep is None:
                raise UserError(f"split {split} has no episode {key!r}")
            folder = annotate(ep, out, points, ppm)
            typer.echo(f"{ep.episode_id} (house {ep.scene}): {folder}/map.png, views.png")
    except UserError as exc:
        typer.echo(f"error: {exc}", err=True)
        raise typer.Exit(2) from exc


if __name__ == "__main__":
    typer.run(main)

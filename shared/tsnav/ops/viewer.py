"""`tsnav view RUN_DIR`: a run folder as a static web page, and on request an MP4 per episode.

The page is the dashboard's (tsnav.services.dashboard.page) with the run's data embedded, stepped
decision by decision through the same snapshots (tsnav.services.dashboard.episode), so a run looks
the same live and afterwards. It is written to `RUN_DIR/view/`: index.html and the houses' maps; the
panorama pictures stay in `RUN_DIR/views/` (`tsnav eval --views`), so the folder zipped is the whole
thing, offline. A damaged folder still renders: a cut line, a missing log, a missing picture or an
unknown event is said on the page, never fatal.

`tsnav nav`'s folder (events.jsonl, record.json) is read as a run of one episode.
"""

from __future__ import annotations

import json
import math
import textwrap
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from tsnav.dataset.episodes import Episode, load_split
from tsnav.evaluation.evaluate import summarise
from tsnav.kernel.errors import UserError
from tsnav.services.dashboard.episode import steps
from tsnav.services.dashboard.page import render
from tsnav.services.dashboard.pictures import house_of, map_picture
from tsnav.world.topdown import MapCanvas, draw_house

STATIC_SETTINGS = {"mode": "static", "map": "maps/{scene}.png", "frame": "../views/{episode}/{frame}.jpg"}


@dataclass
class RunFiles:
    """What a run folder holds, read leniently: each problem is a note, not an error."""

    folder: Path
    run: dict[str, Any] = field(default_factory=dict)
    stats: dict[str, Any] | None = None
    records: dict[str, dict[str, Any]] = field(default_factory=dict)  # newest line of each episode
    logs: dict[str, list[dict[str, Any]]] = field(default_factory=dict)
    notes: list[str] = field(default_factory=list)


def read_jsonl(path: Path, notes: list[str]) -> list[dict[str, Any]]:
    """The JSON objects of a JSON-lines file; a cut or unreadable line is skipped and noted."""
    out = []
    for number, line in enumerate(path.read_text(errors="replace").splitlines(), 1):
        if not line.strip():
            continue
        try:
            value = json.loads(line)
        except json.JSONDecodeError:
            notes.append(f"{path.name} line {number} is cut or not JSON: skipped")
            continue
        if isinstance(value, dict):
            out.append(value)
        else:
            notes.append(f"{path.name} line {number} is not a JSON object: skipped")
    return out


def read_run_folder(folder: Path) -> RunFiles:
    """A `tsnav eval` (or `tsnav nav`) folder; UserError only when it holds no run at all."""
    folder = Path(folder)
    if not folder.is_dir():
        raise UserError(f"{folder} is not a folder: give a run folder tsnav eval or tsnav nav wrote")
    files = RunFiles(folder)
    if (folder / "episodes.jsonl").exists() or (folder / "run.json").exists():
        _read_eval(files)
    elif (folder / "events.jsonl").exists():
        _read_nav(files)
    else:
        raise UserError(f"{folder} holds no run: no episodes.jsonl, run.json or events.jsonl")
    return files


def _read_json(path: Path, notes: list[str]) -> dict[str, Any] | None:
    try:
        value = json.loads(path.read_text())
    except FileNotFoundError:
        notes.append(f"{path.name} is missing")
        return None
    except (OSError, json.JSONDecodeError) as exc:
        notes.append(f"{path.name} cannot be read ({exc}): left out")
        return None
    return value if isinstance(value, dict) else None


def _read_eval(files: RunFiles) -> None:
    folder, notes = files.folder, files.notes
    files.run = _read_json(folder / "run.json", notes) or {}
    if (folder / "episodes.jsonl").exists():
        for record in read_jsonl(folder / "episodes.jsonl", notes):
            if isinstance(record.get("episode_id"), str):
                files.records[record["episode_id"]] = record  # the newest line of an episode wins
    else:
        notes.append("episodes.jsonl is missing: no episode has finished")
    ids = list(files.run.get("episodes") or []) or sorted(files.records)
    logs = folder / "logs"
    for eid in dict.fromkeys([*ids, *files.records]):
        log = logs / f"{eid}.jsonl"
        if log.exists():
            files.logs[eid] = read_jsonl(log, notes)
        elif eid in files.records:
            notes.append(f"logs/{eid}.jsonl is missing: {eid} is shown without its steps")
            files.logs[eid] = []
    files.stats = summarise(list(files.records.values()))  # from the records, as stats.json is


def _read_nav(files: RunFiles) -> None:
    folder, notes = files.folder, files.notes
    events = read_jsonl(folder / "events.jsonl", notes)
    eid = next((e["episode_id"] for e in events if isinstance(e.get("episode_id"), str)), folder.name)
    record = _read_json(folder / "record.json", notes) or {"episode_id": eid}
    record.setdefault("status", "ok" if "metrics" in record else "unscored")
    files.run = {"split": None, "episodes": [eid], "nav": True}
    files.records[eid] = record
    files.logs[eid] = events
    scored = [r for r in files.records.values() if "metrics" in r]
    files.stats = summarise(scored) if scored else {"episodes": 0, "errors": 0}


def _split_episodes(files: RunFiles) -> dict[str, Episode]:
    split = files.run.get("split")
    if not split:
        return {}
    try:
        return {e.episode_id: e for e in load_split(split)}
    except UserError as exc:
        files.notes.append(f"reference paths not shown: {exc}")
        return {}


def _status(record: dict[str, Any] | None) -> str:
    if record is None:
        return "unfinished"
    if record.get("status") != "ok":
        return "error" if record.get("status") == "error" else str(record.get("status"))
    return "success" if (record.get("metrics") or {}).get("SR") else "failure"


def _outcome(record: dict[str, Any] | None, ep: Episode | None) -> dict[str, Any] | None:
    if record is None:
        return None
    out = {k: record[k] for k in ("status", "metrics", "error") if k in record}
    if ep is not None:
        out.update(goal=list(ep.goal_position), reference_path=[list(p) for p in ep.reference_path])
    return out


def site_data(files: RunFiles) -> tuple[dict[str, Any], dict[str, Any]]:
    """(the page's data, the maps to write: scene -> PNG bytes) of a read run folder."""
    split_eps = _split_episodes(files)
    episodes, maps, pngs = [], {}, {}
    for eid, events in files.logs.items():
        record = files.records.get(eid)
        notes: list[str] = []
        if record is None:
            notes.append("this episode has no record in episodes.jsonl: it did not finish")
        known = split_eps.get(eid)
        snaps = steps(events, eid, _outcome(record, known))
        scene = snaps[-1]["scene"] if snaps[-1]["scene"] is not None else (record or {}).get("scene")
        for snap in snaps:  # a log from before the `start` event still names its house and instruction
            snap["scene"] = scene
            if not snap["instruction"] and known is not None:
                snap["instruction"] = known.instruction
        if scene is not None and str(scene) not in maps:
            house = house_of(scene)
            if house is None:
                notes.append(f"house {scene} cannot be drawn here: no map")
            else:
                picture = map_picture(house)
                maps[str(scene)], pngs[str(scene)] = picture.frame, picture.png
        episodes.append({"episode_id": eid, "status": _status(record), "steps": snaps, "notes": notes})
    has_views = (files.folder / "views").is_dir()
    notes = list(files.notes)
    if not has_views:
        notes.append("no panorama pictures in this run: `tsnav eval --views` keeps them")
    run = files.run
    title = f"{run.get('split') or 'tsnav nav'} · {files.folder.name}"
    if run.get("stages"):
        title += f" · {run['stages']} · {run.get('describer', '')}"
    data = {"title": title, "stats": files.stats, "episodes": episodes, "views": has_views, "notes": notes}
    return {**data, "maps": maps}, pngs


def write_site(folder: Path, out: Path | None = None) -> Path:
    """Writes the run folder's page (index.html and maps/) to `out` (default RUN_DIR/view); its path."""
    files = read_run_folder(folder)
    out = Path(out) if out is not None else files.folder / "view"
    (out / "maps").mkdir(parents=True, exist_ok=True)
    data, pngs = site_data(files)
    for scene, png in pngs.items():
        (out / "maps" / f"{scene}.png").write_bytes(png)
    settings = {**STATIC_SETTINGS, "title": data["title"]}
    if out.resolve().parent != files.folder.resolve():  # the pictures are found from where the page is
        views = (files.folder / "views").resolve()
        settings["frame"] = views.as_uri() + "/{episode}/{frame}.jpg"
    page = render(settings, {**data, "maps": data.pop("maps")})
    index = out / "index.html"
    index.write_text(page)
    return index


# ---------------------------------------------------------------------------------------------- video
VIDEO_W = 1280
STEP_S = 1.5  # each decision on screen this long


def write_videos(folder: Path, out: Path | None = None, only: list[str] | None = None) -> list[Path]:
    """An MP4 per episode (`out`/EPISODE.mp4, default RUN_DIR/view): the panorama, the map with the path
    so far and the reasoner's text, one decision after another. Needs the run's views (--views)."""
    files = read_run_folder(folder)
    if not (files.folder / "views").is_dir():
        raise UserError(f"{folder} has no views/: run `tsnav eval --views` (or `tsnav nav`) to keep them")
    out = Path(out) if out is not None else files.folder / "view"
    out.mkdir(parents=True, exist_ok=True)
    data, _ = site_data(files)
    written = []
    for ep in data["episodes"]:
        if only and ep["episode_id"] not in only:
            continue
        path = out / f"{ep['episode_id']}.mp4"
        if _video(files.folder, ep, path):
            written.append(path)
    if only and not written:
        raise UserError(f"no video written: none of {', '.join(only)} has pictures in {folder}")
    return written


def _video(folder: Path, ep: dict[str, Any], path: Path) -> bool:
    """Writes one episode's MP4; False when it has no picture at all."""
    eid, status = ep["episode_id"], ep["status"]
    frames = [f for f in (_video_frame(folder, eid, status, s) for s in ep["steps"]) if f is not None]
    if not frames:
        return False
    h, w = frames[0].shape[:2]
    fps = 2.0
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"mp4v"), fps, (w, h))
    if not writer.isOpened():
        raise UserError(f"cannot write {path}: OpenCV has no MP4 encoder here")
    try:
        for frame in frames:
            for _ in range(max(1, round(STEP_S * fps))):
                writer.write(frame)
    finally:
        writer.release()
    return True


def _video_frame(folder: Path, eid: str, status: str, snap: dict[str, Any]) -> np.ndarray | None:
    """One decision as a BGR picture: the strip on top; the map and the text side by side below."""
    if snap.get("frame") is None:
        return None
    strip = cv2.imread(str(folder / "views" / eid / f"{snap['frame']}.jpg"))
    if strip is None:
        return None
    strip = cv2.resize(strip, (VIDEO_W, round(strip.shape[0] * VIDEO_W / strip.shape[1])))
    below_h = 420
    canvas = np.full((strip.shape[0] + below_h, VIDEO_W, 3), 255, np.uint8)
    canvas[: strip.shape[0]] = strip
    house = house_of(snap["scene"]) if snap.get("scene") is not None else None
    if house is not None:
        c = draw_house(house, ppm=40, labels=False)
        _draw_path(c, snap)
        m = c.bgr()
        scale = min(640 / m.shape[1], below_h / m.shape[0])
        m = cv2.resize(m, (int(m.shape[1] * scale), int(m.shape[0] * scale)))
        canvas[strip.shape[0] : strip.shape[0] + m.shape[0], : m.shape[1]] = m
    _draw_text(canvas, snap, status, x=660, y=strip.shape[0] + 24)
    return canvas


def _draw_path(c: MapCanvas, snap: dict[str, Any]) -> None:
    path = np.asarray([p[:2] for p in snap.get("path") or []], float)
    outcome = snap.get("outcome") or {}
    if outcome.get("reference_path"):
        c.polyline(np.asarray(outcome["reference_path"], float), (60, 170, 60), 3)
    c.polyline(path, (40, 90, 220), 3)
    pose = snap.get("pose")
    if pose:
        c.agent(pose["x"], pose["y"], pose["heading"], (220, 60, 40))


def _draw_text(canvas: np.ndarray, snap: dict[str, Any], status: str, x: int, y: int) -> None:
    plan = snap.get("plan") or []
    active = next((i for i, s in enumerate(plan) if s["state"] == "active"), None)
    lines = [f"{snap['episode_id']}  ({status}; decision {snap['decisions']})"]
    if active is not None:
        lines += textwrap.wrap(f"sub-goal {active + 1}/{len(plan)}: {plan[active]['text']}", 58)
    d = snap.get("decision")
    if d:
        dist = d.get("distance_m")
        dist = f"{dist:.1f} m" if isinstance(dist, int | float) and math.isfinite(dist) else "?"
        lines += textwrap.wrap(f"look now: {d.get('choice')} ({dist}): {d.get('thought')}", 58)[:6]
    verdicts = [v for v in snap.get("verdicts") or [] if "applied" in v]
    if verdicts:
        lines += textwrap.wrap(f"judge: {verdicts[-1]['applied']}: {verdicts[-1].get('reasoning')}", 58)[:4]
    if snap.get("result"):
        lines.append(f"ended: {snap['result'].get('end')}")
    for k, line in enumerate(lines[:16]):
        cv2.putText(
            canvas, line, (x, y + 24 * k), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (30, 30, 30), 1, cv2.LINE_AA
        )

"""`tsnav view`: a run folder as a static page and as MP4s. The run folder is real: two val_seen
episodes evaluated in this process (sim, perception, rules planner and judge) with their views kept;
each test works on its own copy."""

from __future__ import annotations

import json
import math
import re
import shutil
from pathlib import Path

import cv2
import pytest

from tsnav.dataset.episodes import load_split
from tsnav.evaluation.evaluate import RunFolder, evaluate
from tsnav.kernel.errors import UserError
from tsnav.navigator.config import NavConfig
from tsnav.ops.inprocess import InProcessServices
from tsnav.ops.viewer import read_run_folder, write_site, write_videos

pytestmark = pytest.mark.slow
CFG = NavConfig(max_steps=4)
FRAMES_PER_STEP = 3  # viewer.STEP_S (1.5 s) at the video's 2 frames a second


@pytest.fixture(scope="module")
def episodes():
    return load_split("val_seen")[:2]


@pytest.fixture(scope="module")
def run_folder(tmp_path_factory, episodes) -> Path:
    out = tmp_path_factory.mktemp("viewer") / "run"
    services = InProcessServices(workers=1)
    try:
        run = {"split": "val_seen", "stages": CFG.stages, "episodes": [e.episode_id for e in episodes]}
        evaluate(services, episodes, RunFolder(out, run, resume=False, views=True), CFG)
    finally:
        services.close()
    return out


@pytest.fixture
def run_copy(run_folder, tmp_path) -> Path:
    return Path(shutil.copytree(run_folder, tmp_path / "run"))


def page_data(index: Path) -> dict:
    m = re.search(r'<script id="data" type="application/json">(.*?)</script>', index.read_text(), re.S)
    assert m is not None
    return json.loads(m.group(1))


def page_settings(index: Path) -> dict:
    m = re.search(r'<script id="settings" type="application/json">(.*?)</script>', index.read_text(), re.S)
    assert m is not None
    return json.loads(m.group(1))


def records(folder: Path) -> list[dict]:
    return [json.loads(line) for line in (folder / "episodes.jsonl").read_text().splitlines()]


def log(folder: Path, eid: str) -> list[dict]:
    return [json.loads(line) for line in (folder / "logs" / f"{eid}.jsonl").read_text().splitlines()]


def count_frames(video_file: Path) -> int:
    """The frames an MP4 holds, read one by one (OpenCV opens it; each is the video's 1280 wide)."""
    video = cv2.VideoCapture(str(video_file))
    assert video.isOpened()
    frames = 0
    try:
        while True:
            ok, img = video.read()
            if not ok:
                return frames
            assert img.shape[1] == 1280
            frames += 1
    finally:
        video.release()


def test_the_page_holds_every_episode_with_its_steps_and_the_houses_maps(run_copy, episodes):
    index = write_site(run_copy)
    assert index == run_copy / "view" / "index.html"
    data = page_data(index)
    assert data["views"] is True and data["notes"] == []
    assert [e["episode_id"] for e in data["episodes"]] == [e.episode_id for e in episodes]
    by_id = {r["episode_id"]: r for r in records(run_copy)}
    for ep, shown in zip(episodes, data["episodes"], strict=True):
        snaps = shown["steps"]
        decisions = sum(e["type"] == "decision" for e in log(run_copy, ep.episode_id))
        assert len(snaps) == 1 + decisions + 1 and shown["notes"] == []
        assert all(s["outcome"] is None for s in snaps[:-1])
        last = snaps[-1]
        assert last["outcome"]["goal"] == list(ep.goal_position)
        assert last["outcome"]["reference_path"] == [list(p) for p in ep.reference_path]
        assert last["outcome"]["metrics"] == by_id[ep.episode_id]["metrics"]
        assert shown["status"] == ("success" if by_id[ep.episode_id]["metrics"]["SR"] else "failure")
        assert {s["scene"] for s in snaps} == {ep.scene} and snaps[0]["instruction"] == ep.instruction
        assert len(snaps[-1]["path"]) >= len(snaps[0]["path"]) >= 1
    for scene in {str(e.scene) for e in episodes}:
        png = run_copy / "view" / "maps" / f"{scene}.png"
        assert cv2.imread(str(png)) is not None
        assert data["maps"][scene]["width"] > 0
    assert data["stats"]["episodes"] == 2
    assert page_settings(index)["frame"] == "../views/{episode}/{frame}.jpg"


def test_a_page_written_elsewhere_finds_the_pictures_by_their_full_path(run_copy, tmp_path):
    index = write_site(run_copy, tmp_path / "elsewhere")
    assert index == tmp_path / "elsewhere" / "index.html"
    frame = page_settings(index)["frame"]
    assert frame == (run_copy / "views").resolve().as_uri() + "/{episode}/{frame}.jpg"


def test_a_damaged_folder_still_renders_and_says_what_is_wrong(run_copy, episodes):
    written = [r["episode_id"] for r in records(run_copy)]
    cut_id, kept_id = written[-1], written[0]
    lines = (run_copy / "episodes.jsonl").read_text().splitlines()
    last = lines[-1]
    (run_copy / "episodes.jsonl").write_text("\n".join([*lines[:-1], last[: len(last) // 2]]) + "\n")
    views = sorted((run_copy / "views" / cut_id).glob("*.jpg"))
    views[0].unlink()
    with (run_copy / "logs" / f"{cut_id}.jsonl").open("a") as f:
        f.write(json.dumps({"type": "teleport", "episode_id": cut_id, "t": 9.0}) + "\n")
    (run_copy / "logs" / f"{kept_id}.jsonl").unlink()

    data = page_data(write_site(run_copy))
    notes = data["notes"]
    assert f"episodes.jsonl line {len(lines)} is cut or not JSON: skipped" in notes
    assert f"logs/{kept_id}.jsonl is missing: {kept_id} is shown without its steps" in notes
    shown = {e["episode_id"]: e for e in data["episodes"]}
    assert set(shown) == {e.episode_id for e in episodes}
    cut = shown[cut_id]
    assert cut["status"] == "unfinished"
    assert cut["notes"] == ["this episode has no record in episodes.jsonl: it did not finish"]
    assert "1 event(s) of unknown type 'teleport', not shown" in cut["steps"][-1]["notes"]
    assert cut["steps"][-1]["outcome"] is None
    kept = shown[kept_id]
    assert len(kept["steps"]) == 1 and kept["steps"][0]["outcome"]["status"] == "ok"
    assert data["stats"]["episodes"] == 1

    # the videos skip the step whose picture is gone, and the episode with no steps
    assert write_videos(run_copy) == [run_copy / "view" / f"{cut_id}.mp4"]
    pictured = [
        s
        for s in cut["steps"]
        if s["frame"] is not None and (run_copy / "views" / cut_id / f"{s['frame']}.jpg").exists()
    ]
    assert len(pictured) < sum(s["frame"] is not None for s in cut["steps"])
    assert count_frames(run_copy / "view" / f"{cut_id}.mp4") == FRAMES_PER_STEP * len(pictured)


def test_a_folder_with_no_run_is_refused(tmp_path):
    with pytest.raises(UserError, match="holds no run"):
        write_site(tmp_path)
    with pytest.raises(UserError, match="not a folder"):
        write_site(tmp_path / "missing")
    (tmp_path / "file").write_text("x")
    with pytest.raises(UserError, match="not a folder"):
        read_run_folder(tmp_path / "file")


def test_a_video_per_episode_holds_each_pictured_step(run_copy, tmp_path):
    out = tmp_path / "videos"
    paths = write_videos(run_copy, out)
    data = page_data(write_site(run_copy))
    assert sorted(p.name for p in paths) == sorted(f"{e['episode_id']}.mp4" for e in data["episodes"])
    for ep in data["episodes"]:
        pictured = [s for s in ep["steps"] if s["frame"] is not None]
        assert pictured, "every decision of a --views run has its picture"
        assert count_frames(out / f"{ep['episode_id']}.mp4") == FRAMES_PER_STEP * len(pictured)


def test_only_the_episodes_asked_for_get_a_video(run_copy, episodes, tmp_path):
    one = episodes[0].episode_id
    assert write_videos(run_copy, tmp_path, only=[one]) == [tmp_path / f"{one}.mp4"]
    with pytest.raises(UserError, match="no video written"):
        write_videos(run_copy, tmp_path, only=["val_seen_9999"])


def test_videos_need_the_views(run_copy):
    shutil.rmtree(run_copy / "views")
    with pytest.raises(UserError, match="views/"):
        write_videos(run_copy)
    data = page_data(write_site(run_copy))  # the page does without them, and says so
    assert data["views"] is False
    assert "no panorama pictures in this run: `tsnav eval --views` keeps them" in data["notes"]


def test_a_nav_folder_is_read_as_a_run_of_one_episode(run_copy, episodes, tmp_path):
    ep = episodes[0]
    nav = tmp_path / f"nav-{ep.episode_id}"
    nav.mkdir()
    shutil.copy(run_copy / "logs" / f"{ep.episode_id}.jsonl", nav / "events.jsonl")
    record = next(r for r in records(run_copy) if r["episode_id"] == ep.episode_id)
    (nav / "record.json").write_text(json.dumps({k: record[k] for k in ("episode_id", "end", "metrics")}))
    data = page_data(write_site(nav))
    assert [e["episode_id"] for e in data["episodes"]] == [ep.episode_id]
    shown = data["episodes"][0]
    assert shown["status"] == ("success" if record["metrics"]["SR"] else "failure")
    assert shown["steps"][-1]["outcome"]["metrics"] == record["metrics"]
    assert "reference_path" not in shown["steps"][-1]["outcome"]  # a nav run names no split
    assert data["views"] is False and data["stats"]["episodes"] == 1
    assert (nav / "view" / "maps" / f"{ep.scene}.png").exists()
    (nav / "record.json").unlink()
    data = page_data(write_site(nav))
    assert "record.json is missing" in data["notes"] and data["episodes"][0]["status"] == "unscored"


def test_a_nan_in_a_log_does_not_stop_the_page(run_copy, episodes):
    eid = episodes[0].episode_id
    with (run_copy / "logs" / f"{eid}.jsonl").open("a") as f:
        f.write(
            json.dumps(
                {"type": "decision", "episode_id": eid, "t": 9.0, "sub_goal": 0, "distance_m": math.nan}
            )
        )
        f.write("\n")
    write_site(run_copy)


def test_a_log_from_before_the_start_and_candidates_events_still_names_its_house_and_instruction(
    run_copy, episodes
):
    for ep in episodes:
        path = run_copy / "logs" / f"{ep.episode_id}.jsonl"
        old = [e for e in log(run_copy, ep.episode_id) if e["type"] not in ("start", "candidates")]
        path.write_text("".join(json.dumps(e) + "\n" for e in old))
    data = page_data(write_site(run_copy))
    for ep, shown in zip(episodes, data["episodes"], strict=True):
        assert {s["scene"] for s in shown["steps"]} == {ep.scene}
        assert {s["instruction"] for s in shown["steps"]} == {ep.instruction}
        assert all(s["frame"] is None and s["notes"] == [] for s in shown["steps"])
        assert shown["steps"][-1]["outcome"]["goal"] == list(ep.goal_position)
    assert (run_copy / "view" / "maps" / f"{episodes[0].scene}.png").exists()
    assert write_videos(run_copy) == []  # no step names a picture

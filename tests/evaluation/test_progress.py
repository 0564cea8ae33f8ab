"""An evaluation's progress (`evaluate(..., announce=...)`, what `eval/progress` and the dashboard show)
and the views it keeps (`RunFolder(views=True)`). Real episodes in this process for what they write;
a stand-in runner for the bookkeeping of errors, faults and resumes."""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np
import pytest

from tsnav.dataset.episodes import load_split
from tsnav.evaluation.evaluate import RunFolder, evaluate
from tsnav.evaluation.metrics import METRIC_NAMES
from tsnav.navigator.config import NavConfig
from tsnav.ops.inprocess import InProcessServices
from tsnav.world.topdown import STRIP_GAP, STRIP_VIEW_PX

CFG = NavConfig(max_steps=4)


def manifest(episodes) -> dict:
    return {"split": "val_seen", "stages": CFG.stages, "episodes": [e.episode_id for e in episodes]}


def lines(folder: Path) -> list[dict]:
    return [json.loads(x) for x in (folder / "episodes.jsonl").read_text().splitlines()]


@pytest.fixture(scope="module")
def episodes():
    return load_split("val_seen")[:2]


@pytest.fixture(scope="module")
def real_run(tmp_path_factory, episodes):
    """(folder, [(announcement, the records written when it came)]) of two real episodes, views kept."""
    out = tmp_path_factory.mktemp("progress") / "run"
    heard: list[tuple[dict, list[dict]]] = []
    services = InProcessServices(workers=1)
    try:
        folder = RunFolder(out, manifest(episodes), resume=False, views=True)
        evaluate(services, episodes, folder, CFG, announce=lambda p: heard.append((p, lines(out))))
    finally:
        services.close()
    return out, heard


@pytest.mark.slow
def test_each_written_record_is_announced_with_the_run_so_far(real_run, episodes):
    out, heard = real_run
    written = lines(out)
    assert len(heard) == len(written) == 2
    by_id = {e.episode_id: e for e in episodes}
    for n, (progress, on_disk) in enumerate(heard, 1):
        assert (progress["total"], progress["done"], progress["errors"]) == (2, n, 0)
        assert on_disk == written[:n]  # announced once written, not before
        so_far = [r["metrics"] for r in written[:n]]
        assert progress["SR"] == pytest.approx(sum(m["SR"] for m in so_far) / n)
        assert progress["SPL"] == pytest.approx(sum(m["SPL"] for m in so_far) / n)
        told, record = progress["episode"], written[n - 1]
        assert told["episode_id"] == record["episode_id"] and told["status"] == "ok"
        assert told["metrics"] == record["metrics"]
        ep = by_id[told["episode_id"]]
        assert told["goal"] == list(ep.goal_position)
        assert told["reference_path"] == [list(p) for p in ep.reference_path]
    json.dumps([p for p, _ in heard], allow_nan=False)  # what goes on the bus as JSON-safe data


@pytest.mark.slow
def test_the_views_hold_a_picture_of_every_perceived_frame(real_run, episodes):
    out, _ = real_run
    for ep in episodes:
        log = [json.loads(x) for x in (out / "logs" / f"{ep.episode_id}.jsonl").read_text().splitlines()]
        frames = [e["frame"] for e in log if e["type"] == "candidates"]
        assert frames == list(range(len(frames))) and len(frames) >= 2
        pictures = {int(p.stem) for p in (out / "views" / ep.episode_id).glob("*.jpg")}
        assert pictures == set(frames)
        for frame in (frames[0], frames[-1]):
            img = cv2.imread(str(out / "views" / ep.episode_id / f"{frame}.jpg"))
            assert img.shape == (STRIP_VIEW_PX, 12 * STRIP_VIEW_PX + 11 * STRIP_GAP, 3)


def test_save_frame_writes_the_strip_of_a_panorama(tmp_path):
    folder = RunFolder(tmp_path, {"split": "val_seen"}, resume=False, views=True)
    rgb = np.zeros((12, 32, 32, 3), np.uint8)
    rgb[0] = 255  # view 0, straight ahead: the strip's slot 5
    folder.save_frame("ep", 3, {"rgb": rgb})
    img = cv2.imread(str(tmp_path / "views" / "ep" / "3.jpg"))
    assert img.shape == (STRIP_VIEW_PX, 12 * STRIP_VIEW_PX + 11 * STRIP_GAP, 3)
    slot = 5 * (STRIP_VIEW_PX + STRIP_GAP)
    assert img[:, slot + 10 : slot + STRIP_VIEW_PX - 10].min() > 200
    assert img[:, 10 : STRIP_VIEW_PX - 10].max() < 50


# ---------------------------------------------------------------------- with a stand-in runner (fast)
class Runner:
    """Stands for run_episode: records what it was given; `plan` says each call's outcome in turn."""

    def __init__(self, plan: list[str]):
        self.plan, self.calls = list(plan), []

    def __call__(self, services, cfg, ep, worker=0, sink=None, agent="three-step", **kw):
        self.calls.append({"episode_id": ep.episode_id, **kw})
        outcome = self.plan.pop(0)
        record = {"episode_id": ep.episode_id, "scene": ep.scene, "worker": worker}
        if outcome == "fault":
            return {**record, "status": "error", "error": "ServiceGone: sim", "fault": "ServiceGone"}, None
        if outcome == "error":
            return {**record, "status": "error", "error": "the reasoner broke"}, None
        sr = 1.0 if outcome == "success" else 0.0
        return {
            **record,
            "status": "ok",
            "metrics": {**dict.fromkeys(METRIC_NAMES, 0.5), "SR": sr, "SPL": sr},
        }, None


def test_errors_are_counted_done_and_not_scored(tmp_path, episodes):
    heard: list[dict] = []
    runner = Runner(["error", "success"])
    evaluate(
        None,
        episodes,
        RunFolder(tmp_path, manifest(episodes), False),
        CFG,
        runner=runner,
        announce=heard.append,
    )
    assert [(p["done"], p["errors"], p["SR"], p["SPL"]) for p in heard] == [
        (1, 1, None, None),
        (2, 1, 1.0, 1.0),
    ]
    assert heard[0]["episode"]["status"] == "error" and heard[0]["episode"]["error"] == "the reasoner broke"
    assert heard[0]["episode"]["goal"] == list(episodes[0].goal_position)
    assert "metrics" not in heard[0]["episode"]


def test_an_attempt_a_fault_cut_short_is_not_announced(tmp_path, episodes):
    heard: list[dict] = []
    runner = Runner(["fault", "failure", "success"])
    evaluate(
        None,
        episodes,
        RunFolder(tmp_path, manifest(episodes), False),
        CFG,
        runner=runner,
        announce=heard.append,
    )
    assert [c["episode_id"] for c in runner.calls] == [
        episodes[0].episode_id,
        episodes[1].episode_id,
        episodes[0].episode_id,
    ]
    assert [(p["episode"]["episode_id"], p["done"]) for p in heard] == [
        (episodes[1].episode_id, 1),
        (episodes[0].episode_id, 2),
    ]
    assert heard[-1]["SR"] == 0.5


def test_a_resumed_run_counts_what_it_had_done(tmp_path, episodes):
    run = manifest(episodes)
    evaluate(None, episodes[:1], RunFolder(tmp_path, run, False), CFG, runner=Runner(["success"]))
    heard: list[dict] = []
    runner = Runner(["failure"])
    evaluate(None, episodes, RunFolder(tmp_path, run, True), CFG, runner=runner, announce=heard.append)
    assert [c["episode_id"] for c in runner.calls] == [episodes[1].episode_id]
    assert [(p["total"], p["done"], p["SR"]) for p in heard] == [(2, 2, 0.5)]


def test_frames_are_handed_to_the_runner_only_when_views_are_kept(tmp_path, episodes):
    without = Runner(["success"])
    evaluate(None, episodes[:1], RunFolder(tmp_path / "a", manifest(episodes), False), CFG, runner=without)
    assert "frames" not in without.calls[0] and not (tmp_path / "a" / "views").exists()
    kept = Runner(["success"])
    folder = RunFolder(tmp_path / "b", manifest(episodes), False, views=True)
    evaluate(None, episodes[:1], folder, CFG, runner=kept)
    assert kept.calls[0]["frames"] == folder.save_frame

"""The CLI as a user runs it: separate processes, exit codes, files written, one-line errors."""

from __future__ import annotations

import gzip
import json
import os
import subprocess
import sys

import cv2
import mujoco
import pytest


def tsnav(*args: str, cwd=None, env=None) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "tsnav", *args],
        capture_output=True,
        text=True,
        cwd=cwd,
        timeout=300,
        env=None if env is None else {**os.environ, **env},
    )


def test_help_lists_the_commands():
    out = tsnav("--help")
    assert out.returncode == 0
    for cmd in ("scene", "dataset", "bench"):
        assert cmd in out.stdout
    assert "Example" in tsnav("scene", "show", "--help").stdout


def test_scene_show_writes_mjcf_map_and_panorama(tmp_path):
    out = tsnav("scene", "show", "17", "--out", str(tmp_path / "h17"))
    assert out.returncode == 0, out.stderr
    assert "rooms" in out.stdout and "wrote" in out.stdout
    d = tmp_path / "h17"
    model = mujoco.MjModel.from_xml_path(str(d / "house.xml"))
    assert model.ncam == 12
    pano = cv2.imread(str(d / "panorama.png"))
    assert pano.shape[0] == 224 and pano.shape[1] >= 12 * 224
    assert cv2.imread(str(d / "map.png")).shape[0] > 300
    # the saved house loads back and gives the same model
    again = tsnav("scene", "show", str(d / "house.json"), "--out", str(tmp_path / "again"))
    assert again.returncode == 0, again.stderr
    assert (tmp_path / "again" / "house.xml").read_text() == (d / "house.xml").read_text()


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (("scene", "show", "no-such-house"), "neither a seed"),
        (("scene", "show", "99999999999"), "unknown scene seed"),
        (("scene", "show", "17", "--pose", "1,2"), "must be X,Y,HEADING"),
        (("scene", "show", "17", "--pose", "0.02,0.02,0"), "collides with"),
        (("scene", "show", "17", "--pose", "-3,1,0"), "outside the house"),
        (("dataset", "show", "val_nope"), "unknown split"),
        (("dataset", "build", "--split", "nope", "--check"), "unknown split"),
    ],
)
def test_user_mistakes_get_one_line_errors(args, message, tmp_path):
    out = tsnav(*args, cwd=tmp_path)
    assert out.returncode == 2
    assert message in out.stderr
    assert "Traceback" not in out.stderr


def test_an_unreadable_scene_file_is_named(tmp_path):
    bad = tmp_path / "house.json"
    bad.write_text("{not json")
    out = tsnav("scene", "show", str(bad), "--out", str(tmp_path / "o"))
    assert out.returncode == 2 and "not valid JSON" in out.stderr and str(bad) in out.stderr
    bad.write_text(json.dumps({"seed": 1}))
    out = tsnav("scene", "show", str(bad), "--out", str(tmp_path / "o"))
    assert out.returncode == 2 and "not a tsnav house" in out.stderr


def test_dataset_show_json_lines():
    out = tsnav("dataset", "show", "val_unseen", "--format", "json", "--limit", "3")
    assert out.returncode == 0, out.stderr
    lines = [json.loads(line) for line in out.stdout.splitlines()]
    assert len(lines) == 3
    assert {"episode_id", "scene", "instruction", "reference_path", "geodesic_distance"} <= set(lines[0])


@pytest.mark.slow
def test_bench_sim_reports_ratios(tmp_path):
    out = tsnav("bench", "sim", "--rounds", "3", "--json", str(tmp_path / "b.json"))
    assert out.returncode == 0, out.stderr
    result = json.loads((tmp_path / "b.json").read_text())
    p = result["panorama"]
    assert p["ms"]["tsnav"] > 0 and p["ms"]["bare"] > 0 and p["ratio_vs_bare"] > 0
    assert p["drawn_geoms_unmerged"] > p["drawn_geoms_rgb_pass"]
    assert p["gl"]["platform"] in ("egl", "osmesa", "glfw") and p["gl"]["renderer"] and p["gl"]["version"]
    assert p["multisample"]["default"] == 4 and p["multisample"]["other"] == 0
    assert p["ms"]["multisample_other"] > 0 and "0 samples per pixel" in out.stdout
    assert result["actions"]["us_per_action"] > 0 and result["geodesic"]["us_per_query"] > 0


@pytest.mark.slow
def test_bench_step_breaks_a_step_down_against_a_same_run_baseline(tmp_path):
    from tsnav.bench.step import PARTS

    out = tsnav("bench", "step", "--episodes", "1", "--json", str(tmp_path / "s.json"))
    assert out.returncode == 0, out.stderr
    result = json.loads((tmp_path / "s.json").read_text())
    assert result["describer"] == "segmenter"
    for variant in ("shipped", "carried", "baseline"):
        m = result[variant]["median_ms"]
        assert result[variant]["steps"] > 0 and set(m) == {*PARTS, "step"}
        assert m["render"] > 0 and m["describe"] > 0 and m["step"] > 0
    assert result["step_ratio"] > 0 and result["carried_ratio"] > 0
    # the panorama crosses the navigator's link only when carried: 4 MB or more each way, else none
    assert result["shipped"]["link_mb"]["max"] < result["link_target_mb"] == 0.5
    assert result["carried"]["link_mb"]["median"] > 4 * result["shipped"]["link_mb"]["max"]
    assert result["shipped"]["median_ms"]["fetch"] > 0  # perception fetched it


def test_plan_prints_sub_instructions_and_reads_stdin():
    out = tsnav("plan", "Walk out of the bedroom and turn left. Stop next to the fridge.", "--format", "json")
    assert out.returncode == 0, out.stderr
    subs = json.loads(out.stdout)["sub_instructions"]
    assert len(subs) >= 2 and subs[-1]["landmarks"] == ["fridge"]
    lines = subprocess.run(
        [sys.executable, "-m", "tsnav", "plan", "-", "--format", "jsonl"],
        input="Turn left. Go past the sofa.\n\nStop at the door.\n",
        capture_output=True,
        text=True,
        timeout=60,
    ).stdout.splitlines()
    assert [len(json.loads(x)["sub_instructions"]) for x in lines] == [2, 0, 1]
    empty = tsnav("plan", "  ")
    assert empty.returncode == 2 and "empty" in empty.stderr


@pytest.mark.slow
def test_bench_waypoints_scores_both_predictors(tmp_path):
    out = tsnav("bench", "waypoints", "--per-house", "1", "--json", str(tmp_path / "w.json"))
    assert out.returncode == 0, out.stderr
    result = json.loads((tmp_path / "w.json").read_text())
    assert result["panoramas"] == 10 and set(result["predictors"]) == {"geometric", "learned"}
    for m in result["predictors"].values():
        assert 0.0 <= m["open"] <= 1.0 and m["d_c"] >= 0 and m["latency_ms"] > 0


@pytest.mark.slow
def test_bench_fabric_reports_its_three_figures(tmp_path):
    out = tsnav("bench", "fabric", "--rounds", "3", "--json", str(tmp_path / "f.json"))
    assert out.returncode == 0, out.stderr
    result = json.loads((tmp_path / "f.json").read_text())
    assert (
        result["panorama"]["ms_through_sim_service"] > 0 and result["protocol"]["payload_bytes"] > 1_000_000
    )
    assert result["tap"]["ms_step_alone"] > 0
    q = result["protocol"]
    assert q["ms_tsnav_request"] > 0 and q["ms_tsnav_request_inline"] > 0
    assert q["ms_tsnav_request_fresh_frame"] > 0


@pytest.mark.parametrize(("model", "houses"), [("segmenter", "--extra-houses"), ("groups", "--houses")])
def test_training_refuses_evaluation_houses_before_rendering(tmp_path, model, houses):
    out = tsnav("train", model, houses, "2000-2001", "--out-dir", str(tmp_path))
    assert out.returncode != 0 and "val_unseen" in out.stdout + out.stderr
    bad = tsnav("train", model, houses, "many", "--out-dir", str(tmp_path))
    assert bad.returncode == 2 and houses in bad.stdout + bad.stderr
    assert not any(tmp_path.iterdir())


JUNK = b"\x89\xff\x00\x13garbage\x00" * 40


@pytest.mark.parametrize(
    ("name", "content", "args", "env", "message"),
    [
        ("house.json", JUNK, ("scene", "show", "{f}", "--out", "{d}/o"), {}, "cannot read scene file"),
        (
            "house.json",
            b'{"seed": 1, "rooms": [], "walls": [], "doors": [], "objects": [], "outline": {"x0": 0,'
            b' "y0": 0, "x1": NaN, "y1": 3}, "wall_height": 2.7, "generator_version": "x"}',
            ("scene", "show", "{f}", "--out", "{d}/o"),
            {},
            "not a finite number",
        ),
        (
            "val_unseen.json.gz",
            JUNK,
            ("dataset", "show", "val_unseen"),
            {"TSNAV_DATA": "{d}"},
            "unreadable or malformed",
        ),
        (
            "val_unseen.json.gz",
            # no clock in the bytes, which are in the test's id: both xdist workers must collect it alike
            gzip.compress(b'{"episodes": [{"episode_id": 7}]}', mtime=0),
            ("dataset", "show", "val_unseen"),
            {"TSNAV_DATA": "{d}"},
            "unreadable or malformed",
        ),
        ("lab.toml", JUNK, ("config", "show", "--config", "{f}"), {}, "lab.toml"),
        ("run.mcap", JUNK, ("replay", "{f}"), {}, "is not an MCAP file"),
    ],
)
def test_corrupt_and_hostile_files_get_one_clear_line(tmp_path, name, content, args, env, message):
    f = tmp_path / name
    f.write_bytes(content)
    fill = lambda v: v.format(f=f, d=tmp_path)  # noqa: E731
    out = tsnav(*map(fill, args), env={k: fill(v) for k, v in env.items()}, cwd=tmp_path)
    assert out.returncode == 2, out.stdout + out.stderr
    assert message in out.stderr and "Traceback" not in out.stderr
    assert len(out.stderr.strip().splitlines()) <= 3, out.stderr

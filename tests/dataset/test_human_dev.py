"""The human-written development split: what it holds, that its paths are its sources', that its
language is not the speaker's, and that the file is exactly its annotations over the source splits."""

from __future__ import annotations

import hashlib
import json
import os
import re
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from tsnav.dataset.episodes import (
    GENERATED_SPLITS,
    HUMAN_SPLITS,
    SPLITS,
    data_root,
    dataset_id,
    encode_split,
    load_split,
    read_ids,
    select_episodes,
    split_path,
)
from tsnav.dataset.human import (
    SOURCE_SPLITS,
    annotations_path,
    assemble,
    build_human_split,
    read_annotations,
    source_ids,
)
from tsnav.kernel.errors import UserError
from tsnav.world.generator import GENERATOR_VERSION

REPO = Path(__file__).resolve().parents[2]
MAX_TRIGRAM_SHARE = 0.4  # of an instruction's word trigrams, at most this share may occur in its source's
MAX_MEAN_TRIGRAM_SHARE = 0.1


@pytest.fixture(scope="module")
def human():
    return load_split("human_dev")


@pytest.fixture(scope="module")
def sources():
    return {e.episode_id: e for s in SOURCE_SPLITS for e in load_split(s)}


def trigrams(text: str) -> set[tuple[str, ...]]:
    words = re.findall(r"[a-z']+", text.lower())
    return {tuple(words[i : i + 3]) for i in range(len(words) - 2)}


def trigram_share(text: str, other: str) -> float:
    """The share of `text`'s word trigrams that also occur in `other`."""
    mine = trigrams(text)
    return len(mine & trigrams(other)) / max(len(mine), 1)


def test_the_split_is_listed_apart_from_the_generated_ones():
    assert "human_dev" in SPLITS and HUMAN_SPLITS == ("human_dev", "reworded_dev")
    assert "human_dev" not in GENERATED_SPLITS and set(GENERATED_SPLITS) | set(HUMAN_SPLITS) == set(SPLITS)


def test_it_loads_with_60_episodes_from_many_houses_and_both_source_splits(human):
    assert len(human) >= 60
    assert [e.episode_id for e in human] == [f"human_dev_{k:04d}" for k in range(len(human))]
    assert all(e.split == "human_dev" and e.family == "human" and e.style == "r2r" for e in human)
    by_split = source_ids(human)
    assert set(by_split) == {"train", "val_seen"}
    assert min(len(v) for v in by_split.values()) >= 25
    assert len({e.scene for e in human}) >= 30
    d = np.array([e.geodesic_distance for e in human])
    assert d.min() < 7.0 and d.max() > 15.0  # short and long paths


def test_ids_and_sources_are_unique_and_not_in_any_other_split(human):
    ids = [e.episode_id for e in human]
    assert len(set(ids)) == len(ids)
    src = [e.source_episode for e in human]
    assert len(set(src)) == len(src)
    others = {e.episode_id for s in GENERATED_SPLITS for e in load_split(s)}
    assert not set(ids) & others


def test_every_episode_keeps_its_source_episodes_path(human, sources):
    for e in human:
        src = sources[e.source_episode]
        assert e.split != src.split
        assert (e.scene, e.start_position, e.start_heading, e.goal_position) == (
            src.scene,
            src.start_position,
            src.start_heading,
            src.goal_position,
        )
        assert e.reference_path == src.reference_path and e.route == src.route
        assert e.geodesic_distance == src.geodesic_distance


def test_no_instruction_copies_its_source_speakers(human, sources):
    shares = []
    for e in human:
        speaker = sources[e.source_episode].instruction
        assert e.instruction.strip().lower() != speaker.strip().lower(), e.episode_id
        share = trigram_share(e.instruction, speaker)
        assert share <= MAX_TRIGRAM_SHARE, (e.episode_id, round(share, 2))
        shares.append(share)
    assert np.mean(shares) <= MAX_MEAN_TRIGRAM_SHARE
    # and no two human instructions are the same text
    assert len({e.instruction for e in human}) == len(human)


def test_the_trigram_measure_catches_a_copy():
    speaker = "Walk out of the bedroom and turn left. Go down the hallway and stop at the sofa."
    assert trigram_share(speaker, speaker) == 1.0
    near = "Walk out of the bedroom and turn left, go down the hallway, then stop by the sofa."
    assert trigram_share(near, speaker) > MAX_TRIGRAM_SHARE
    assert trigram_share("Head into the kitchen and wait by the fridge.", speaker) == 0.0


def test_instructions_vary_in_length_like_people_write(human):
    words = np.array([len(e.instruction.split()) for e in human])
    assert words.min() <= 25 and words.max() >= 70
    assert 30 <= words.mean() <= 60


def test_the_manifest_names_the_files_digest():
    manifest = json.loads((data_root() / "manifest.json").read_text())
    blob = split_path("human_dev").read_bytes()
    assert manifest["human_dev"] == {"episodes": 60, "sha256": hashlib.sha256(blob).hexdigest()}
    assert dataset_id("human_dev") == f"tsnav-r2r-1.0/human_dev@{hashlib.sha256(blob).hexdigest()[:12]}"


def test_the_file_is_its_annotations_over_the_current_sources():
    episodes = build_human_split("human_dev")
    rebuilt = encode_split("human_dev", episodes, GENERATOR_VERSION)
    assert rebuilt == split_path("human_dev").read_bytes()
    records = read_annotations("human_dev")
    assert len(records) == len(episodes) >= 60  # one record per episode
    assert all(r["note"] and r["styles"] for r in records)  # the record of how each was written


def test_generated_splits_keep_their_format(tmp_path):
    """The optional field does not appear in generated files (their bytes are what build --check checks)."""
    ep = load_split("val_unseen")[0]
    assert ep.source_episode is None and "source_episode" not in ep.to_dict()
    assert load_split("human_dev")[0].to_dict()["source_episode"].startswith("val_seen_")


def test_bad_annotations_are_named(tmp_path):
    bad = tmp_path / "a.jsonl"
    bad.write_text(json.dumps({"source_episode": "val_unseen_0001", "instruction": "Go."}) + "\n")
    with pytest.raises(UserError, match="not from train or val_seen"):
        assemble("human_dev", read_annotations("human_dev", bad))
    bad.write_text(json.dumps({"source_episode": "train_9999", "instruction": "Go."}) + "\n")
    with pytest.raises(UserError, match="not in split train"):
        assemble("human_dev", read_annotations("human_dev", bad))
    line = json.dumps({"source_episode": "train_0001", "instruction": "Go."})
    bad.write_text(line + "\n" + line + "\n")
    with pytest.raises(UserError, match="annotated twice"):
        read_annotations("human_dev", bad)
    bad.write_text('{"instruction": "Go."}\n')
    with pytest.raises(UserError, match=r"a\.jsonl:1"):
        read_annotations("human_dev", bad)
    with pytest.raises(UserError, match="not a human-written split"):
        read_annotations("val_seen")
    assert annotations_path("human_dev").exists()


def test_selecting_episodes_by_id(tmp_path):
    eps = load_split("val_seen")
    f = tmp_path / "ids.txt"
    f.write_text("# three of them\nval_seen_0042\n\nval_seen_0003  # a comment\nval_seen_0010\n")
    chosen = select_episodes(eps, read_ids(f), "val_seen")
    assert [e.episode_id for e in chosen] == ["val_seen_0042", "val_seen_0003", "val_seen_0010"]
    with pytest.raises(UserError, match="has no episode 'train_0001'"):
        select_episodes(eps, ["val_seen_0001", "train_0001"], "val_seen")
    with pytest.raises(UserError, match="more than once"):
        select_episodes(eps, ["val_seen_0001", "val_seen_0001"], "val_seen")
    f.write_text("# nothing\n")
    with pytest.raises(UserError, match="lists no episode ids"):
        read_ids(f)
    with pytest.raises(UserError, match="cannot read"):
        read_ids(tmp_path / "absent.txt")


def tsnav(*args: str, cwd=None, timeout: float = 600) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "tsnav", *args], capture_output=True, text=True, cwd=cwd, timeout=timeout
    )


def test_dataset_show_lists_it_with_its_sources():
    out = tsnav("dataset", "show", "human_dev", "--format", "json", "--limit", "2")
    assert out.returncode == 0, out.stderr
    rows = [json.loads(line) for line in out.stdout.splitlines()]
    assert [r["episode_id"] for r in rows] == ["human_dev_0000", "human_dev_0001"]
    assert all(r["source_episode"] and r["family"] == "human" for r in rows)
    table = tsnav("dataset", "show", "human_dev", "--limit", "1")
    assert table.returncode == 0 and "source" in table.stdout and "60 episodes" in table.stdout


def test_build_check_of_the_human_split_alone_and_skipping_it():
    out = tsnav("dataset", "build", "--split", "human_dev", "--check")
    assert out.returncode == 0, out.stderr + out.stdout
    assert "human_dev: 60 episodes, identical" in out.stdout


def test_build_check_fails_when_the_file_drifts_from_its_annotations(tmp_path):
    root = tmp_path / "data"
    root.mkdir()
    for s in (*SOURCE_SPLITS, "human_dev"):
        (root / f"{s}.json.gz").write_bytes(split_path(s).read_bytes())
    eps = load_split("human_dev", root)
    eps[0] = replace(eps[0], instruction="Something else.")
    (root / "human_dev.json.gz").write_bytes(encode_split("human_dev", eps, GENERATOR_VERSION))
    out = subprocess.run(
        [
            sys.executable,
            "-m",
            "tsnav",
            "dataset",
            "build",
            "--split",
            "human_dev",
            "--check",
            "--out",
            str(root),
        ],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert out.returncode == 2 and "human_dev" in out.stderr


@pytest.mark.slow
def test_build_check_still_passes_for_every_generated_split_and_skips_human_dev():
    out = tsnav("dataset", "build", "--check", timeout=900)
    assert out.returncode == 0, out.stderr + out.stdout
    for s in GENERATED_SPLITS:
        assert re.search(rf"{s}: \d+ episodes, identical", out.stdout), s
    assert "human_dev: written by hand, not generated; skipped" in out.stdout
    assert "human_dev: 60 episodes" not in out.stdout


@pytest.mark.slow
def test_annotate_views_shows_the_path_and_never_the_speakers_instruction(tmp_path):
    ep = load_split("val_seen")[4]
    env = {**os.environ, "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl")}
    out = subprocess.run(
        [
            sys.executable,
            str(REPO / "scripts" / "annotate_views.py"),
            "val_seen",
            ep.episode_id,
            "--out",
            str(tmp_path),
        ],
        capture_output=True,
        text=True,
        timeout=300,
        env=env,
    )
    assert out.returncode == 0, out.stderr
    folder = tmp_path / ep.episode_id
    names = {p.name for p in folder.iterdir()}
    assert {"map.png", "views.png", "info.json", "pano_0_start.png"} <= names
    assert (
        any(n.endswith("_goal.png") for n in names) and len([n for n in names if n.startswith("pano_")]) >= 4
    )
    import cv2

    assert cv2.imread(str(folder / "pano_0_start.png")).shape[0] == 224
    info = json.loads((folder / "info.json").read_text())
    assert info["episode_id"] == ep.episode_id and info["rooms_along_path"]
    text = (folder / "info.json").read_text() + out.stdout + out.stderr
    assert ep.instruction not in text and "instruction" not in text
    bad = subprocess.run(
        [
            sys.executable,
            str(REPO / "scripts" / "annotate_views.py"),
            "val_seen",
            "val_seen_9999",
            "--out",
            str(tmp_path),
        ],
        capture_output=True,
        text=True,
        timeout=120,
        env=env,
    )
    assert bad.returncode == 2 and "no episode" in bad.stderr

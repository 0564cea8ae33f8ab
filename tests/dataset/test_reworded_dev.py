"""The reworded development split: the speaker's val_seen paths and content, said in other voices by hand.

It holds the route fixed and changes only the wording, so that the paired comparison with the speaker's
instruction on the same path measures what phrasing alone costs the reasoner."""

from __future__ import annotations

import hashlib
import json
import re

import numpy as np
import pytest

from tsnav.dataset.episodes import GENERATED_SPLITS, data_root, encode_split, load_split, split_path
from tsnav.dataset.human import build_human_split, read_annotations, source_ids
from tsnav.world.generator import GENERATOR_VERSION

SPLIT = "reworded_dev"
MAX_MEAN_TRIGRAM_SHARE = 0.35  # the content words stay (the same rooms and things), the phrasing does not
STYLES = {"casual", "landmark_first"}


@pytest.fixture(scope="module")
def reworded():
    return load_split(SPLIT)


@pytest.fixture(scope="module")
def speaker():
    return {e.episode_id: e for e in load_split("val_seen")}


def trigrams(text: str) -> set[tuple[str, ...]]:
    words = re.findall(r"[a-z']+", text.lower())
    return {tuple(words[i : i + 3]) for i in range(len(words) - 2)}


def test_it_holds_every_val_seen_path(reworded, speaker):
    assert [e.episode_id for e in reworded] == [f"{SPLIT}_{k:04d}" for k in range(100)]
    assert [e.source_episode for e in reworded] == sorted(speaker)
    assert set(source_ids(reworded)) == {"val_seen"}
    assert {e.scene for e in reworded} == {e.scene for e in speaker.values()}
    sources = [e.source_episode for e in reworded]
    assert len(set(sources)) == len(sources)
    assert not {e.episode_id for e in reworded} & {
        e.episode_id for s in GENERATED_SPLITS for e in load_split(s)
    }


def test_every_episode_is_its_sources_path_with_a_new_wording(reworded, speaker):
    shares = []
    for e in reworded:
        src = speaker[e.source_episode]
        assert (e.scene, e.start_position, e.start_heading, e.goal_position, e.route) == (
            src.scene,
            src.start_position,
            src.start_heading,
            src.goal_position,
            src.route,
        )
        assert e.instruction.lower() != src.instruction.lower()
        mine = trigrams(e.instruction)
        shares.append(len(mine & trigrams(src.instruction)) / len(mine))
    assert np.mean(shares) <= MAX_MEAN_TRIGRAM_SHARE


def test_the_voices_are_recorded_and_are_not_the_speakers(reworded):
    records = read_annotations(SPLIT)
    assert len(records) == len(reworded)  # one record per episode
    assert all(set(r["styles"]) <= STYLES and r["note"] for r in records)
    assert {s for r in records for s in r["styles"]} == STYLES
    # the speaker's sequencing words and formal verbs, which the rewording drops
    for e in reworded:
        low = e.instruction.lower()
        assert not re.search(
            r"(?:^|[.!?]\s+)(?:first|finally|next|after that),|\bproceed|\bmake a (?:left|right) turn", low
        )


def test_the_file_is_its_annotations_and_the_manifest_its_digest():
    blob = split_path(SPLIT).read_bytes()
    assert encode_split(SPLIT, build_human_split(SPLIT), GENERATOR_VERSION) == blob
    manifest = json.loads((data_root() / "manifest.json").read_text())
    assert manifest[SPLIT] == {"episodes": 100, "sha256": hashlib.sha256(blob).hexdigest()}

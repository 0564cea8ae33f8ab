"""`tsnav report`: run folders side by side, as they were measured."""

from __future__ import annotations

import json

import cv2
import pytest

from tsnav.evaluation.report import bar_chart, markdown, read_run
from tsnav.kernel.errors import UserError

STATS = {
    "episodes": 100,
    "errors": 1,
    "TL": 12.345,
    "NE": 4.5,
    "nDTW": 0.612,
    "OSR": 0.7,
    "SR": 0.615,
    "SPL": 0.5,
    "SDTW": 0.4,
    "calls_per_episode": 21.0,
    "input_tokens_per_episode": 0,
    "output_tokens_per_episode": 0,
}

RULES_RUN = {
    "split": "val_unseen",
    "dataset": "tsnav-r2r-1.0/val_unseen@x",
    "agent": "three-step",
    "stages": "forward,now,backward",
    "backends": {"forward": "rules", "now": "rules", "backward": "rules"},
}


def folder(tmp_path, name, run, stats):
    d = tmp_path / name
    d.mkdir()
    (d / "run.json").write_text(json.dumps(run))
    (d / "stats.json").write_text(json.dumps(stats))
    return d


def test_rows_name_the_describer_and_whether_it_is_privileged(tmp_path):
    semantic = folder(tmp_path, "semantic", {**RULES_RUN, "describer": "semantic"}, STATS)
    segmenter = folder(tmp_path, "segmenter", {**RULES_RUN, "describer": "segmenter"}, STATS)
    assert read_run(semantic).label == "forward,now,backward (rules, semantic: privileged)"
    assert read_run(segmenter).label == "forward,now,backward (rules, segmenter: pixels-only)"


def test_rows_label_stages_backends_and_flag_the_oracle(tmp_path):
    full = folder(
        tmp_path,
        "full",
        RULES_RUN,
        STATS,
    )
    oracle = folder(
        tmp_path,
        "oracle",
        {"split": "val_unseen", "dataset": "tsnav-r2r-1.0/val_unseen@x", "agent": "oracle", "oracle": True},
        {**STATS, "SR": 0.9},
    )
    text = markdown([read_run(full), read_run(oracle)])
    rows = text.splitlines()
    assert rows[2] == (
        "| forward,now,backward (rules) | val_unseen | 100 | 1 | 12.35 | 4.50 | 61.2 | 70.0 | 61.5 "
        "| 50.0 | 40.0 | 21.0 | 0 | 0.00 · 0.00 · 0.00 |"
    )
    assert "oracle baseline (oracle: reads ground truth)" in rows[3] and "| 90.0 |" in rows[3]
    assert "tsnav-r2r-1.0/val_unseen@x" in text
    bar_chart([read_run(full), read_run(oracle)], tmp_path / "chart.png")
    img = cv2.imread(str(tmp_path / "chart.png"))
    assert img is not None and img.shape[1] > 200


def test_an_unfinished_folder_is_refused(tmp_path):
    d = tmp_path / "half"
    d.mkdir()
    (d / "run.json").write_text("{}")
    with pytest.raises(UserError, match=r"stats\.json is missing"):
        read_run(d)


def test_the_model_table_names_backends_models_and_costs_like_the_papers_table_5(tmp_path):
    run = {
        **RULES_RUN,
        "dataset": "d",
        "backends": {"forward": "openai", "now": "openai", "backward": "rules"},
        "llm": {"forward": {"model": "gpt-4o"}, "now": {"model": "gpt-4o"}, "backward": {"model": None}},
    }
    usage = {
        "decisions_per_episode": 10.0,
        "model_calls_per_step": 1.25,
        "input_tokens_per_episode": 9000.0,
        "output_tokens_per_episode": 1000.0,
        "cost_usd_per_episode": 0.0325,
        "wall_s_per_step": 2.5,
    }
    paid = read_run(folder(tmp_path, "paid", run, {**STATS, **usage}))
    unpriced = read_run(folder(tmp_path, "unpriced", run, {**STATS, **usage, "cost_usd_per_episode": None}))
    rows = [line for line in markdown([paid, unpriced]).splitlines() if "openai gpt-4o + rules" in line]
    assert rows[0].endswith("| openai gpt-4o + rules | 61.5 | 50.0 | 1.25 | 10000 | 0.0325 | 2.50 |")
    assert rows[1].endswith("| 1.25 | 10000 | - | 2.50 |")  # no price: unknown, not zero

"""`tsnav report`: run folders side by side, as they were measured."""

from __future__ import annotations

import json
import math
import subprocess
import sys

import cv2
import numpy as np
import pytest

from tsnav.dataset.episodes import dataset_id
from tsnav.evaluation.report import (
    RUN_COLOURS,
    _ticks,
    _usage_entry,
    bar_chart,
    markdown,
    read_episodes,
    read_run,
    sr_by_length,
    usage_per_episode,
    write_plots,
)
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


# ------------------------------------------------------------------------------------------- --plots
# real val_unseen episodes and their geodesic lengths: 0000 6.345 m, 0001 12.988, 0002 11.41, 0003 7.784
def record(episode, sr=1.0, calls=10, tokens=(0, 0), status="ok"):
    rec = {"episode_id": episode, "status": status, "calls": calls, "model_calls": calls if tokens[0] else 0}
    if status == "ok":
        rec.update(metrics={"SR": sr}, input_tokens=tokens[0], output_tokens=tokens[1])
    return rec


def run_folder(tmp_path, name, run, records, tail=""):
    """A run folder as tsnav eval leaves it: run.json, stats.json and episodes.jsonl (`tail`: a cut line)."""
    d = folder(tmp_path, name, run, STATS)
    (d / "episodes.jsonl").write_text("".join(json.dumps(r) + "\n" for r in records) + tail)
    return d


def test_episodes_are_read_newest_line_winning_and_a_cut_line_is_counted_not_fatal(tmp_path):
    d = run_folder(
        tmp_path,
        "r",
        RULES_RUN,
        [record("a", status="error"), record("a", sr=1.0), record("b", sr=0.0)],
        tail='{"episode_id": "c", "sta',
    )
    (d / "episodes.jsonl").write_text((d / "episodes.jsonl").read_text().replace("\n", "\n\nnot json\n", 1))
    e = read_episodes(read_run(d))
    assert sorted(e.records) == ["a", "b"] and e.records["a"]["status"] == "ok"
    assert (e.unreadable, e.errors, [r["episode_id"] for r in e.ok]) == (2, 0, ["a", "b"])
    (tmp_path / "none").mkdir()
    assert read_episodes(read_run(folder(tmp_path / "none", "x", RULES_RUN, STATS))).missing


def test_sr_by_length_counts_each_bin_and_leaves_errors_and_unknown_episodes_out(tmp_path):
    full = run_folder(
        tmp_path,
        "full",
        RULES_RUN,
        [record("a", 1.0), record("b", 0.0), record("c", 1.0), record("d", status="error"), record("z", 1.0)],
    )
    now = run_folder(tmp_path, "now", {**RULES_RUN, "stages": "now"}, [record("a", 0.0), record("c", 0.0)])
    runs = [read_episodes(read_run(full)), read_episodes(read_run(now))]
    lengths = {"val_unseen": {"a": 3.0, "b": 7.5, "c": 9.99, "d": 4.0}}  # z: not in the split
    rows = sr_by_length(runs, (0.0, 5.0, 10.0, math.inf), lengths)
    assert rows[0].name == "forward,now,backward (rules)" and rows[1].name == "now (rules)"
    assert (rows[0].counts, rows[0].sr, rows[0].errors, rows[0].unbinned) == (
        (1, 2, 0),
        (1.0, 0.5, None),
        1,
        1,
    )
    assert (rows[1].counts, rows[1].sr, rows[1].errors, rows[1].unbinned) == (
        (1, 1, 0),
        (0.0, 0.0, None),
        0,
        0,
    )
    with pytest.raises(ValueError, match="rise"):
        sr_by_length(runs, (5.0, 5.0), lengths)


def test_usage_is_sorted_per_episode_and_a_rules_run_says_it_has_no_tokens(tmp_path):
    paid_run = {**RULES_RUN, "backends": {"forward": "openai", "now": "openai", "backward": "openai"}}
    paid = run_folder(
        tmp_path,
        "paid",
        paid_run,
        [record("a", calls=9, tokens=(900, 90)), record("b", calls=3, tokens=(300, 30))],
    )
    rules = run_folder(
        tmp_path,
        "rules",
        RULES_RUN,
        [record("a", calls=20), record("b", calls=12), record("c", status="error")],
    )
    rows = usage_per_episode([read_episodes(read_run(paid)), read_episodes(read_run(rules))])
    assert (rows[0].calls, rows[0].model_calls, rows[0].tokens, rows[0].no_model) == (
        (3, 9),
        (3, 9),
        (330, 990),
        None,
    )
    assert (rows[1].calls, rows[1].tokens, rows[1].no_model) == ((12, 20), (0, 0), "rules backend")
    assert _usage_entry(rows[0]).endswith("6.0 calls/ep (6.0 to a model), 660 tokens/ep")
    assert _usage_entry(rows[1]).endswith(
        "16.0 calls/ep (0.0 to a model), 0 tokens (rules backend: no model called)"
    )


def test_ticks_are_round_and_cover_the_largest_value():
    assert _ticks(0) == [0.0, 0.2, 0.4, 0.6000000000000001, 0.8, 1.0]
    assert _ticks(47) == [0, 10, 20, 30, 40, 50]
    assert _ticks(26_000) == [0, 10_000, 20_000, 30_000]


def png(path):
    """The PNG at `path` decoded, after checking it is a chart and not a blank page."""
    img = cv2.imread(str(path))
    assert img is not None, f"{path} is not a PNG OpenCV reads"
    assert (img < 250).any(axis=2).mean() > 0.01, f"{path} is (nearly) blank"
    return img


def drawn(img, colour):
    return int((np.abs(img.astype(int) - colour).sum(axis=2) < 30).sum())


def test_plots_writes_three_charts_and_says_what_it_skipped(tmp_path):
    vu = {**RULES_RUN, "dataset": dataset_id("val_unseen"), "describer": "segmenter"}
    full = run_folder(
        tmp_path,
        "full",
        vu,
        [
            record("val_unseen_0000"),
            record("val_unseen_0001", 0.0),
            record("val_unseen_0002", status="error"),
            record("val_unseen_9999"),
        ],  # not in the split
        tail='{"episode_id": "val_unseen_0003", "stat',  # cut by a crash
    )
    openai = {**vu, "stages": "now", "backends": {"now": "openai"}, "dataset": "tsnav-r2r-1.0/val_unseen@old"}
    now = run_folder(
        tmp_path,
        "now",
        openai,
        [record("val_unseen_0003", tokens=(500, 20)), record("val_unseen_0000", 0.0, tokens=(900, 40))],
    )
    table_only = folder(tmp_path, "table-only", vu, STATS)  # as docs/results keeps a run: no episodes.jsonl
    runs = [read_run(d) for d in (full, now, table_only)]
    plots = write_plots(runs, tmp_path / "plots" / "deep")
    assert [p.name for p in plots.written] == ["metrics.png", "sr_by_length.png", "calls_tokens.png"]
    assert plots.notes == [
        f"{full}: 1 line of episodes.jsonl unreadable (cut?), skipped",
        f"{full}: 1 episode with no length in split val_unseen, not binned",
        f"{table_only}: no episodes.jsonl, not in the per-episode plots",
        f"{now}: measured on tsnav-r2r-1.0/val_unseen@old, the split file is now {dataset_id('val_unseen')}",
    ]
    assert png(plots.written[0]).shape == (435, 140 * 3 + 120, 3)
    lengths = png(plots.written[1])
    assert lengths.shape == (394 + 34 * 2, 770, 3)  # the two runs with episodes.jsonl
    assert drawn(lengths, RUN_COLOURS[0]) > 50 and drawn(lengths, RUN_COLOURS[1]) > 50
    usage = png(plots.written[2])
    assert usage.shape == (390 + 17 * 2, 960, 3)
    assert drawn(usage[:, 480:], RUN_COLOURS[1]) > 50  # the openai run's tokens, in the right panel
    assert drawn(usage[:330, 480:], RUN_COLOURS[0]) == 0  # the rules run's zero tokens are not a line


def test_a_run_folder_without_episodes_still_gets_its_metrics_chart_and_nothing_at_all_is_an_error(tmp_path):
    table_only = read_run(folder(tmp_path, "table-only", RULES_RUN, STATS))
    plots = write_plots([table_only], tmp_path / "p")
    assert [p.name for p in plots.written] == ["metrics.png"]
    assert plots.notes[0].endswith("table-only: no episodes.jsonl, not in the per-episode plots")
    assert "sr_by_length.png not drawn" in plots.notes[1] and "calls_tokens.png not drawn" in plots.notes[2]
    empty = read_run(folder(tmp_path, "empty", RULES_RUN, {"episodes": 0, "errors": 2}))
    with pytest.raises(UserError, match=r"nothing to plot: .*metrics\.png not drawn"):
        write_plots([empty], tmp_path / "q")


def test_tsnav_report_plots_says_where_the_plots_went(tmp_path):
    vu = {**RULES_RUN, "dataset": dataset_id("val_unseen")}
    d = run_folder(tmp_path, "full", vu, [record("val_unseen_0000"), record("val_unseen_0001", 0.0)])
    out = subprocess.run(
        [sys.executable, "-m", "tsnav", "report", str(d), "--plots", str(tmp_path / "plots")],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert out.returncode == 0, out.stderr
    for name in ("metrics.png", "sr_by_length.png", "calls_tokens.png"):
        assert f"plot: {tmp_path / 'plots' / name}" in out.stdout.replace("\n", "")
        png(tmp_path / "plots" / name)

"""scripts/human_dev_compare.py: the id files for `tsnav eval --ids-from`, and the paired table that
merges the speaker runs over exactly human_dev's source episodes."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

from tsnav.dataset.episodes import load_split

SCRIPT = Path(__file__).resolve().parents[2] / "scripts" / "human_dev_compare.py"
BACKENDS = {"forward": "rules", "now": "rules", "backward": "rules"}


def run_script(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, str(SCRIPT), *args], capture_output=True, text=True, timeout=120)


def fake_run(folder: Path, split: str, outcomes: dict[str, bool]) -> Path:
    """A finished run folder as `tsnav eval` writes it, with SR 1/0 per episode as given."""
    folder.mkdir(parents=True)
    recs = []
    for i, ok in outcomes.items():
        m = {"TL": 10.0, "NE": 1.0 if ok else 6.0, "nDTW": 0.5, "OSR": float(ok), "SR": float(ok)}
        m |= {"SPL": 0.5 * ok, "SDTW": 0.4 * ok}
        recs.append({"episode_id": i, "status": "ok", "metrics": m, "decisions": 10})
    (folder / "episodes.jsonl").write_text("".join(json.dumps(r) + "\n" for r in recs))
    sr = sum(outcomes.values()) / len(outcomes)
    stats = {"episodes": len(recs), "errors": 0, "TL": 10.0, "NE": 3.0, "nDTW": 0.5, "OSR": sr, "SR": sr}
    stats |= {"SPL": 0.5 * sr, "SDTW": 0.4 * sr}
    run = {"split": split, "stages": "forward,now,backward", "backends": BACKENDS, "dataset": f"x/{split}@0"}
    run["describer"] = "semantic"
    (folder / "run.json").write_text(json.dumps(run))
    (folder / "stats.json").write_text(json.dumps(stats))
    return folder


def test_ids_files_list_the_sources_per_split(tmp_path):
    out = run_script("ids", str(tmp_path))
    assert out.returncode == 0, out.stderr
    human = load_split("human_dev")
    for split in ("train", "val_seen"):
        lines = [x for x in (tmp_path / f"{split}.ids").read_text().splitlines() if not x.startswith("#")]
        assert lines == [e.source_episode for e in human if e.source_episode.startswith(split + "_")]


def test_table_merges_the_speaker_runs_and_pairs_outcomes(tmp_path):
    human = load_split("human_dev")
    # human succeeds on the first 30 episodes, the speaker on every even-numbered one
    h = fake_run(tmp_path / "h", "human_dev", {e.episode_id: k < 30 for k, e in enumerate(human)})
    speaker = {e.source_episode: k % 2 == 0 for k, e in enumerate(human)}
    s1 = fake_run(tmp_path / "s1", "val_seen", {i: v for i, v in speaker.items() if i.startswith("val_seen")})
    s2 = fake_run(tmp_path / "s2", "train", {i: v for i, v in speaker.items() if i.startswith("train")})
    out = run_script("table", str(h), str(s1), str(s2))
    assert out.returncode == 0, out.stderr
    rows = [
        line
        for line in out.stdout.splitlines()
        if line.startswith("| human_dev") or line.startswith("| speaker")
    ]
    assert len(rows) == 2
    assert rows[0].startswith("| human_dev (human-written; semantic: privileged) |")  # what it saw, named
    cells = [c.strip() for c in rows[1].split("|")]
    assert cells[2] == "val_seen + train (same paths)" and cells[3] == "60" and cells[9] == "50.0"  # SR
    assert [c.strip() for c in rows[0].split("|")][9] == "50.0"
    assert "success on both: 15; only human: 15; only speaker: 15" in out.stdout
    # a speaker run that misses half the sources is refused, not averaged
    out = run_script("table", str(h), str(s1))
    assert out.returncode == 2 and "cover 30 of human_dev's 60" in out.stderr


def test_a_file_given_for_a_run_folder_is_a_clear_error(tmp_path):
    human = load_split("human_dev")
    h = fake_run(tmp_path / "h", "human_dev", {e.episode_id: True for e in human})
    (tmp_path / "s.log").write_text("not a run")
    out = run_script("table", str(h), str(tmp_path / "s.log"))
    assert out.returncode == 2 and "s.log is not a folder" in out.stderr and "Traceback" not in out.stderr


def test_the_reworded_split_pairs_with_val_seen(tmp_path):
    reworded = load_split("reworded_dev")
    out = run_script("ids", str(tmp_path / "ids"), "--split", "reworded_dev")
    assert out.returncode == 0, out.stderr
    lines = [x for x in (tmp_path / "ids" / "val_seen.ids").read_text().splitlines() if not x.startswith("#")]
    assert lines == [e.source_episode for e in reworded]
    h = fake_run(tmp_path / "h", "reworded_dev", {e.episode_id: True for e in reworded})
    s = fake_run(tmp_path / "s", "val_seen", {e.source_episode: False for e in reworded})
    out = run_script("table", str(h), str(s), "--split", "reworded_dev")
    assert out.returncode == 0, out.stderr
    assert "| reworded_dev (reworded by hand; semantic: privileged) |" in out.stdout
    assert "only human: 100; only speaker: 0" in out.stdout
    # the human_dev default refuses a reworded run, and an unknown split is named
    assert run_script("table", str(h), str(s)).returncode == 2
    out = run_script("ids", str(tmp_path), "--split", "val_seen")
    assert out.returncode == 2 and "not a human split" in out.stderr

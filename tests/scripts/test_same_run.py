"""scripts/same_run.py: two runs of the same code agree, timing aside; any other change is named."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import pytest

from tsnav.dataset.episodes import load_split
from tsnav.evaluation.evaluate import RunFolder, evaluate
from tsnav.navigator.config import NavConfig
from tsnav.ops.inprocess import InProcessServices

SCRIPT = Path(__file__).resolve().parents[2] / "scripts" / "same_run.py"


@pytest.fixture(scope="module")
def same_run():
    spec = importlib.util.spec_from_file_location("same_run", SCRIPT)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.fixture(scope="module")
def two_runs(tmp_path_factory) -> tuple[Path, Path]:
    """The same two episodes evaluated twice, the second time on two workers at once."""
    episodes = load_split("val_unseen")[:2]
    run = {"split": "val_unseen", "episodes": [e.episode_id for e in episodes]}
    folders = []
    services = InProcessServices(workers=2)
    try:
        for parallel in (1, 2):
            out = tmp_path_factory.mktemp(f"run{parallel}")
            evaluate(
                services, episodes, RunFolder(out, run, False), NavConfig(max_steps=6), parallel=parallel
            )
            folders.append(out)
    finally:
        services.close()
    return folders[0], folders[1]


def _edit(folder: Path, edit) -> None:
    path = folder / "episodes.jsonl"
    records = [json.loads(line) for line in path.read_text().splitlines()]
    edit(records)
    path.write_text("".join(json.dumps(r) + "\n" for r in records))


def test_two_runs_of_the_same_code_are_the_same(same_run, two_runs, capsys):
    first, second = two_runs
    assert same_run.main([str(first), str(second)]) == 0
    assert "the same: 2 episodes, 0 differences" in capsys.readouterr().err


def test_a_changed_metric_a_missing_episode_and_a_changed_event_are_each_named(
    same_run, two_runs, tmp_path, capsys
):
    import shutil

    first = two_runs[0]
    changed = tmp_path / "changed"
    shutil.copytree(first, changed)
    ids = sorted(same_run.records(first / "episodes.jsonl"))

    def edit(records):
        records[:] = [r for r in records if r["episode_id"] != ids[1]]
        records[0]["metrics"]["SPL"] += 0.01
        records[0]["wall_s"] += 5.0  # timing: not a difference

    _edit(changed, edit)
    log = changed / "logs" / f"{ids[0]}.jsonl"
    events = [json.loads(line) for line in log.read_text().splitlines()]
    decision = next(k for k, e in enumerate(events) if e["type"] == "decision")
    events[decision]["choice"] += 1
    log.write_text("".join(json.dumps(e) + "\n" for e in events))

    assert same_run.main([str(first), str(changed)]) == 1
    out = capsys.readouterr().out.splitlines()
    assert f"{ids[1]}: recorded only in {first}" in out
    assert any(line.startswith(f"{ids[0]}.metrics.SPL: ") for line in out)
    assert any(line.startswith(f"{ids[0]} log[{decision}].choice: ") for line in out)
    assert not any("wall_s" in line for line in out) and len(out) == 3


def test_a_folder_that_is_not_a_run_is_refused(same_run, two_runs, tmp_path, capsys):
    with pytest.raises(SystemExit) as stop:
        same_run.main([str(two_runs[0]), str(tmp_path)])
    assert stop.value.code == 2 and "has no episodes.jsonl" in capsys.readouterr().err


def test_event_types_an_older_run_did_not_publish_can_be_left_out(same_run, two_runs, tmp_path, capsys):
    import shutil

    first = two_runs[0]
    older = tmp_path / "older"  # as the code before the `start` and `candidates` events wrote it
    shutil.copytree(first, older)
    for log in (older / "logs").glob("*.jsonl"):
        kept = [
            line
            for line in log.read_text().splitlines()
            if json.loads(line)["type"] not in ("start", "candidates")
        ]
        log.write_text("".join(line + "\n" for line in kept))
    assert same_run.main([str(first), str(older)]) == 1
    capsys.readouterr()
    ignore = ["--ignore-event", "start", "--ignore-event", "candidates"]
    assert same_run.main([str(first), str(older), *ignore]) == 0
    assert "the same: 2 episodes, 0 differences" in capsys.readouterr().err

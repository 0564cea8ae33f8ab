"""scripts/rxr_dev_set.py: the shipped long-instruction episodes kept as they are, new ones from other houses."""

from __future__ import annotations

import importlib.util
from pathlib import Path

from tsnav.dataset.episodes import load_split

SCRIPT = Path(__file__).resolve().parents[2] / "scripts" / "rxr_dev_set.py"


def test_the_dev_set_keeps_the_shipped_episodes_and_adds_train_houses_only(tmp_path, monkeypatch) -> None:
    spec = importlib.util.spec_from_file_location("rxr_dev_set", SCRIPT)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    monkeypatch.setattr(module, "EXTRA_HOUSES", (1020,))  # one house keeps the test short
    module.main(tmp_path)
    shipped = load_split("rxr_val_seen")
    built = load_split("rxr_val_seen", root=tmp_path)
    assert built[: len(shipped)] == shipped
    extra = built[len(shipped) :]
    assert extra and {e.scene for e in extra} == {1020}
    assert [e.episode_id for e in extra] == [
        f"rxr_val_seen_{len(shipped) + i:04d}" for i in range(len(extra))
    ]
    assert {e.style for e in extra} == {"rxr"}
    assert load_split("val_unseen", root=tmp_path) == load_split("val_unseen")  # the rest copied as shipped

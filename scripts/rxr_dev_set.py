"""A larger long-instruction development set, in a data folder of its own: `rxr_val_seen`'s 60 episodes
plus 60 more from the other 20 train houses (1020–1039), so a rule for long instructions is judged on
houses no earlier round tuned on.

    python scripts/rxr_dev_set.py runs/rxr-dev-data
    TSNAV_DATA=runs/rxr-dev-data tsnav eval --split rxr_val_seen --out runs/rxr-dev

The folder holds a copy of every shipped split, with `rxr_val_seen` replaced by the 120 episodes
(`rxr_val_seen_0060`… are the new ones; the first 60 are the shipped ones, unchanged). Every episode
comes from a train house and the speaker's seen phrasing families, like `rxr_val_seen`'s; nothing of
`rxr_val_unseen` or `test` is used. Rebuilding gives the same file.
"""

from __future__ import annotations

import shutil
from dataclasses import replace
from pathlib import Path

import typer

from tsnav.dataset.build import SPLIT_SPECS, house_episodes
from tsnav.dataset.episodes import data_root, encode_split, load_split
from tsnav.world.generator import GENERATOR_VERSION

EXTRA_HOUSES = tuple(range(1020, 1040))  # the train houses rxr_val_seen does not use
EXTRA_CODE = 6  # a random stream of its own (the shipped splits use 1–5)


def main(out: Path = typer.Argument(..., help="The data folder to write (TSNAV_DATA for the runs).")) -> None:
    """Write the shipped splits and the 120-episode `rxr_val_seen` into OUT."""
    out.mkdir(parents=True, exist_ok=True)
    for split_file in data_root().glob("*.json.gz"):
        shutil.copyfile(split_file, out / split_file.name)
    shipped = load_split("rxr_val_seen")
    spec = replace(SPLIT_SPECS["rxr_val_seen"], houses=EXTRA_HOUSES, code=EXTRA_CODE)
    extra = [e for seed in spec.houses for e in house_episodes(seed, "rxr_val_seen", spec, spec.per_house)]
    episodes = shipped + [
        replace(e, episode_id=f"rxr_val_seen_{len(shipped) + i:04d}") for i, e in enumerate(extra)
    ]
    (out / "rxr_val_seen.json.gz").write_bytes(encode_split("rxr_val_seen", episodes, GENERATOR_VERSION))
    typer.echo(f"{len(episodes)} episodes ({len(extra)} new) in {out / 'rxr_val_seen.json.gz'}")


if __name__ == "__main__":
    typer.run(main)

"""A human split against the speaker on the same paths: the id files to evaluate, and the paired table.

    python scripts/human_dev_compare.py ids runs/human_dev            # writes train.ids, val_seen.ids
    tsnav eval --split human_dev --out runs/human_dev/human
    tsnav eval --split val_seen --ids-from runs/human_dev/val_seen.ids --out runs/human_dev/speaker-val_seen
    tsnav eval --split train --ids-from runs/human_dev/train.ids --out runs/human_dev/speaker-train
    python scripts/human_dev_compare.py table runs/human_dev/human runs/human_dev/speaker-*

`table` merges the speaker runs into one row over the same source episodes (the aggregate is computed
by tsnav's own `summarise`, as `tsnav eval` computes stats.json), refuses runs that do not cover
exactly the human split's sources, and lists the episodes each instruction set alone gets right.
`--split reworded_dev` does the same for the reworded split (its sources are all of val_seen).
"""

from __future__ import annotations

import json
from pathlib import Path

import typer

from tsnav.dataset.episodes import HUMAN_SPLITS, dataset_id, load_split
from tsnav.dataset.human import source_ids
from tsnav.evaluation.evaluate import summarise
from tsnav.evaluation.report import Run, markdown, read_run
from tsnav.kernel.errors import UserError

app = typer.Typer(add_completion=False, no_args_is_help=True)
KIND = {"human_dev": "human-written", "reworded_dev": "reworded by hand"}
SPLIT = typer.Option("human_dev", "--split", help=f"The human split: {', '.join(HUMAN_SPLITS)}.")


def _human_split(split: str) -> str:
    if split not in HUMAN_SPLITS:
        raise UserError(f"{split!r} is not a human split ({', '.join(HUMAN_SPLITS)})")
    return split


def _records(folder: Path) -> dict[str, dict]:
    """The newest record of each episode of a finished run (as RunFolder reads episodes.jsonl)."""
    out = {}
    for line in (folder / "episodes.jsonl").read_text().splitlines():
        if line.strip():
            rec = json.loads(line)
            out[rec["episode_id"]] = rec
    return out


def _row_name(name: str, kind: str, run: Run) -> str:
    """The row's name with what its describer saw: a privileged input is named in every result."""
    return f"{name} ({kind}{f'; {run.sees}' if run.sees else ''})"


@app.command()
def ids(
    out: Path = typer.Argument(..., help="Folder for one <split>.ids file per source split."),
    split: str = SPLIT,
) -> None:
    """Write the source episode ids of a human split, one file per source split, for `tsnav eval --ids-from`."""
    try:
        human = _human_split(split)
    except UserError as exc:
        typer.echo(f"error: {exc}", err=True)
        raise typer.Exit(2) from exc
    out.mkdir(parents=True, exist_ok=True)
    for source, names in source_ids(load_split(human)).items():
        path = out / f"{source}.ids"
        path.write_text(f"# source episodes of {dataset_id(human)}\n" + "\n".join(names) + "\n")
        typer.echo(f"{path}: {len(names)} episodes of {source}")


@app.command()
def table(
    human: Path = typer.Argument(..., help="The `tsnav eval --split <human split>` run folder."),
    speaker: list[Path] = typer.Argument(..., help="The speaker runs over the source episodes."),
    split: str = SPLIT,
) -> None:
    """Print a human split and the speaker on the same paths as one markdown table, and the paired outcome."""
    try:
        name = _human_split(split)
        h = read_run(human)
        if h.run.get("split") != name:
            raise UserError(f"{human} is a run on {h.run.get('split')}, not {name}")
        eps = load_split(name)
        source_of = {e.episode_id: e.source_episode for e in eps}
        spk_runs = [read_run(p) for p in speaker]
        spk: dict[str, dict] = {}
        for r in spk_runs:
            spk.update(_records(r.folder))
        wanted = set(source_of.values())
        if set(spk) != wanted:
            raise UserError(
                f"the speaker runs cover {len(set(spk) & wanted)} of {name}'s {len(wanted)} source "
                f"episodes and {len(set(spk) - wanted)} others"
            )
        hum = _records(human)
        if set(hum) != set(source_of):
            raise UserError(f"{human} did not run all {len(source_of)} {name} episodes")
        if len({(r.run.get("stages"), json.dumps(r.run.get("backends"))) for r in [h, *spk_runs]}) != 1:
            raise UserError("the runs differ in stages or backends")
        merged = Run(
            Path("speaker"),
            {**spk_runs[0].run, "split": " + ".join(r.run["split"] for r in spk_runs) + " (same paths)"},
            summarise([spk[source_of[i]] for i in sorted(source_of)]),
        )
        lines = markdown([h, merged]).split("\n\n")[0].splitlines()
        lines[2] = lines[2].replace("| " + h.label, f"| {_row_name(name, KIND[name], h)}", 1)
        lines[3] = lines[3].replace("| " + merged.label, f"| {_row_name('speaker', 'template', merged)}", 1)
        typer.echo("\n".join(lines))
        typer.echo("")
        won = {i: bool(hum[i].get("metrics", {}).get("SR")) for i in source_of}
        spk_won = {i: bool(spk[source_of[i]].get("metrics", {}).get("SR")) for i in source_of}
        both = sum(won[i] and spk_won[i] for i in source_of)
        only_h = sorted(i for i in source_of if won[i] and not spk_won[i])
        only_s = sorted(i for i in source_of if spk_won[i] and not won[i])
        typer.echo(f"success on both: {both}; only human: {len(only_h)}; only speaker: {len(only_s)}")
        typer.echo("only human: " + ", ".join(f"{i} ({source_of[i]})" for i in only_h))
        typer.echo("only speaker: " + ", ".join(f"{i} ({source_of[i]})" for i in only_s))
    except UserError as exc:
        typer.echo(f"error: {exc}", err=True)
        raise typer.Exit(2) from exc


if __name__ == "__main__":
    app()

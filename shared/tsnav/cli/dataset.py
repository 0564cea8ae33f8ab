"""`tsnav dataset …`: build and list the benchmark's episodes."""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import typer
from rich.console import Console
from rich.progress import Progress
from rich.table import Table

from tsnav.cli.formats import TableFormat
from tsnav.dataset.episodes import (
    GENERATED_SPLITS,
    HUMAN_SPLITS,
    SPLITS,
    data_root,
    dataset_id,
    encode_split,
    load_split,
    split_path,
)

app = typer.Typer(help="Build and inspect the benchmark splits.", no_args_is_help=True)
console = Console()


@app.command("build")
def build(
    split: list[str] = typer.Option(
        list(GENERATED_SPLITS),
        "--split",
        "-s",
        help=f"Split(s) to build; all generated ones by default ({', '.join(HUMAN_SPLITS)} only when named).",
    ),
    out: Path | None = typer.Option(
        None, "--out", "-o", help="Folder for the split files (default: the package's)."
    ),
    check: bool = typer.Option(
        False, "--check", help="Rebuild and compare with the existing files; write nothing."
    ),
) -> None:
    """Generate the splits deterministically from their house seeds.

    The human-written splits (human_dev) are not generated: they are skipped unless named, and a named
    one is assembled from its annotation file over the source splits in the same folder.

    Example: [bold]tsnav dataset build --split val_unseen --check[/]
    """
    from tsnav.dataset.build import build_split
    from tsnav.dataset.human import build_human_split
    from tsnav.kernel.errors import UserError
    from tsnav.world.generator import GENERATOR_VERSION

    unknown = [s for s in split if s not in SPLITS]
    if unknown:
        raise UserError(f"unknown split {unknown[0]!r}; the splits are {', '.join(SPLITS)}")
    root = out or data_root()
    root.mkdir(parents=True, exist_ok=True)
    manifest_path = root / "manifest.json"
    manifest = json.loads(manifest_path.read_text()) if manifest_path.exists() else {}
    mismatched = []
    with Progress(console=console) as progress:
        for name in (s for s in HUMAN_SPLITS if s not in split):
            progress.console.print(
                f"{name}: written by hand, not generated; skipped (name it to assemble it)"
            )
        for name in split:
            task = progress.add_task(name, total=1)
            if name in HUMAN_SPLITS:
                episodes = build_human_split(name, root)
                progress.update(task, completed=1)
            else:
                episodes = build_split(
                    name, lambda done, total, t=task: progress.update(t, completed=done, total=total)
                )
            blob = encode_split(name, episodes, GENERATOR_VERSION)
            path = split_path(name, root)
            if check:
                same = path.exists() and path.read_bytes() == blob
                if not same:
                    mismatched.append(name)
                progress.console.print(
                    f"{name}: {len(episodes)} episodes, {'identical' if same else 'DIFFERENT'}"
                )
                continue
            path.write_bytes(blob)
            manifest[name] = {"episodes": len(episodes), "sha256": hashlib.sha256(blob).hexdigest()}
            progress.console.print(f"{name}: {len(episodes)} episodes -> {path}")
    if check:
        if mismatched:
            raise UserError(f"rebuilt splits differ from the files in {root}: {', '.join(mismatched)}")
        return
    manifest_path.write_text(json.dumps(manifest, indent=2, sort_keys=True) + "\n")


@app.command("show")
def show(
    split: str = typer.Argument(..., help=f"One of: {', '.join(SPLITS)}."),
    fmt: TableFormat = typer.Option(
        TableFormat.table, "--format", "-f", help="table for people, json for tools."
    ),
    limit: int = typer.Option(0, help="Show at most this many episodes (0: all)."),
) -> None:
    """List a split's episodes.

    Example: [bold]tsnav dataset show val_unseen --limit 5[/]
    """
    episodes = load_split(split)
    shown = episodes[:limit] if limit else episodes
    if fmt is TableFormat.json:
        for e in shown:
            print(json.dumps(e.to_dict()))
        return
    table = Table(title=f"{dataset_id(split)}: {len(episodes)} episodes")
    sourced = any(e.source_episode for e in episodes)
    for col in ("id", *(["source"] if sourced else []), "house", "geodesic", "instruction"):
        table.add_column(col, overflow="fold")
    for e in shown:
        source = [e.source_episode or "-"] if sourced else []
        table.add_row(e.episode_id, *source, str(e.scene), f"{e.geodesic_distance:.1f} m", e.instruction)
    console.print(table)
    d = [e.geodesic_distance for e in episodes]
    console.print(f"geodesic distance: mean {sum(d) / len(d):.2f} m, min {min(d):.1f}, max {max(d):.1f}")

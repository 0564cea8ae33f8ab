"""`tsnav train …`: reproduce shipped model weights from scratch."""

from __future__ import annotations

from pathlib import Path

import typer
from rich.console import Console

app = typer.Typer(
    help="Train the models tsnav ships (their weights live in the repository).", no_args_is_help=True
)
console = Console()


@app.command("waypoints")
def waypoints(
    out_dir: Path | None = typer.Option(
        None, "--out-dir", help="Where to write the weights (default: the package's)."
    ),
    epochs: int | None = typer.Option(None, help="Training epochs (default: the shipped recipe's)."),
    per_house: int | None = typer.Option(None, help="Panoramas per train house (default: the recipe's)."),
    threads: int = typer.Option(2, min=1, help="CPU threads."),
    rgb: bool = typer.Option(False, "--rgb", help="Add the RGB encoder to the depth one."),
) -> None:
    """Render panoramas in the train houses and train the CWP-style waypoint predictor.

    With the defaults this reproduces services/perception/waypoints/weights/ (its card.json records
    the recipe, the dataset and the time it took).

    Example: [bold]tsnav train waypoints --out-dir runs/cwp[/]
    """
    from tsnav.training.waypoints.train import train_waypoints

    with console.status("training") as status:
        card = train_waypoints(
            out_dir,
            epochs,
            per_house,
            threads,
            progress=lambda stage, done, total: status.update(f"{stage} {done}/{total}"),
            use_rgb=rgb,
            command="tsnav train waypoints",
        )
    console.print({k: v for k, v in card.items() if not isinstance(v, dict | list)})


@app.command("tagger")
def tagger(
    out_dir: Path | None = typer.Option(
        None, "--out-dir", help="Where to write the weights (default: the package's)."
    ),
    epochs: int | None = typer.Option(None, help="Training epochs (default: the shipped recipe's)."),
    per_house: int | None = typer.Option(None, help="Panoramas per train house (default: the recipe's)."),
    threads: int = typer.Option(1, min=1, help="CPU threads."),
) -> None:
    """Render candidate views in the train houses and train the tagger describer's model.

    With the defaults this reproduces services/perception/tagger_weights/ (card.json records the
    recipe, the vocabulary and the figures).

    Example: [bold]tsnav train tagger --out-dir runs/tagger[/]
    """
    from tsnav.training.tagger import train_tagger

    with console.status("training") as status:
        card = train_tagger(out_dir, epochs, per_house, threads, progress=lambda msg: status.update(str(msg)))
    console.print({k: v for k, v in card.items() if not isinstance(v, dict | list)})


@app.command("segmenter")
def segmenter(
    out_dir: Path | None = typer.Option(
        None, "--out-dir", help="Where to write the weights (default: the package's)."
    ),
    epochs: int | None = typer.Option(None, help="Training epochs (default: the shipped recipe's)."),
    per_house: int | None = typer.Option(None, help="Panoramas per train house (default: the recipe's)."),
    threads: int = typer.Option(1, min=1, help="CPU threads."),
    init: Path | None = typer.Option(
        None, "--init", help="Go on fitting these weights (segmenter.pt) instead of starting afresh."
    ),
    lr: float | None = typer.Option(None, "--lr", help="Peak learning rate (default: the recipe's, 3e-3)."),
    extra_houses: str | None = typer.Option(
        None,
        "--extra-houses",
        help="Generated houses fitted on besides the train houses, a seed range (default 5000-5239); "
        "none may be an evaluation house.",
    ),
) -> None:
    """Render RGB-D panoramas with their segmentation in the train houses and train the segmenter
    describer's per-pixel model (classes, room type, same room, colour).

    With --init the fit goes on from earlier weights, on the same data. The shipped weights in
    services/perception/segmenter_weights/ were made in two steps: the defaults with --threads 2, then
    --init those weights --epochs 3 --lr 1e-3 (card.json records both, the data, the time each took and
    per-class IoU on held-out train houses and val_seen houses).

    Example: [bold]tsnav train segmenter --out-dir runs/segmenter[/]
    """
    from tsnav.training.segmenter import (
        EXTRA_HOUSES,
        check_extra_houses,
        parse_houses,
        train_segmenter,
    )

    try:
        extra = parse_houses(extra_houses) if extra_houses else EXTRA_HOUSES
        check_extra_houses(extra)
    except ValueError as e:
        raise typer.BadParameter(str(e), param_hint="--extra-houses") from None
    with console.status("training") as status:
        card = train_segmenter(
            out_dir,
            epochs,
            per_house,
            threads,
            progress=lambda msg: status.update(str(msg)),
            init=init,
            lr=lr,
            extra_houses=extra,
        )
    console.print({k: v for k, v in card.items() if not isinstance(v, dict | list)})


@app.command("groups")
def groups(
    out_dir: Path | None = typer.Option(
        None,
        "--out-dir",
        help="Where to write groups.pt and its card (default: beside the segmenter weights).",
    ),
    weights: Path | None = typer.Option(
        None, "--weights", help="The segmenter weights whose groups it reads (default: the package's)."
    ),
    houses: str = typer.Option(
        "5240-5479", "--houses", help="Generated houses to fit on, a seed range; none may be a split's house."
    ),
    per_house: int = typer.Option(10, min=1, help="Panoramas per house."),
    epochs: int = typer.Option(30, min=1, help="Training epochs."),
    threads: int = typer.Option(1, min=1, help="CPU threads."),
) -> None:
    """Fit the segmenter's group reader: a small network that names each object group the segmenter
    finds again, from the group as a whole (class probabilities, size, height, width, colour, room), or
    drops it as wall or nothing.

    Renders panoramas in generated houses the segmenter was not fitted on, labels each group with the
    class most of its pixels show in the sim's segmentation, fits, and reports group accuracy on the
    held-out train houses 1036-1039 (in groups_card.json). The segmenter reads the reader from beside its
    weights; a reader fitted on other weights is refused.

    Example: [bold]tsnav train groups --threads 2[/]
    """
    from tsnav.training.group_reader import train_group_reader
    from tsnav.training.segmenter import check_extra_houses, parse_houses

    try:
        seeds = parse_houses(houses)
        check_extra_houses(seeds)
    except ValueError as e:
        raise typer.BadParameter(str(e), param_hint="--houses") from None
    with console.status("training") as status:
        card = train_group_reader(
            out_dir, weights, seeds, per_house, epochs, threads, progress=lambda msg: status.update(str(msg))
        )
    console.print({k: v for k, v in card.items() if not isinstance(v, dict | list)})
    console.print(card["heldout_train_houses"])

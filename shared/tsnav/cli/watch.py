"""`tsnav dashboard` and `tsnav view`: watch a system live in a browser, or look at a run afterwards.

Thin commands over the dashboard service (tsnav.services.dashboard) and tsnav.ops.viewer.
"""

from __future__ import annotations

import logging
import sys
from pathlib import Path

import typer
from rich.console import Console

console = Console()

CONFIG_HELP = "TOML configuration file (default: $TSNAV_CONFIG, else the built-in defaults)."
SET_HELP = "Override one key, section.key=value (repeatable), e.g. --set bus.namespace=lab."


def dashboard(
    port: int | None = typer.Option(
        None, "--port", help="TCP port of the page (dashboard.port; 0: any free one)."
    ),
    host: str | None = typer.Option(
        None, "--host", help="Address to serve on (dashboard.host, default 127.0.0.1: this host only)."
    ),
    connect: list[str] = typer.Option(
        [], "--connect", help="Router endpoint, e.g. tcp/10.0.0.2:7447 (repeatable; sets bus.connect)."
    ),
    config: Path | None = typer.Option(None, "--config", "-c", help=CONFIG_HELP),
    set_: list[str] = typer.Option([], "--set", help=SET_HELP),
) -> None:
    """Serve a live web page of the running system: the episode in progress (panorama and candidates,
    the map, the plan, the judge's verdicts), service health and an evaluation's running figures.

    It only listens to the bus (a monitor's rights): it drives nothing. Started before any system, it
    waits and says so. Runs until Ctrl-C.

    Example: [bold]tsnav dashboard --port 8765[/] then open http://127.0.0.1:8765/
    (or [bold]tsnav up --dashboard[/])
    """
    from tsnav.cli.tap import connect_flags
    from tsnav.kernel.config import load
    from tsnav.ops.secure import as_role
    from tsnav.services.dashboard.service import DashboardService

    flags = {"dashboard.port": port, "dashboard.host": host, **connect_flags(connect, set_)}
    cfg = as_role(load(str(config) if config else None, set_, flags=flags), "dashboard")
    logging.basicConfig(level=logging.INFO, stream=sys.stderr, format="%(asctime)s dashboard %(message)s")
    raise typer.Exit(DashboardService(cfg).run())


def view(
    folder: Path = typer.Argument(..., help="A run folder written by tsnav eval (or tsnav nav)."),
    out: Path | None = typer.Option(None, "--out", help="Where to write the page (default FOLDER/view)."),
    mp4: bool = typer.Option(
        False,
        "--mp4",
        help="Also write an MP4 per episode: panorama, map and the reasoner's text (needs --views).",
    ),
    episode: list[str] = typer.Option([], "--episode", help="Only this episode's MP4 (repeatable)."),
) -> None:
    """Write a run folder as a static web page: the results table, the episodes (filter by success,
    failure or error) and each one stepped decision by decision, as the dashboard shows it live.

    The page works offline from the folder alone, so a run can be zipped and shared. A damaged folder
    still renders and says what is missing.

    Example: [bold]tsnav eval --split val_seen --episodes 10 --views --out runs/vs10[/] then
    [bold]tsnav view runs/vs10[/] and open runs/vs10/view/index.html
    """
    from tsnav.ops.viewer import write_site, write_videos

    index = write_site(folder, out)
    console.print(f"page: {index}")
    if mp4 or episode:
        for path in write_videos(folder, out, episode or None):
            console.print(f"video: {path}")

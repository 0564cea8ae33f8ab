"""The `tsnav` command line: thin commands over the library, grouped as the operator's verbs."""

from __future__ import annotations

import signal
import sys

import typer
from rich.console import Console

from tsnav import __version__
from tsnav.cli import bench, dataset, nav, plan, scene, system, train, watch
from tsnav.cli import tap as tap_cli
from tsnav.kernel.errors import UserError

app = typer.Typer(
    name="tsnav",
    help="Three-Step Nav: a zero-shot vision-and-language navigator over MuJoCo houses.",
    no_args_is_help=True,
    pretty_exceptions_enable=False,
    rich_markup_mode="rich",
)
app.add_typer(scene.app, name="scene")
app.add_typer(dataset.app, name="dataset")
app.add_typer(bench.app, name="bench")
app.add_typer(train.app, name="train")
app.command("plan")(plan.plan)
app.command("nav")(nav.nav)
app.command("eval")(nav.evaluate)
app.command("report")(nav.report)
app.command("up")(system.up)
app.command("down")(system.down)
app.command("serve")(system.serve)
app.command("status")(system.status)
app.command("dashboard")(watch.dashboard)
app.command("view")(watch.view)
app.add_typer(system.config_app, name="config")
tap_cli.register(app)  # tsnav tap, tsnav replay

err = Console(stderr=True, soft_wrap=True)  # one line, whatever the terminal width


def _version(value: bool) -> None:
    if value:
        print(f"tsnav {__version__}")
        raise typer.Exit()


@app.callback()
def _root(
    version: bool = typer.Option(
        False, "--version", callback=_version, is_eager=True, help="Print the version."
    ),
) -> None:
    """Three-Step Nav: a zero-shot vision-and-language navigator over MuJoCo houses."""


def main() -> None:
    """Entry point: a user's mistake prints one line and exits 2, never a traceback. A SIGTERM (`kill`,
    a job scheduler) is handled as Ctrl-C is, so a system brought up for the run is taken down and the
    episodes running finish and are written, instead of leaving orphaned services behind."""
    signal.signal(signal.SIGTERM, signal.default_int_handler)
    try:
        app()
    except UserError as exc:
        err.print(f"[bold red]error:[/] {exc}")
        sys.exit(2)

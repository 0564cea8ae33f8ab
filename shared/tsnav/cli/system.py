"""`tsnav up / down / serve / status / config`: run the system, stop it, join it from another host, see it.

Thin commands over tsnav.ops.launcher (processes, state file, liveliness) and tsnav.kernel.serve (one service).
"""

from __future__ import annotations

import json
import time
from pathlib import Path

import typer
from rich.console import Console
from rich.table import Table

from tsnav.cli.formats import TableFormat
from tsnav.kernel.errors import UserError

console = Console()
err = Console(stderr=True)

CONFIG_HELP = "TOML configuration file (default: $TSNAV_CONFIG, else the built-in defaults)."
SET_HELP = "Override one key, section.key=value (repeatable), e.g. --set bus.namespace=lab."


def _config_path(config: Path | None) -> str | None:
    return str(config) if config else None


def up(
    only: list[str] | None = typer.Option(
        None,
        "--only",
        help="Start only these services (repeatable or comma-separated) besides the router; "
        "default: up.services. Leaves the others to be served elsewhere.",
    ),
    workers: int | None = typer.Option(None, "--workers", min=1, help="Sim worlds to run (sim.workers)."),
    config: Path | None = typer.Option(None, "--config", "-c", help=CONFIG_HELP),
    set_: list[str] = typer.Option([], "--set", help=SET_HELP),
    no_router: bool = typer.Option(
        False, "--no-router", help="Start no router; the services connect to bus.connect."
    ),
    secure: bool = typer.Option(
        False,
        "--secure",
        help="Lock the system down: a fresh CA, certificates and passwords (mode 0600, in the state "
        "folder), the router on tls/ with mutual TLS, user/password and access control by role; every "
        "service a client. status, tap, nav and eval on this host then log in by themselves.",
    ),
    llm: str | None = typer.Option(
        None,
        "--llm",
        help="'local': also start the llm service (llama.cpp serving llm.server.gguf, by default Gemma 3 "
        "270M) first, and point the others at it (llm.base_url, llm.model) unless those are set.",
    ),
    backend: str | None = typer.Option(
        None,
        "--backend",
        help="Reasoner for all three stages: rules or openai (default: the configuration's, and openai "
        "with --llm local).",
    ),
    dashboard: bool = typer.Option(
        False,
        "--dashboard",
        help="Also start the dashboard: a live web page of the system (dashboard.port, default 8765).",
    ),
) -> None:
    """Start the router and the services as processes, stream their logs, restart what dies.

    Runs until Ctrl-C, SIGTERM or [bold]tsnav down[/]; then stops every child and exits 0.

    Example: [bold]tsnav up --only sim --workers 2 --set bus.namespace=lab[/]
    or [bold]tsnav up --llm local[/] (then [bold]tsnav eval --split val_unseen --backend openai[/])
    or [bold]tsnav up --secure[/] or [bold]tsnav up --dashboard[/]
    """
    from tsnav.kernel.config import load
    from tsnav.kernel.errors import UserError
    from tsnav.ops.launcher import UpOptions, run_up

    backend = backend or ("openai" if llm is not None else None)
    if backend is not None:
        if backend not in ("rules", "openai"):
            raise UserError(f"unknown backend {backend!r} (rules, openai)")
        stages = ("planner.forward_backend", "planner.now_backend", "judge.backend")
        set_ = [*(f"{key}={backend}" for key in stages), *set_]  # a --set of one stage still wins
    cfg = load(_config_path(config), set_, flags={"sim.workers": workers})
    services = [s.strip() for item in only for s in item.split(",") if s.strip()] if only else []
    services = services or list(cfg.up.services)
    if dashboard and "dashboard" not in services:
        services.append("dashboard")
    opts = UpOptions(
        services=services,
        config=_config_path(config),
        overrides=list(set_),
        workers=workers,
        start_router=not no_router,
        llm=llm,
        secure=secure,
    )
    raise typer.Exit(run_up(cfg, opts, console=console))


def down(
    config: Path | None = typer.Option(None, "--config", "-c", help=CONFIG_HELP),
    set_: list[str] = typer.Option([], "--set", help=SET_HELP),
    timeout: float = typer.Option(20.0, "--timeout", min=0.1, help="Seconds to wait for `up` to stop."),
) -> None:
    """Stop the [bold]tsnav up[/] running on this host (for the configured namespace).

    Example: [bold]tsnav down --set bus.namespace=lab[/]
    """
    from tsnav.kernel.config import load
    from tsnav.ops.launcher import run_down

    cfg = load(_config_path(config), set_)
    result = run_down(cfg.bus.namespace, timeout)
    console.print(result.message, soft_wrap=True, highlight=False)
    raise typer.Exit(result.code)


def serve(
    service: str = typer.Argument(..., help="The service to run, e.g. sim."),
    connect: list[str] = typer.Option(
        [], "--connect", help="Router endpoint, e.g. tcp/10.0.0.2:7447 (repeatable; sets bus.connect)."
    ),
    config: Path | None = typer.Option(None, "--config", "-c", help=CONFIG_HELP),
    set_: list[str] = typer.Option([], "--set", help=SET_HELP),
    instance: str | None = typer.Option(
        None, "--instance", help="Instance name in its liveliness token (default host-pid)."
    ),
    workers: int | None = typer.Option(None, "--workers", min=1, help="Sim worlds to run (sim only)."),
) -> None:
    """Run one service in this process, joining a system whose router may be on another host.

    Example: [bold]tsnav serve sim --connect tcp/10.0.0.2:7447 --workers 2[/]
    """
    import zenoh

    from tsnav.kernel.serve import run_service

    flags = {"sim.workers": workers} if workers is not None else {}
    try:
        code = run_service(service, _config_path(config), set_, connect or None, instance, flags)
    except zenoh.ZError as exc:  # the router cannot be reached, a bad endpoint
        where = ", ".join(connect) if connect else "bus.connect"
        raise UserError(f"{service} cannot join the bus at {where}: {str(exc).split('  at ')[0]}") from exc
    raise typer.Exit(code)


def status(
    connect: list[str] = typer.Option(
        [], "--connect", help="Router endpoint to ask (repeatable; default: bus.connect)."
    ),
    namespace: str | None = typer.Option(
        None, "--namespace", "-n", help="Namespace to list (default: bus.namespace; '*' for all)."
    ),
    fmt: TableFormat = typer.Option(TableFormat.table, "--format", help="table, or json (one array)."),
    timeout: float = typer.Option(3.0, "--timeout", min=0.1, help="Seconds to wait for the answers."),
    config: Path | None = typer.Option(None, "--config", "-c", help=CONFIG_HELP),
    set_: list[str] = typer.Option([], "--set", help=SET_HELP),
) -> None:
    """List the live services (from their liveliness tokens): where they run and since when.

    Works from any host that reaches the router.

    Example: [bold]tsnav status --connect tcp/10.0.0.2:7447 --namespace '*'[/]
    """
    from tsnav.kernel.config import load
    from tsnav.ops.launcher import RouterUnreachable, format_age, live_services
    from tsnav.ops.secure import as_role

    cfg = as_role(load(_config_path(config), set_), "monitor")
    ns = namespace or cfg.bus.namespace
    try:
        found = live_services(cfg.bus, ns, connect or None, timeout)
    except RouterUnreachable as exc:
        if fmt is TableFormat.json:
            print("[]")
        (err if fmt is TableFormat.json else console).print(
            f"no services are alive in namespace {ns}: {exc}", soft_wrap=True, highlight=False
        )
        raise typer.Exit(1) from None
    now = time.time()
    if fmt is TableFormat.json:
        rows = [
            {
                "namespace": i.namespace,
                "service": i.service,
                "instance": i.instance,
                "host": i.host,
                "pid": i.pid,
                "version": i.version,
                "since": i.since,
                "age_s": round(now - i.since, 1),
            }
            for i in found
        ]
        print(json.dumps(rows))
        return
    if not found:
        console.print(f"no services are alive in namespace {ns}", highlight=False)
        return
    table = Table(title=f"tsnav status: namespace {ns}")
    columns = ["service", "instance", "host", "pid", "version", "up for"]
    if ns == "*" or "*" in ns:
        columns.insert(0, "namespace")
    for col in columns:
        table.add_column(col, justify="right" if col in ("pid", "up for") else "left")
    for i in found:
        row = [i.service, i.instance, i.host, str(i.pid), i.version, format_age(now - i.since)]
        if columns[0] == "namespace":
            row.insert(0, i.namespace)
        table.add_row(*row)
    console.print(table)


config_app = typer.Typer(help="Show the effective configuration.", no_args_is_help=True)


@config_app.command("show")
def config_show(
    config: Path | None = typer.Option(None, "--config", "-c", help=CONFIG_HELP),
    set_: list[str] = typer.Option([], "--set", help=SET_HELP),
    defaults: bool = typer.Option(
        False, "--defaults", help="Print the built-in defaults, ignoring file, environment and --set."
    ),
) -> None:
    """Print the effective configuration as TOML, each key with its help as a comment.

    Order: defaults < the file < TSNAV__SECTION__KEY environment < --set.

    Example: [bold]tsnav config show --config lab.toml --set sim.workers=3[/]
    """
    from tsnav.kernel.config import TsnavConfig, load, to_toml

    cfg = TsnavConfig() if defaults else load(_config_path(config), set_)
    print(to_toml(cfg), end="")

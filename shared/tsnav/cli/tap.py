"""`tsnav tap …` and `tsnav replay …`: watch, measure, record and replay the Zenoh bus."""

from __future__ import annotations

import os
import signal
import sys
import threading
from pathlib import Path

import typer
from rich.console import Console

from tsnav.cli.formats import LineFormat

err = Console(stderr=True, soft_wrap=True, highlight=False)


def _config(config: Path | None, overrides: list[str], connect: list[str]):
    from tsnav.kernel.config import load
    from tsnav.ops.secure import as_role

    return as_role(load(config, overrides, flags=connect_flags(connect, overrides)), "monitor")


def connect_flags(connect: list[str], overrides: list[str]) -> dict:
    """`--connect EP`: that router, in client mode unless `--set bus.mode=…` says otherwise. A peer
    that joins a router on another host learns the services' own addresses and expects direct links to
    them, which across hosts may not exist (loopback, other networks): through the router, in client
    mode, everything arrives."""
    if not connect:
        return {}
    chosen = any(o.partition("=")[0].strip() == "bus.mode" for o in overrides)
    return {"bus.connect": tuple(connect), **({} if chosen else {"bus.mode": "client"})}


def _stop_on_signals() -> threading.Event:
    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    return stop


def _n(count: int, noun: str) -> str:
    return f"{count} {noun}{'' if count == 1 else 's'}"


def _note(text: str) -> None:
    """A status line on stderr, printed as is (key expressions and paths may hold [brackets])."""
    err.print(text, markup=False)


def _print(line: str) -> None:
    sys.stdout.write(line + "\n")
    sys.stdout.flush()


CONFIG = typer.Option(None, "--config", help="TOML configuration file (default $TSNAV_CONFIG).")
CONNECT = typer.Option(
    [], "--connect", help="Router endpoint, e.g. tcp/10.0.0.2:7447 (repeatable; overrides bus.connect)."
)
SET = typer.Option([], "--set", help="Override a configuration key: section.key=value (repeatable).")


def tap(
    keyexpr: str = typer.Argument(
        ..., help="Key expression to subscribe to, e.g. 'tsnav/default/sim/*/pose'."
    ),
    count: int | None = typer.Option(None, "--count", "-n", min=1, help="Stop after this many messages."),
    duration: float | None = typer.Option(
        None, "--duration", "-d", min=0.0, help="Stop after this many seconds."
    ),
    fmt: LineFormat = typer.Option(LineFormat.text, "--format", "-f", help="text lines, or JSON lines."),
    hz: bool = typer.Option(False, "--hz", help="Print the message rate every second instead of messages."),
    bw: bool = typer.Option(False, "--bw", help="Print the bandwidth every second instead of messages."),
    window: int = typer.Option(100, "--window", min=2, help="Messages the --hz/--bw figures cover."),
    record: Path | None = typer.Option(
        None, "--record", help="Write every message to this MCAP file (Foxglove opens it; replay reads it)."
    ),
    echo: bool | None = typer.Option(
        None, "--echo/--no-echo", help="Print each message (default: unless --hz, --bw or --record)."
    ),
    config: Path | None = CONFIG,
    connect: list[str] = CONNECT,
    overrides: list[str] = SET,
) -> None:
    """Subscribe to KEYEXPR and print, measure or record what arrives; Ctrl-C stops with a summary.

    Each message shows as its decoded tsnav map with arrays summarised (<uint8 12x224x224x3>); any other payload as <N bytes, not a tsnav message>. The summary line goes to stderr.

    Example: [bold]tsnav tap 'tsnav/default/sim/*/pose' --hz --bw --duration 10 --record poses.mcap[/]
    """
    from tsnav.ops import tap as taps

    taps.check_keyexpr(keyexpr)
    cfg = _config(config, overrides, connect)
    show = echo if echo is not None else not (hz or bw or record)
    line = taps.format_json if fmt == LineFormat.json else taps.format_text
    fmt_report = taps.format_report_json if fmt == LineFormat.json else taps.format_report_text
    stop = _stop_on_signals()
    recorder = taps.McapRecorder(record, keyexpr) if record else None
    try:
        try:
            session, warning = taps.open_bus(cfg.bus)
        except Exception:
            if recorder is not None:  # leave no empty recording behind
                recorder.close()
                record.unlink(missing_ok=True)
            raise
        try:
            if warning:
                err.print(f"[yellow]warning:[/] {warning}")
            t = taps.Tap(keyexpr, count=count, window=window, keep=show or recorder is not None)
            t.start(session)
            _note(f"tapping {keyexpr} ({cfg.bus.mode} mode, {', '.join(cfg.bus.connect) or 'no endpoints'})")
            try:
                summary = taps.run_tap(
                    t,
                    duration=duration,
                    echo=(lambda m: _print(line(m))) if show else None,
                    recorder=recorder,
                    report=(lambda r: [_print(x) for x in fmt_report(r, hz, bw)]) if hz or bw else None,
                    stop=stop,
                )
            finally:
                t.stop()
        finally:
            session.close()
    finally:
        if recorder is not None:
            recorder.close()
    if summary.reason == "closed":  # stdout went away (| head): nothing more to print there
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
    why = {"count": "count reached", "duration": "duration reached", "closed": "output closed"}
    reason = why.get(summary.reason, summary.reason)
    _note(
        f"tap: {_n(summary.messages, 'message')} ({taps.human_bytes(summary.bytes)}) "
        f"from {_n(summary.keys, 'key')} in {summary.seconds:.2f} s ({reason})"
    )
    if recorder is not None:
        size = taps.human_bytes(record.stat().st_size)
        _note(
            f"recorded {_n(recorder.messages, 'message')} on {_n(recorder.keys, 'key')} to {record} ({size})"
        )


def replay(
    file: Path = typer.Argument(..., help="An MCAP file written by `tsnav tap --record`."),
    rate: float = typer.Option(
        1.0, "--rate", "-r", min=0.0, help="Time scale: 1 = as recorded, 2 = twice as fast, 0 = flat out."
    ),
    loop: bool = typer.Option(False, "--loop", help="Start again at the end, until Ctrl-C."),
    key_prefix: str | None = typer.Option(
        None, "--key-prefix", help="Publish under this prefix: P/<original key>."
    ),
    config: Path | None = CONFIG,
    connect: list[str] = CONNECT,
    overrides: list[str] = SET,
) -> None:
    """Publish a recording's messages again: original keys, byte-identical payloads, recorded timing.

    Example: [bold]tsnav replay poses.mcap --rate 2 --key-prefix replay[/]
    """
    from tsnav.ops import tap as taps

    rec = taps.open_recording(file)
    if key_prefix:
        taps.check_keyexpr(key_prefix.strip("/"), "key prefix", wildcards=False)
    cfg = _config(config, overrides, connect)
    stop = _stop_on_signals()
    session, warning = taps.open_bus(cfg.bus)
    try:
        if warning:
            err.print(f"[yellow]warning:[/] {warning}")
        span = ((rec.end_ns or 0) - (rec.start_ns or 0)) / 1e9
        cut = "" if rec.complete else " (not closed cleanly: replaying up to its cut)"
        keys = _n(len(set(rec.keys.values())), "key")
        _note(
            f"replaying {file}: {_n(rec.messages, 'message')} on {keys} over {span:.2f} s "
            f"at rate {rate:g}{' (flat out)' if rate == 0 else ''}{cut}"
        )
        sent = taps.replay(session, rec, rate=rate, loop=loop, key_prefix=key_prefix, stop=stop)
    finally:
        session.close()
    print(f"sent {_n(sent, 'message')}{' (interrupted)' if stop.is_set() else ''}")


def register(app: typer.Typer) -> None:
    """Adds `tap` and `replay` as top-level verbs of the `tsnav` command."""
    app.command("tap")(tap)
    app.command("replay")(replay)

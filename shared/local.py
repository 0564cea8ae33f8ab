"""A tsnav system on this machine in a few lines: a router and services as processes on a free port.

Used by benchmarks and tests that need the real fabric without `tsnav up`'s log streaming and
restarts: every process is its own `python -m …`, and they meet only at the router's endpoint.
"""

from __future__ import annotations

import os
import socket
import subprocess
import sys
import time
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path

import zenoh

from tsnav import protocol
from tsnav.bus import open_session
from tsnav.config import load


def free_port() -> int:
    """A TCP port on 127.0.0.1 nobody listens on right now."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@dataclass
class LocalSystem:
    session: zenoh.Session  # a client session of the caller's, in the system's namespace
    namespace: str
    endpoint: str
    env: dict[str, str]
    procs: dict[str, subprocess.Popen] = field(default_factory=dict)


def stop(system: LocalSystem) -> None:
    system.session.close()
    for p in list(system.procs.values())[::-1]:
        if p.poll() is None:
            p.terminate()
            try:
                p.wait(10)
            except subprocess.TimeoutExpired:
                p.kill()


def start(
    services: list[tuple[str, list[str]]],
    tag: str = "local",
    timeout: float = 60.0,
    env: dict[str, str] | None = None,
    log_dir: Path | None = None,
) -> LocalSystem:
    """Starts `python -m tsnav.router` and `python -m tsnav.services.<name> ARGS…` for each service
    (named `<name><k>` in `procs`), and waits for every liveliness token; RuntimeError if they don't come.
    `env` adds to the environment (a `TSNAV_CONFIG` file, say); `log_dir` keeps each service's output."""
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    ns = f"{tag}{os.getpid()}"
    env = {**os.environ, **(env or {}), "TSNAV__BUS__NAMESPACE": ns}
    if log_dir is not None:
        log_dir.mkdir(parents=True, exist_ok=True)
    procs = {
        "router": subprocess.Popen(
            [sys.executable, "-m", "tsnav.router", "--listen", endpoint],
            env=env,
            stdout=subprocess.DEVNULL,  # never the caller's pipe: a reader would wait on the router
            stderr=subprocess.DEVNULL,
        )
    }
    time.sleep(0.3)
    for k, (name, args) in enumerate(services):
        out = (log_dir / f"{name}{k}.log").open("wb") if log_dir is not None else subprocess.DEVNULL
        procs[f"{name}{k}"] = subprocess.Popen(
            [sys.executable, "-m", f"tsnav.services.{name}", "--connect", endpoint, *args],
            env=env,
            stdout=out,
            stderr=subprocess.STDOUT if log_dir is not None else subprocess.DEVNULL,
        )
    session = open_session(load(flags={"bus.connect": (endpoint,), "bus.namespace": ns}, env={}).bus)
    system = LocalSystem(session, ns, endpoint, env, procs)
    deadline = time.time() + timeout
    while len(list(session.liveliness().get(protocol.live_selector(ns), timeout=1.0))) < len(services):
        if time.time() > deadline:
            stop(system)
            raise RuntimeError(f"services {[s for s, _ in services]} did not come up within {timeout:.0f} s")
        time.sleep(0.2)
    time.sleep(0.3)  # queryable declarations travel with the tokens; give them a moment
    return system


@contextmanager
def running(services: list[tuple[str, list[str]]], tag: str = "local") -> Iterator[LocalSystem]:
    system = start(services, tag)
    try:
        yield system
    finally:
        stop(system)

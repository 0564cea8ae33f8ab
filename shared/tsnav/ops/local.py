"""A tsnav system on this machine in a few lines: a router and services as processes on a free port.

Used by the system `tsnav eval` / `tsnav nav` bring up for a run, by benchmarks and by tests that need
the real fabric without `tsnav up`'s log streaming: every process is its own `python -m …`, and they
meet only at the router's endpoint. With `restart_limit`, a process that dies (a Mesa crash in the
sim, a kill) is started again with the same command, as `tsnav up` would.
"""

from __future__ import annotations

import os
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path

import zenoh

from tsnav.kernel import protocol
from tsnav.kernel.bus import open_session
from tsnav.kernel.config import load


def free_port() -> int:
    """A TCP port on 127.0.0.1 nobody listens on right now."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@dataclass
class LocalSystem:
    namespace: str
    endpoint: str
    env: dict[str, str]
    session: zenoh.Session | None = None  # a client session of the caller's, in the system's namespace
    procs: dict[str, subprocess.Popen] = field(default_factory=dict)
    commands: dict[str, list[str]] = field(default_factory=dict)  # how each process was started
    restarts: dict[str, int] = field(default_factory=dict)
    log_dir: Path | None = None
    stopping: threading.Event = field(default_factory=threading.Event)
    lock: threading.Lock = field(default_factory=threading.Lock)  # a restart never races stop()


def _spawn(system: LocalSystem, name: str) -> subprocess.Popen:
    log = system.log_dir / f"{name}.log" if system.log_dir is not None and name != "router" else None
    out = log.open("ab") if log is not None else subprocess.DEVNULL  # never the caller's pipe
    try:
        return subprocess.Popen(
            system.commands[name],
            env=system.env,
            stdout=out,
            stderr=subprocess.STDOUT if log is not None else subprocess.DEVNULL,
        )
    finally:
        if log is not None:
            out.close()  # the child has its own copy


def _keep_alive(system: LocalSystem, limit: int, on_restart: Callable[[str], None] | None) -> None:
    """Starts again, with the same command, each process that dies, up to `limit` times each."""
    while not system.stopping.wait(0.5):
        for name, proc in list(system.procs.items()):
            with system.lock:
                rc = proc.poll()
                if rc is None or system.stopping.is_set() or system.restarts.get(name, 0) >= limit:
                    continue
                system.restarts[name] = system.restarts.get(name, 0) + 1
                system.procs[name] = _spawn(system, name)
            if on_restart is not None:
                on_restart(
                    f"{name} exited with code {rc}: restarted it (restart {system.restarts[name]} of {limit})"
                )


def stop(system: LocalSystem) -> None:
    """Closes the caller's session and terminates every process, the router last (killed after 10 s)."""
    with system.lock:
        system.stopping.set()
    if system.session is not None:
        system.session.close()
    stop_processes(list(system.procs.values()))


def stop_processes(procs: list[subprocess.Popen], grace_s: float = 10.0) -> None:
    """Terminates the processes still running, the last started first (a router started first goes
    last), each waited for and killed after `grace_s`."""
    for p in reversed(procs):
        if p.poll() is None:
            p.terminate()
            try:
                p.wait(grace_s)
            except subprocess.TimeoutExpired:
                p.kill()


def wait_for_line(path: Path, text: str, timeout: float = 30.0) -> None:
    """Waits until the log file at `path` holds `text` (a process saying it is ready); RuntimeError
    with the file's tail after `timeout` seconds."""
    due = time.monotonic() + timeout
    while text not in (path.read_text(errors="replace") if path.exists() else ""):
        if time.monotonic() > due:
            tail = path.read_text(errors="replace")[-1200:] if path.exists() else "(no such file)"
            raise RuntimeError(f"no {text!r} in {path.name} within {timeout:.0f} s: {tail}")
        time.sleep(0.1)


def start(
    services: list[tuple[str, list[str]]],
    tag: str = "local",
    timeout: float = 60.0,
    env: dict[str, str] | None = None,
    log_dir: Path | None = None,
    restart_limit: int = 0,
    on_restart: Callable[[str], None] | None = None,
) -> LocalSystem:
    """Starts `python -m tsnav.kernel.router` and `python -m tsnav.services.<name> ARGS…` for each service
    (named `<name><k>` in `procs`), and waits for every liveliness token; RuntimeError if they don't come.
    `env` adds to the environment (a `TSNAV_CONFIG` file, say); `log_dir` keeps each service's output;
    `restart_limit` > 0 restarts a process that dies that many times at most (`on_restart` is told)."""
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    ns = f"{tag}{os.getpid()}"
    env = {**os.environ, **(env or {}), "TSNAV__BUS__NAMESPACE": ns}
    if log_dir is not None:
        log_dir.mkdir(parents=True, exist_ok=True)
    commands = {"router": [sys.executable, "-m", "tsnav.kernel.router", "--listen", endpoint]}
    for k, (name, args) in enumerate(services):
        commands[f"{name}{k}"] = [
            sys.executable,
            "-m",
            f"tsnav.services.{name}",
            "--connect",
            endpoint,
            *args,
        ]
    system = LocalSystem(ns, endpoint, env, commands=commands, log_dir=log_dir)
    system.procs["router"] = _spawn(system, "router")
    time.sleep(0.3)
    for name in list(commands)[1:]:
        system.procs[name] = _spawn(system, name)
    session = open_session(load(flags={"bus.connect": (endpoint,), "bus.namespace": ns}, env={}).bus)
    system.session = session
    deadline = time.time() + timeout
    while len(list(session.liveliness().get(protocol.live_selector(ns), timeout=1.0))) < len(services):
        if time.time() > deadline:
            stop(system)
            raise RuntimeError(f"services {[s for s, _ in services]} did not come up within {timeout:.0f} s")
        time.sleep(0.2)
    time.sleep(0.3)  # queryable declarations travel with the tokens; give them a moment
    if restart_limit > 0:
        threading.Thread(
            target=_keep_alive, args=(system, restart_limit, on_restart), name="keep-alive", daemon=True
        ).start()
    return system


@contextmanager
def running(services: list[tuple[str, list[str]]], tag: str = "local") -> Iterator[LocalSystem]:
    """`start` as a context manager: the system, stopped on the way out."""
    system = start(services, tag)
    try:
        yield system
    finally:
        stop(system)

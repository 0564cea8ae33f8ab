"""Process management behind `tsnav up`, `tsnav down` and `tsnav status`.

`Launcher` is plain Python with no Zenoh in it: it spawns child processes (always as new processes via
subprocess, never by forking a Python that holds a Zenoh session), pumps each child's merged
stdout/stderr through a thread that prefixes its lines, keeps the last lines of each for crash reports,
restarts a child that dies (at most `restart_limit` times in a row, with a short backoff) and stops them
all with SIGTERM, then SIGKILL after a grace period.

`run_up` is the `tsnav up` recipe on top of it: router first, then the services, then (only then) a Zenoh
session of its own that watches liveliness tokens to know when each service is ready and when one
leaves. While it runs, a state file (`state_path(namespace)`) records its pid, its children's pids, the
router's endpoints and the start time, so `tsnav down` on the same host can stop it. With the local
model server (`--llm local`, `with_model_server`) the `llm` service starts first, is given the time its
model takes to load, and the other services are pointed at it.
"""

from __future__ import annotations

import contextlib
import json
import os
import queue
import shutil
import signal
import subprocess
import sys
import threading
import time
from collections import deque
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass, field, replace
from importlib.metadata import entry_points
from importlib.util import find_spec
from pathlib import Path
from typing import Any

from tsnav import __version__
from tsnav.kernel import protocol
from tsnav.kernel.errors import UserError, zenoh_message

SERVICE_GROUP = "tsnav.services"
STATE_FORMAT = 1
ROUTER = "router"
ROUTER_READY = "router listening on"  # what `python -m tsnav.kernel.router` prints once it listens
LLM = "llm"  # the local model server (`tsnav up --llm local`): started first, given time to load its model
LLM_CHOICES = ("local",)
LLM_START_S = 15.0  # its interpreter, imports and Zenoh session, on top of llm.server.ready_timeout_s
COLOURS = ("cyan", "magenta", "green", "yellow", "blue", "bright_magenta", "bright_cyan", "bright_green")


# ------------------------------------------------------------------------------------------ helpers
def service_names() -> list[str]:
    """The services `up` and `serve` know (the `tsnav.services` entry points), without importing them."""
    return sorted({ep.name for ep in entry_points(group=SERVICE_GROUP)})


def local_host() -> str:
    """This host as liveliness tokens spell it (tsnav.kernel.bus.host_name)."""
    from tsnav.kernel.bus import host_name

    return host_name()


def describe_exit(rc: int | None) -> str:
    """How a child's exit reads in a report: still running, `code N`, or `code -N (SIGNAME)` for a signal."""
    if rc is None:
        return "still running"
    if rc < 0:
        try:
            return f"code {rc} ({signal.Signals(-rc).name})"
        except ValueError:
            return f"code {rc}"
    return f"code {rc}"


def format_age(seconds: float) -> str:
    """A readable age: 42s, 3m 05s, 2h 07m, 3d 04h."""
    s = max(0, int(seconds))
    if s < 60:
        return f"{s}s"
    if s < 3600:
        return f"{s // 60}m {s % 60:02d}s"
    if s < 86400:
        return f"{s // 3600}h {s % 3600 // 60:02d}m"
    return f"{s // 86400}d {s % 86400 // 3600:02d}h"


def local_endpoint(endpoint: str) -> str:
    """How a process on this host reaches a listen endpoint: a wildcard address becomes loopback."""
    proto, sep, rest = endpoint.partition("/")
    if not sep:
        return endpoint
    for wildcard, loop in (("0.0.0.0:", "127.0.0.1:"), ("[::]:", "[::1]:")):
        if rest.startswith(wildcard):
            return f"{proto}/{loop}{rest[len(wildcard) :]}"
    return endpoint


def local_endpoints(listen: Iterable[str]) -> list[str]:
    """The endpoints processes on this host use to reach a router listening on `listen`: the loopback
    ones if it listens on loopback (one link, no detour through a network interface), else all."""
    eps = [local_endpoint(e) for e in listen]
    loop = [e for e in eps if e.partition("/")[2].startswith(("127.", "[::1]", "localhost"))]
    return loop or eps


def check_namespace(ns: str) -> str:
    """`ns` unchanged if it can be a key chunk, else a UserError naming bus.namespace."""
    try:
        protocol.service_key(ns, "up", "check")
    except ValueError as exc:
        raise UserError(f"bus.namespace: {exc}") from exc
    return ns


def pid_alive(pid: int | None) -> bool:
    """True if the process exists and is not a zombie."""
    if not pid or pid <= 0:
        return False
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
        return stat.rsplit(")", 1)[1].split()[0] not in ("Z", "X")
    except (OSError, IndexError):
        return True


def is_tsnav_process(pid: int | None) -> bool:
    """Alive and, where /proc tells, running tsnav (guards against a recycled pid)."""
    if not pid_alive(pid):
        return False
    try:
        return b"tsnav" in Path(f"/proc/{pid}/cmdline").read_bytes()
    except OSError:
        return True


# ------------------------------------------------------------------------------------------ state file
def state_dir(env: Mapping[str, str] | None = None) -> Path:
    """`$XDG_RUNTIME_DIR/tsnav/run`, else `~/.cache/tsnav/run`."""
    env = os.environ if env is None else env
    runtime = env.get("XDG_RUNTIME_DIR")
    base = Path(runtime) / "tsnav" if runtime else Path.home() / ".cache" / "tsnav"
    return base / "run"


def state_path(namespace: str, env: Mapping[str, str] | None = None) -> Path:
    """The state file of a namespace's `tsnav up` on this host."""
    return state_dir(env) / f"{check_namespace(namespace)}.json"


def write_state(path: Path, state: Mapping[str, Any]) -> None:
    """Atomically (write aside, then rename), so `down` never reads half a file."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    tmp.write_text(json.dumps(state, indent=2) + "\n")
    os.replace(tmp, path)


def read_state(path: Path) -> dict[str, Any] | None:
    """The state file's content, None if there is none; an unreadable one counts as stale (empty map)."""
    try:
        data = json.loads(path.read_text())
    except FileNotFoundError:
        return None
    except (OSError, ValueError):
        return {}
    return data if isinstance(data, dict) else {}


def signal_group(pid: int, sig: int) -> None:
    """Signals a child's process group (each child leads its own), falling back to the process."""
    try:
        os.killpg(pid, sig)
    except (ProcessLookupError, PermissionError):
        with contextlib.suppress(ProcessLookupError, PermissionError):
            os.kill(pid, sig)


# ------------------------------------------------------------------------------------------ launcher
@dataclass(frozen=True)
class ChildSpec:
    """How to start one child: its name (the `[name]` prefix), argv, extra environment."""

    name: str
    argv: list[str]
    env: Mapping[str, str] = field(default_factory=dict)
    ready_line: str | None = None  # a line containing this marks the child ready
    stop_last: bool = False  # stopped after the others (the router, so services leave cleanly)


@dataclass
class Child:
    spec: ChildSpec
    colour: str
    proc: subprocess.Popen | None = None
    pid: int | None = None
    started: float = 0.0  # unix time of the current run
    started_mono: float = 0.0
    restarts: int = 0  # restarts in a row (reset after a stable run)
    total_restarts: int = 0
    returncode: int | None = None
    given_up: bool = False
    restart_at: float | None = None  # monotonic time of a scheduled restart
    lines: deque = field(default_factory=lambda: deque(maxlen=200))
    ready: threading.Event = field(default_factory=threading.Event)
    pump: threading.Thread | None = None

    @property
    def name(self) -> str:
        """The child's name, from its spec."""
        return self.spec.name

    @property
    def running(self) -> bool:
        """True while the child's current process has not exited."""
        return self.proc is not None and self.proc.poll() is None

    @property
    def status(self) -> str:
        """One of given up, restarting, running or exited, as the state file records it."""
        if self.given_up:
            return "given up"
        if self.restart_at is not None:
            return "restarting"
        return "running" if self.proc is not None else "exited"

    def last_lines(self, n: int) -> list[str]:
        """The child's last `n` lines of output (of the 200 kept)."""
        return list(self.lines)[-n:]


@dataclass(frozen=True)
class Event:
    """Something the launcher did or saw; `kind` is started, exited, restarted, gave_up or stopped."""

    kind: str
    child: Child
    returncode: int | None = None
    last_lines: tuple[str, ...] = ()
    restart_in: float | None = None  # seconds, for an exit that will be restarted


class Launcher:
    """Spawns, tracks, restarts and stops child processes; prints nothing itself (callbacks do)."""

    def __init__(
        self,
        restart_limit: int = 3,
        grace_s: float = 5.0,
        on_line: Callable[[Child, str], None] | None = None,
        on_event: Callable[[Event], None] | None = None,
        log_lines: int = 10,
        backoff_s: float = 0.5,
        stable_s: float = 300.0,
    ):
        """At most `restart_limit` restarts in a row, the count reset after `stable_s` of running;
        `log_lines` last lines go with an exit's report, and by default a child's lines are printed behind
        its name."""
        self.restart_limit = max(0, int(restart_limit))
        self.grace_s = grace_s
        self.on_line = on_line or (lambda child, line: print(f"[{child.name}] {line}", flush=True))
        self.on_event = on_event or (lambda event: None)
        self.log_lines = log_lines
        self.backoff_s = backoff_s
        self.stable_s = stable_s
        self.children: dict[str, Child] = {}
        self.stopping = False

    # -- starting
    def start(self, spec: ChildSpec) -> Child:
        """Spawns a new child and manages it from then on; a name already managed is a ValueError."""
        if spec.name in self.children:
            raise ValueError(f"a child named {spec.name!r} is already managed")
        child = Child(spec, COLOURS[len(self.children) % len(COLOURS)])
        self.children[spec.name] = child
        self._spawn(child)
        self.on_event(Event("started", child))
        return child

    def _spawn(self, child: Child) -> None:
        """Starts a fresh process for the child, in its own session so that a terminal's Ctrl-C reaches
        only `up`, with a thread pumping its merged output."""
        env = {**os.environ, "PYTHONUNBUFFERED": "1", **child.spec.env}
        child.ready.clear()
        child.returncode = None
        child.restart_at = None
        # A new process (fork+exec inside subprocess, no Python runs in between), in its own session so
        # a terminal's Ctrl-C reaches only `up`, which then stops the children in order.
        proc = subprocess.Popen(
            child.spec.argv,
            stdin=subprocess.DEVNULL,
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            env=env,
            start_new_session=True,
        )
        child.proc, child.pid = proc, proc.pid
        child.started, child.started_mono = time.time(), time.monotonic()
        child.pump = threading.Thread(
            target=self._pump, args=(child, proc), name=f"pump-{child.name}", daemon=True
        )
        child.pump.start()

    def _pump(self, child: Child, proc: subprocess.Popen) -> None:
        assert proc.stdout is not None
        with proc.stdout:
            for raw in iter(proc.stdout.readline, b""):
                line = raw.decode("utf-8", "replace").rstrip("\r\n")
                child.lines.append(line)
                if child.spec.ready_line and child.spec.ready_line in line:
                    child.ready.set()
                # a printing problem must not stop the pump (the child would block on a full pipe)
                with contextlib.suppress(Exception):
                    self.on_line(child, line)

    # -- watching
    def poll(self, restart: bool = True) -> list[Event]:
        """Notices children that exited (reporting each) and starts the restarts that are due."""
        events: list[Event] = []
        now = time.monotonic()
        for child in list(self.children.values()):
            if child.proc is None:
                if child.restart_at is not None and now >= child.restart_at and not self.stopping:
                    self._spawn(child)
                    events.append(Event("restarted", child))
                continue
            rc = child.proc.poll()
            if rc is None:
                continue
            if child.pump is not None:
                child.pump.join(timeout=2.0)  # so the report has the child's last words
            child.proc, child.returncode = None, rc
            if self.stopping:
                continue
            last = tuple(child.last_lines(self.log_lines))
            if now - child.started_mono >= self.stable_s:
                child.restarts = 0  # it ran well for a while: this is a fresh failure, not a crash loop
            if not restart or child.restarts >= self.restart_limit:
                child.given_up = restart
                events.append(Event("gave_up" if restart else "exited", child, rc, last))
                continue
            child.restarts += 1
            child.total_restarts += 1
            delay = min(self.backoff_s * 2 ** (child.restarts - 1), 10.0)
            child.restart_at = now + delay
            events.append(Event("exited", child, rc, last, restart_in=delay))
        for event in events:
            self.on_event(event)
        return events

    def alive(self) -> list[Child]:
        """Children running or about to be restarted."""
        return [c for c in self.children.values() if c.proc is not None or c.restart_at is not None]

    # -- stopping
    def stop(self, force: bool = False, grace_s: float | None = None) -> None:
        """SIGTERM every child (the `stop_last` ones after the rest), SIGKILL after the grace period."""
        self.stopping = True
        grace = self.grace_s if grace_s is None else grace_s
        for child in self.children.values():
            child.restart_at = None
        first = [c for c in self.children.values() if not c.spec.stop_last]
        last = [c for c in self.children.values() if c.spec.stop_last]
        for group in (first, last):
            self._stop_group(group, 0.0 if force else grace)

    def _stop_group(self, group: Iterable[Child], grace: float) -> None:
        """Signals every running child of the group (SIGKILL at once when `grace` is 0), SIGKILLs those
        still there after `grace` seconds and reports each one stopped."""
        running = [c for c in group if c.proc is not None]
        for child in running:
            if child.proc.poll() is None:
                signal_group(child.proc.pid, signal.SIGKILL if grace <= 0 else signal.SIGTERM)
        deadline = time.monotonic() + grace
        for child in running:
            try:
                child.proc.wait(timeout=max(0.0, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                signal_group(child.proc.pid, signal.SIGKILL)
                child.proc.wait(timeout=10)
        for child in running:
            if child.pump is not None:
                child.pump.join(timeout=2.0)
            child.returncode = child.proc.returncode
            child.proc = None
            self.on_event(Event("stopped", child, child.returncode))

    def snapshot(self) -> dict[str, dict[str, Any]]:
        """Name -> pid, status and restarts, for the state file."""
        return {
            c.name: {
                "pid": c.pid if c.proc is not None else None,
                "status": c.status,
                "restarts": c.total_restarts,
                "started": round(c.started, 3),
                "argv": list(c.spec.argv),
            }
            for c in self.children.values()
        }


# ------------------------------------------------------------------------------------------ argv
def service_argv(
    name: str,
    config: str | None,
    overrides: Iterable[str],
    connect: Iterable[str] = (),
    workers: int | None = None,
) -> list[str]:
    """`python -m tsnav.services.<name>` (any registered service: `tsnav.kernel.serve.main`) with the options."""
    if find_spec(f"tsnav.services.{name}") is not None and find_spec(f"tsnav.services.{name}.__main__"):
        argv = [sys.executable, "-m", f"tsnav.services.{name}"]
    else:
        argv = [
            sys.executable,
            "-c",
            "import sys; from tsnav.kernel.serve import main; sys.exit(main(sys.argv[1], sys.argv[2:]))",
            name,
        ]
    return (
        argv
        + _common_args(config, overrides)
        + [
            *(a for ep in connect for a in ("--connect", ep)),
            *(["--workers", str(workers)] if workers is not None and name == "sim" else []),
        ]
    )


def router_argv(config: str | None, overrides: Iterable[str]) -> list[str]:
    """`python -m tsnav.kernel.router`, listening on bus.router_listen of the same configuration."""
    return [sys.executable, "-m", "tsnav.kernel.router", *_common_args(config, overrides)]


def _common_args(config: str | None, overrides: Iterable[str]) -> list[str]:
    args = ["--config", str(Path(config).absolute())] if config else []
    for item in overrides:
        args += ["--set", item]
    return args


# ------------------------------------------------------------------------------------------ liveliness
class RouterUnreachable(Exception):
    pass


def live_services(bus_cfg, namespace: str, connect: list[str] | None = None, timeout: float = 3.0):
    """Every liveliness token in a namespace (`*` for all), as LiveInfo, from a client session."""
    from tsnav.kernel.bus import open_session

    endpoints = list(connect or bus_cfg.connect)
    try:
        session = open_session(bus_cfg, mode="client", connect=endpoints, listen=[])
    except Exception as exc:  # zenoh.ZError: nothing listens there
        raise RouterUnreachable(
            f"no router answers at {', '.join(endpoints)} ({zenoh_message(exc)})"
        ) from exc
    found: dict[str, protocol.LiveInfo] = {}
    try:
        for rep in session.liveliness().get(protocol.live_selector(namespace), timeout=timeout):
            if rep.ok is None:
                continue
            with contextlib.suppress(ValueError):
                info = protocol.LiveInfo.parse(str(rep.ok.key_expr))
                found[info.key] = info
    finally:
        session.close()
    return sorted(found.values(), key=lambda i: (i.namespace, i.service, i.instance, i.pid))


# ------------------------------------------------------------------------------------------ up
@dataclass
class UpOptions:
    services: list[str]
    config: str | None = None
    overrides: list[str] = field(default_factory=list)
    workers: int | None = None
    start_router: bool = True
    grace_s: float = 5.0
    llm: str | None = None  # "local": start the model server on this host too (--llm)
    secure: bool = False  # mutual TLS, user/password and access control by role (tsnav.ops.secure)


def with_model_server(cfg, opts: UpOptions) -> UpOptions:
    """The options with the local model server (`--llm local`, or `llm` among the services) started first
    and the other services pointed at it: llm.base_url and llm.model, unless the configuration sets them."""
    if opts.llm is not None and opts.llm not in LLM_CHOICES:
        raise UserError(
            f"--llm must be {' or '.join(LLM_CHOICES)} (the llm service on this host), not {opts.llm!r}"
        )
    if opts.llm is None and LLM not in opts.services:
        return opts
    from tsnav.services.llm.core import client_settings

    services = [LLM, *(s for s in opts.services if s != LLM)]
    overrides = [*opts.overrides, *client_settings(cfg.llm.model, cfg.llm.base_url, cfg.llm.server)]
    return replace(opts, services=services, overrides=overrides)


class _Printer:
    """Writes children's lines with a coloured `[name]` prefix and `up`'s own reports, one at a time."""

    def __init__(self, console, width: int = 8):
        from rich.text import Text

        self.console = console
        self.Text = Text
        self.lock = threading.Lock()
        self.width = width

    def line(self, child: Child, text: str) -> None:
        """Prints one line of a child's output behind its coloured prefix."""
        prefix = f"[{child.name}]".ljust(self.width)
        with self.lock:
            self.console.print(
                self.Text.assemble((prefix, f"bold {child.colour}"), " ", text),
                soft_wrap=True,
                highlight=False,
            )

    def say(self, text: str, style: str = "bold", lines: Iterable[str] = ()) -> None:
        """Prints one of `up`'s own reports, then `lines` (a child's last words) indented and dim."""
        with self.lock:
            self.console.print(
                self.Text.assemble(("[up]".ljust(self.width), "bold white"), " ", (text, style)),
                soft_wrap=True,
                highlight=False,
            )
            for ln in lines:
                self.console.print(self.Text("    | " + ln, style="dim"), soft_wrap=True, highlight=False)


class Up:
    """`tsnav up` for one configuration: router, services, readiness, watching, stopping."""

    def __init__(self, cfg, opts: UpOptions, console=None, stop: threading.Event | None = None):
        """Checks the options (known services, something to start, and with --secure the router and a role
        for every service) and prepares the launcher, endpoints and state record; starts nothing."""
        from rich.console import Console

        self.ns = check_namespace(cfg.bus.namespace)
        opts = with_model_server(cfg, opts)
        self.cfg, self.opts = cfg, opts
        self.console = console or Console()
        known = service_names()
        unknown = [s for s in opts.services if s not in known]
        if unknown:
            raise UserError(f"unknown service {unknown[0]!r}; known services: {', '.join(known) or 'none'}")
        if not opts.services and not opts.start_router:
            raise UserError("nothing to start: no services and --no-router")
        self.path = state_path(self.ns)
        self.out = _Printer(self.console, max(8, *(len(s) + 2 for s in [ROUTER, *opts.services])))
        self.launcher = Launcher(
            cfg.up.restart_limit, opts.grace_s, on_line=self.out.line, on_event=self.report
        )
        self.stop = stop or threading.Event()
        self.force = threading.Event()
        self.router_listen = list(cfg.bus.router_listen)
        self.secure_dir: Path | None = None
        if opts.secure:
            if not opts.start_router:
                raise UserError(
                    "--secure makes and runs the router it locks down: it cannot go with --no-router"
                )
            from tsnav.ops.secure import ROLES, tls_endpoints

            no_role = [s for s in opts.services if s not in ROLES]
            if no_role:
                raise UserError(f"--secure: service {no_role[0]!r} has no role in tsnav.ops.secure.ROLES")
            try:
                self.router_listen = tls_endpoints(self.router_listen)
            except ValueError as exc:
                raise UserError(f"--secure: bus.router_listen: {exc}") from exc
            self.secure_dir = state_dir() / f"{self.ns}.secure"
        # services on this host reach the router we start through its listen endpoints
        if opts.start_router:
            self.connect = local_endpoints(self.router_listen)
        else:
            self.connect = list(cfg.bus.connect)
        self.bus = cfg.bus  # this process's own session (with --secure: the monitor's credentials)
        self.session = self.sub = None
        self.events: queue.Queue = queue.Queue()  # (deleted, key) from the liveliness subscriber
        self.live: dict[str, protocol.LiveInfo] = {}
        self.silent_until: dict[str, float] = {}  # child -> when its missing token makes it frozen
        self.state: dict[str, Any] = {
            "format": STATE_FORMAT,
            "namespace": self.ns,
            "pid": os.getpid(),
            "host": local_host(),
            "started": round(time.time(), 3),
            "started_iso": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
            "config": str(Path(opts.config).absolute()) if opts.config else None,
            "router": {"listen": self.router_listen} if opts.start_router else None,
            "connect": self.connect,
            "services": list(opts.services),
            "children": {},
        }
        if self.secure_dir is not None:
            self.state["secure"] = str(self.secure_dir)  # where clients here find their role's files

    # -- the whole run
    def run(self) -> int:
        """Refuses to start beside a live earlier run, starts the router and services, waits until all
        are ready and watches them until asked to stop; the exit code."""
        prior = read_state(self.path)
        if prior is not None:
            if is_tsnav_process(prior.get("pid")):
                raise UserError(
                    f"tsnav up is already running for namespace {self.ns} (pid {prior.get('pid')}); "
                    f"stop it with `tsnav down` first"
                )
            children = (prior.get("children") or {}).values()
            orphans = [c["pid"] for c in children if isinstance(c, dict) and is_tsnav_process(c.get("pid"))]
            if orphans:
                raise UserError(
                    f"a previous tsnav up for namespace {self.ns} died and left pids "
                    f"{', '.join(map(str, orphans))} running; `tsnav down` stops them"
                )
            self.path.unlink(missing_ok=True)
            self.out.say(f"removed a stale state file (up pid {prior.get('pid')} is gone)", "dim")
        handlers = self._install_signals()
        t0 = time.monotonic()
        try:
            self._make_secure()
            deadline = t0 + self.cfg.up.ready_timeout_s
            if self.opts.start_router and not self._start_router(deadline):
                return 0 if self.stop.is_set() else 1
            # the services, as new processes, before this process opens any Zenoh session
            for name in self.opts.services:
                argv = service_argv(
                    name, self.opts.config, self._overrides(name), self.connect, self.opts.workers
                )
                self.launcher.start(ChildSpec(name, argv))
            self.save()
            if not self._watch_liveliness() or not self._wait_ready(t0):
                return 0 if self.stop.is_set() else 1
            self.console.print(self.table())
            self.out.say(
                f"namespace {self.ns}: {len(self.opts.services)} service(s) up in "
                f"{time.monotonic() - t0:.1f} s; Ctrl-C or `tsnav down` stops them",
                "bold green",
            )
            return self._watch()
        finally:
            self._shutdown()
            for sig, handler in handlers.items():
                signal.signal(sig, handler)

    def _install_signals(self) -> dict:
        """Makes SIGINT, SIGTERM and SIGHUP (unless ignored, as under nohup) ask the run to stop, a second
        one without grace; the previous handlers, for run to put back (none off the main thread)."""

        def on_signal(_signum, _frame):
            if self.stop.is_set():
                self.force.set()  # a second Ctrl-C: no grace period
            self.stop.set()

        handlers = {}
        if threading.current_thread() is threading.main_thread():
            for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP):
                if sig == signal.SIGHUP and signal.getsignal(sig) is signal.SIG_IGN:
                    continue  # started under nohup: a hangup is not a request to stop
                handlers[sig] = signal.signal(sig, on_signal)
        return handlers

    def _make_secure(self) -> None:
        """A fresh CA, certificates and passwords for this run, in a folder only this user reads."""
        if self.secure_dir is None:
            return
        from tsnav.ops.secure import make_secure

        shutil.rmtree(self.secure_dir, ignore_errors=True)
        folder = make_secure(self.secure_dir, self.router_listen, self.connect)
        self.bus = replace(self.cfg.bus, zenoh_config=str(folder.config("monitor")), mode="client")
        self.save()
        self.out.say(
            f"secure: mutual TLS, user/password and access control by role; each role's Zenoh file is in "
            f"{self.secure_dir} (mode 0600). tsnav status, tap, nav and eval on this host use them by themselves",
            "bold",
        )

    def _overrides(self, who: str) -> list[str]:
        """The --set overrides of one child: the run's, then (with --secure) its role's Zenoh file."""
        if self.secure_dir is None:
            return list(self.opts.overrides)
        own = [f"bus.zenoh_config={self.secure_dir / f'{who}.json5'}"]
        if who == ROUTER:
            own.append(f"bus.router_listen={json.dumps(self.router_listen)}")
        else:
            own.append("bus.mode=client")  # peers would link up directly, past the router's access control
        return [*self.opts.overrides, *own]

    def _start_router(self, deadline: float) -> bool:
        """Starts the router and waits until it says it listens; False if it exits or misses `deadline`
        (reported), or when asked to stop."""
        argv = router_argv(self.opts.config, self._overrides(ROUTER))
        router = self.launcher.start(ChildSpec(ROUTER, argv, ready_line=ROUTER_READY, stop_last=True))
        self.save()
        while not router.ready.is_set():
            if self.stop.is_set():
                return False
            self.launcher.poll(restart=False)
            if router.proc is None:
                return self.fail(router, "it exited")
            if time.monotonic() > deadline:
                return self.fail(router, f"not listening within {self.cfg.up.ready_timeout_s:g} s")
            router.ready.wait(0.05)
        return True

    def _watch_liveliness(self) -> bool:
        """Opens this process's own client session and subscribes to the namespace's liveliness tokens,
        those already there included, queueing each change for drain; False if no router answers."""
        import zenoh

        from tsnav.kernel.bus import open_session

        try:
            self.session = open_session(self.bus, mode="client", connect=self.connect, listen=[])
        except Exception as exc:  # zenoh.ZError: nothing answers there
            self.out.say(
                f"cannot reach the router at {', '.join(self.connect)}: {zenoh_message(exc)}", "bold red"
            )
            return False

        def on_sample(sample) -> None:  # runs on a Zenoh thread: hand over, never block
            self.events.put((sample.kind == zenoh.SampleKind.DELETE, str(sample.key_expr)))

        self.sub = self.session.liveliness().declare_subscriber(
            protocol.live_selector(self.ns), on_sample, history=True
        )
        return True

    def _ready_timeout(self, name: str) -> float:
        """up.ready_timeout_s, but the model server may take llm.server.ready_timeout_s to load its model."""
        if name == LLM:
            return max(self.cfg.up.ready_timeout_s, self.cfg.llm.server.ready_timeout_s + LLM_START_S)
        return self.cfg.up.ready_timeout_s

    def _wait_ready(self, t0: float) -> bool:
        """Waits until every child is ready (the router listening, each service's token seen); False if one
        exits or misses its ready timeout (reported), or when asked to stop."""
        while True:
            self.drain(announce=False)
            self.launcher.poll(restart=False)
            for child in self.launcher.children.values():
                if child.proc is None:
                    return self.fail(child, "it exited before its liveliness token appeared")
            pending = [c for c in self.launcher.children.values() if not c.ready.is_set()]
            if not pending:
                return True
            if self.stop.is_set():
                return False
            now = time.monotonic()
            late = [c for c in pending if now > t0 + self._ready_timeout(c.name)]
            if late:
                return self.fail(
                    late[0], f"no liveliness token within {self._ready_timeout(late[0].name):g} s"
                )
            time.sleep(0.05)

    def _watch(self) -> int:
        """Restarts what dies, reports who leaves and joins, until asked to stop."""
        pids = self._pids()
        while not self.stop.is_set():
            self.launcher.poll()
            self.drain(announce=True)
            self._watchdog()
            if self._pids() != pids:
                pids = self._pids()
                self.save()
            if not self.launcher.alive():
                self.out.say("every child has been given up; stopping", "bold red")
                return 1
            self.stop.wait(0.1)
        self.out.say("stopping", "bold")
        return 0

    def _watchdog(self) -> None:
        """Kills a service whose process lives but whose token has been gone for up.watchdog_s: SIGSTOPped,
        wedged, or cut off from the router; the launcher then restarts it as if it had died. A process
        that exits is the launcher's; the router has no token and is not watched."""
        limit = self.cfg.up.watchdog_s
        if limit <= 0:
            return
        now = time.monotonic()
        for name, due in list(self.silent_until.items()):
            child = self.launcher.children.get(name)
            if child is None or not child.running or child.ready.is_set():
                del self.silent_until[name]
                continue
            router = self.launcher.children.get(ROUTER)
            if now < due or (router is not None and not router.running):
                continue  # with the router down every token is gone: wait for it
            del self.silent_until[name]
            self.out.say(
                f"{name} (pid {child.pid}) has had no liveliness token for {limit:g} s while its process "
                "lives (frozen, or cut off from the router): killing it so it restarts",
                "bold red",
            )
            signal_group(child.pid, signal.SIGKILL)

    def _shutdown(self) -> None:
        if self.sub is not None:
            with contextlib.suppress(Exception):
                self.sub.undeclare()
        if self.session is not None:
            with contextlib.suppress(Exception):
                self.session.close()
        self.launcher.stop(force=self.force.is_set())
        self.path.unlink(missing_ok=True)
        if self.secure_dir is not None:  # this run's secrets go with it
            shutil.rmtree(self.secure_dir, ignore_errors=True)

    # -- pieces
    def _pids(self) -> dict[str, int | None]:
        return {n: (c.pid if c.proc is not None else None) for n, c in self.launcher.children.items()}

    def save(self) -> None:
        """Writes the children's current pids and statuses to the state file."""
        self.state["children"] = self.launcher.snapshot()
        write_state(self.path, self.state)

    def ours(self, info: protocol.LiveInfo) -> Child | None:
        """The child a token belongs to if this `up` started it (same name, pid and host), else None."""
        child = self.launcher.children.get(info.service)
        if child is not None and child.pid == info.pid and info.host == local_host():
            return child
        return None

    def drain(self, announce: bool) -> None:
        """Takes in the liveliness changes the subscriber queued."""
        say = self.out.say if announce else (lambda *a, **k: None)
        while True:
            try:
                deleted, key = self.events.get_nowait()
            except queue.Empty:
                return
            try:
                info = protocol.LiveInfo.parse(key)
            except ValueError:
                continue
            child = self.ours(info)
            if deleted:
                self.live.pop(key, None)
                if child is not None:
                    child.ready.clear()  # until its token is back (a restart, or a reconnect to the router)
                    self.silent_until[child.name] = time.monotonic() + self.cfg.up.watchdog_s
                    say(f"{info.service} (pid {info.pid}) left the bus", "bold yellow")
                else:
                    say(f"{info.service} {info.instance} on {info.host} left the bus", "yellow")
                continue
            self.live[key] = info
            if child is None:
                say(f"{info.service} {info.instance} joined from {info.host} (pid {info.pid})", "green")
                continue
            if not child.ready.is_set():
                say(f"{info.service} (pid {info.pid}) is on the bus again", "bold green")
            child.ready.set()

    def fail(self, child: Child, why: str) -> bool:
        """Reports a child that did not come up, with its last lines; always False, so start-up ends."""
        state = (
            "still running" if child.proc is not None else f"exited with {describe_exit(child.returncode)}"
        )
        self.out.say(
            f"{child.name} did not come up: {why} ({state}, pid {child.pid}); last lines:",
            "bold red",
            child.last_lines(self.launcher.log_lines) or ("(no output)",),
        )
        self.out.say("stopping everything", "bold red")
        return False

    def report(self, event: Event) -> None:
        """Reports a launcher event; after a restart it also resets the watchdog's wait for tokens."""
        c, say, limit = event.child, self.out.say, self.launcher.restart_limit
        last = event.last_lines or ("(no output)",)
        if event.kind == "exited" and event.restart_in is not None:
            say(
                f"{c.name} (pid {c.pid}) exited with {describe_exit(event.returncode)}; restarting "
                f"(restart {c.restarts} of {limit}) in {event.restart_in:.1f} s; last lines:",
                "bold red",
                last,
            )
        elif event.kind == "gave_up":
            say(
                f"{c.name} (pid {c.pid}) exited with {describe_exit(event.returncode)} after {c.restarts} "
                f"restart(s) in a row (up.restart_limit = {limit}): giving it up, the others keep running; "
                f"last lines:",
                "bold red",
                last,
            )
        elif event.kind == "restarted":
            say(f"{c.name} restarted as pid {c.pid}", "bold yellow")
            now = time.monotonic()
            if c.name == ROUTER:  # every service reconnects now: count their silence from here
                self.silent_until = {n: now + self.cfg.up.watchdog_s for n in self.silent_until}
            else:  # a new process has its start-up time to show its token
                self.silent_until[c.name] = now + self._ready_timeout(c.name)
        elif event.kind == "stopped":
            say(f"stopped {c.name} (exit {describe_exit(event.returncode)})", "dim")
        # "exited" without a restart happens only during start-up, where fail() reports it

    def table(self):
        """A rich table of the router and every live service, marking those this `up` did not start."""
        from rich.table import Table

        table = Table(title=f"tsnav up: namespace {self.ns}")
        for col in ("service", "instance", "host", "pid", "version", "endpoint"):
            table.add_column(col, justify="right" if col == "pid" else "left")
        if self.opts.start_router:
            router = self.launcher.children[ROUTER]
            listen = "listen " + ", ".join(self.router_listen)
            table.add_row(ROUTER, "-", local_host(), str(router.pid), __version__, listen)
        for info in sorted(self.live.values(), key=lambda i: (i.service, i.instance)):
            where = ", ".join(self.connect) if self.ours(info) else "(not started by this up)"
            table.add_row(info.service, info.instance, info.host, str(info.pid), info.version, where)
        return table


def run_up(cfg, opts: UpOptions, console=None, stop: threading.Event | None = None) -> int:
    """`tsnav up`: the router, then each service as a new process; watches, restarts, stops. Exit code."""
    return Up(cfg, opts, console, stop).run()


# ------------------------------------------------------------------------------------------ down
@dataclass(frozen=True)
class DownResult:
    code: int
    message: str


def run_down(namespace: str, timeout: float = 20.0) -> DownResult:
    """Stops the `tsnav up` of a namespace on this host, through its state file."""
    path = state_path(namespace)
    state = read_state(path)
    if state is None:
        return DownResult(0, f"nothing is running in namespace {namespace} (no {path})")
    pid = state.get("pid")
    children = [
        c.get("pid") for c in (state.get("children") or {}).values() if isinstance(c, dict) and c.get("pid")
    ]
    if not is_tsnav_process(pid):
        orphans = [p for p in children if is_tsnav_process(p)]
        _kill_all(orphans)
        path.unlink(missing_ok=True)
        extra = (
            f"; stopped {len(orphans)} orphaned children ({', '.join(map(str, orphans))})" if orphans else ""
        )
        return DownResult(
            0,
            f"nothing is running in namespace {namespace}: removed a stale state file (up pid {pid} is gone){extra}",
        )
    os.kill(pid, signal.SIGTERM)
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if not pid_alive(pid):
            left = [p for p in children if is_tsnav_process(p)]
            _kill_all(left)
            path.unlink(missing_ok=True)
            return DownResult(
                0, f"stopped tsnav up (pid {pid}) and its {len(children)} children in namespace {namespace}"
            )
        time.sleep(0.05)
    with contextlib.suppress(ProcessLookupError, PermissionError):
        os.kill(pid, signal.SIGKILL)
    _kill_all(children, grace=0.0)
    path.unlink(missing_ok=True)
    return DownResult(
        1, f"tsnav up (pid {pid}) did not stop within {timeout:g} s: killed it and its children"
    )


def _kill_all(pids: list[int], grace: float = 5.0) -> None:
    pids = [p for p in pids if is_tsnav_process(p)]
    for p in pids:
        signal_group(p, signal.SIGTERM if grace > 0 else signal.SIGKILL)
    deadline = time.monotonic() + grace
    while any(pid_alive(p) for p in pids) and time.monotonic() < deadline:
        time.sleep(0.05)
    for p in pids:
        if pid_alive(p):
            signal_group(p, signal.SIGKILL)

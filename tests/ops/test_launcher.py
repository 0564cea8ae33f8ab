"""`tsnav up / down / status / config` as an operator runs them: real processes, a real Zenoh router.

The Launcher's own behaviour (prefixes, restarts, giving up, SIGKILL after the grace period, the state
file) is tested directly with tiny Python children; the commands are tested as subprocesses with a
free port, a namespace of their own and a private state folder (XDG_RUNTIME_DIR) per test.
"""

from __future__ import annotations

import contextlib
import io
import json
import os
import signal
import socket
import subprocess
import sys
import threading
import time
import uuid
from pathlib import Path

import pytest

from tsnav.ops import launcher as L
from tsnav.ops.local import free_port

PY = sys.executable


# ------------------------------------------------------------------------------------------ helpers
def clean_env(state_dir: Path) -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if not k.upper().startswith("TSNAV")}
    env.update(XDG_RUNTIME_DIR=str(state_dir), PYTHONUNBUFFERED="1", COLUMNS="200")
    return env


def bus_sets(ns: str, port: int) -> list[str]:
    ep = f"tcp/127.0.0.1:{port}"
    return [
        "--set",
        f"bus.namespace={ns}",
        "--set",
        f'bus.router_listen=["{ep}"]',
        "--set",
        f'bus.connect=["{ep}"]',
    ]


def tsnav(*args: str, env: dict, timeout: float = 60) -> subprocess.CompletedProcess:
    return subprocess.run(
        [PY, "-m", "tsnav", *args], capture_output=True, text=True, env=env, timeout=timeout
    )


class Output:
    """Collects a process's output lines on a thread; wait_for() blocks until one matches."""

    def __init__(self, stream):
        self.lines: list[str] = []
        self.cond = threading.Condition()
        self.thread = threading.Thread(target=self._read, args=(stream,), daemon=True)
        self.thread.start()

    def _read(self, stream) -> None:
        for line in stream:
            with self.cond:
                self.lines.append(line.rstrip("\n"))
                self.cond.notify_all()

    def text(self) -> str:
        with self.cond:
            return "\n".join(self.lines)

    def wait_for(self, *needles: str, timeout: float = 30.0, start: int = 0) -> int:
        """Index of the first line (from `start`) containing every needle."""
        deadline = time.monotonic() + timeout
        with self.cond:
            while True:
                for i in range(start, len(self.lines)):
                    if all(n in self.lines[i] for n in needles):
                        return i
                left = deadline - time.monotonic()
                if left <= 0:
                    raise AssertionError(
                        f"no line with {needles} in {timeout} s; output:\n" + "\n".join(self.lines)
                    )
                self.cond.wait(left)


def kill_leftovers(pids) -> None:
    for pid in pids:
        if L.is_tsnav_process(pid):
            L.signal_group(pid, signal.SIGKILL)


class UpSystem:
    """`tsnav up --only sim` in its own namespace, port and state folder."""

    def __init__(self, tmp: Path):
        self.ns = f"t{uuid.uuid4().hex[:10]}"
        self.port = free_port()
        self.endpoint = f"tcp/127.0.0.1:{self.port}"
        self.sets = bus_sets(self.ns, self.port)
        self.env = clean_env(tmp)
        self.state_file = tmp / "tsnav" / "run" / f"{self.ns}.json"
        self.seen_pids: set[int] = set()
        self.config = tmp / "lab.toml"
        self.config.write_text("[up]\nrestart_limit = 2\nwatchdog_s = 3\n")
        self.proc = subprocess.Popen(
            [
                PY,
                "-m",
                "tsnav",
                "up",
                "--only",
                "sim",
                "--workers",
                "2",
                "--config",
                str(self.config),
                *self.sets,
            ],
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
            env=self.env,
        )
        self.out = Output(self.proc.stdout)

    def state(self) -> dict:
        data = json.loads(self.state_file.read_text())
        self.seen_pids.update(c["pid"] for c in data["children"].values() if c.get("pid"))
        return data

    def sim_pid(self) -> int:
        return self.state()["children"]["sim"]["pid"]

    def status_json(self) -> list[dict]:
        out = tsnav("status", "--connect", self.endpoint, "--format", "json", *self.sets, env=self.env)
        assert out.returncode == 0, out.stderr
        return json.loads(out.stdout)

    def close(self) -> None:
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
            try:
                self.proc.wait(timeout=20)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(timeout=10)
        kill_leftovers(self.seen_pids)


@pytest.fixture(scope="module")
def system(tmp_path_factory):
    sysm = UpSystem(tmp_path_factory.mktemp("xdg"))
    try:
        sysm.out.wait_for("tsnav up: namespace", timeout=60)
        sysm.out.wait_for("service(s) up in", timeout=10)
        sysm.state()
        yield sysm
    finally:
        sysm.close()


CLIENT = r"""
import json, sys
from tsnav.kernel import bus, config, protocol
from tsnav.dataset.episodes import find_episode

ns, endpoint, mode, worker = sys.argv[1], sys.argv[2], sys.argv[3], int(sys.argv[4])
cfg = config.load(None, [f"bus.namespace={ns}", f'bus.connect=["{endpoint}"]', f"bus.mode={mode}"], env={})
e = find_episode("val_unseen:0")
episode = {"episode_id": e.episode_id, "scene": e.scene, "start_position": list(e.start_position),
           "start_heading": e.start_heading}
with bus.open_session(cfg.bus, listen=[]) as s:
    key = lambda op: protocol.sim_key(ns, worker, op)
    reset = bus.request(s, key("reset"), 60, episode=episode, panorama=False)
    act = bus.request(s, key("act"), 30, action="MOVE_FORWARD", panorama=False)
    obs = bus.request(s, key("observe"), 30)
    print(json.dumps({"episode": e.episode_id, "start": list(e.start_position),
                      "reset": reset["pose"], "reset_episode": reset["episode_id"], "act": act["pose"],
                      "step": act["step"], "views": obs["panorama"]["views"],
                      "depth_shape": list(obs["panorama"]["depth_mm"].shape)}))
"""


def run_client(ns: str, endpoint: str, env: dict, mode: str = "client", worker: int = 0) -> dict:
    out = subprocess.run(
        [PY, "-c", CLIENT, ns, endpoint, mode, str(worker)],
        capture_output=True,
        text=True,
        env=env,
        timeout=90,
    )
    assert out.returncode == 0, out.stderr
    return json.loads(out.stdout.strip().splitlines()[-1])


# ------------------------------------------------------------------------------------------ Launcher
def test_launcher_prefixes_lines_restarts_then_gives_up():
    lines, events = [], []
    launcher = L.Launcher(
        restart_limit=2,
        on_line=lambda child, line: lines.append((child.name, line)),
        on_event=events.append,
        backoff_s=0.05,
    )
    code = "import sys; print('out line'); print('boom', file=sys.stderr); sys.exit(3)"
    launcher.start(L.ChildSpec("crashy", [PY, "-c", code]))
    deadline = time.monotonic() + 20
    while launcher.alive() and time.monotonic() < deadline:
        launcher.poll()
        time.sleep(0.02)
    kinds = [e.kind for e in events]
    assert kinds == ["started", "exited", "restarted", "exited", "restarted", "gave_up"], kinds
    exits = [e for e in events if e.kind in ("exited", "gave_up")]
    assert all(e.returncode == 3 and "boom" in e.last_lines and "out line" in e.last_lines for e in exits)
    assert exits[0].restart_in == pytest.approx(0.05) and exits[1].restart_in == pytest.approx(0.1)
    child = launcher.children["crashy"]
    assert child.given_up and child.total_restarts == 2 and child.status == "given up"
    assert lines.count(("crashy", "boom")) == 3  # stdout and stderr both pumped, each run


def test_launcher_stop_escalates_to_sigkill_after_the_grace_period():
    ready = threading.Event()
    launcher = L.Launcher(on_line=lambda c, line: line == "ready" and ready.set())
    stubborn = (
        "import signal, time; signal.signal(signal.SIGTERM, signal.SIG_IGN); print('ready'); time.sleep(60)"
    )
    launcher.start(L.ChildSpec("stubborn", [PY, "-c", stubborn]))
    launcher.start(L.ChildSpec("polite", [PY, "-c", "import time; time.sleep(60)"], stop_last=True))
    assert ready.wait(10)
    t0 = time.monotonic()
    launcher.stop(grace_s=0.5)
    assert time.monotonic() - t0 < 5
    assert launcher.children["stubborn"].returncode == -signal.SIGKILL
    assert launcher.children["polite"].returncode == -signal.SIGTERM
    assert not launcher.alive()


def test_state_file_helpers_and_endpoints(tmp_path):
    env = {"XDG_RUNTIME_DIR": str(tmp_path)}
    assert L.state_path("lab", env) == tmp_path / "tsnav" / "run" / "lab.json"
    assert L.state_path("lab", {}) == Path.home() / ".cache" / "tsnav" / "run" / "lab.json"
    p = tmp_path / "s.json"
    assert L.read_state(p) is None
    L.write_state(p, {"pid": 1})
    assert L.read_state(p) == {"pid": 1}
    p.write_text("{half")
    assert L.read_state(p) == {}
    assert L.local_endpoints(["tcp/0.0.0.0:7447"]) == ["tcp/127.0.0.1:7447"]
    assert L.local_endpoints(["tcp/192.0.2.10:7447", "tcp/127.0.0.1:7447"]) == ["tcp/127.0.0.1:7447"]
    assert [L.format_age(s) for s in (5, 185, 7500, 90000)] == ["5s", "3m 05s", "2h 05m", "1d 01h"]
    assert L.describe_exit(-9) == "code -9 (SIGKILL)"


def test_down_with_nothing_running_and_with_a_stale_state_file(tmp_path):
    env = clean_env(tmp_path)
    out = tsnav("down", "--set", "bus.namespace=idle", env=env)
    assert out.returncode == 0 and "nothing is running" in out.stdout
    dead = subprocess.Popen([PY, "-c", "pass"])
    dead.wait()
    stale = tmp_path / "tsnav" / "run" / "idle.json"
    L.write_state(stale, {"pid": dead.pid, "namespace": "idle", "children": {}})
    out = tsnav("down", "--set", "bus.namespace=idle", env=env)
    assert out.returncode == 0 and "stale state file" in out.stdout, out.stdout
    assert not stale.exists()


def test_a_child_that_never_comes_up_is_reported_and_everything_stops(tmp_path, monkeypatch):
    """In-process `up` whose sim is replaced by a command that dies at once."""
    from rich.console import Console

    from tsnav.kernel.config import load

    monkeypatch.setenv("XDG_RUNTIME_DIR", str(tmp_path))
    monkeypatch.setattr(
        L,
        "service_argv",
        lambda name, *a, **k: [PY, "-c", "import sys; print('no GPU on this host'); sys.exit(4)"],
    )
    ns, port = f"t{uuid.uuid4().hex[:10]}", free_port()
    cfg = load(None, [s for s in bus_sets(ns, port) if s != "--set"], env={})
    buf = io.StringIO()
    sets = [s for s in bus_sets(ns, port) if s != "--set"]
    up = L.Up(cfg, L.UpOptions(services=["sim"], overrides=sets), console=Console(file=buf, width=200))
    try:
        assert up.run() == 1
    finally:
        kill_leftovers([c.pid for c in up.launcher.children.values()])
    text = buf.getvalue()
    assert "sim did not come up: it exited before its liveliness token appeared (exited with code 4" in text
    assert "no GPU on this host" in text and "stopped router" in text
    assert not any(L.pid_alive(c.pid) for c in up.launcher.children.values())
    assert not L.state_path(ns).exists()


def test_a_router_that_cannot_listen_is_reported(tmp_path):
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        port = taken.getsockname()[1]
        ns = f"t{uuid.uuid4().hex[:10]}"
        out = tsnav("up", "--only", "sim", *bus_sets(ns, port), env=clean_env(tmp_path), timeout=60)
    assert out.returncode == 1
    assert "router did not come up: it exited (exited with code 1" in out.stdout, out.stdout
    assert "cannot listen on" in out.stdout and "[sim]" not in out.stdout
    assert not (tmp_path / "tsnav" / "run" / f"{ns}.json").exists()


# ------------------------------------------------------------------------------------------ commands
def test_config_show_prints_the_effective_toml(tmp_path):
    env = clean_env(tmp_path)
    out = tsnav("config", "show", "--set", "sim.workers=3", env=env)
    assert out.returncode == 0, out.stderr
    assert "workers = 3" in out.stdout and "[bus]" in out.stdout and "# " in out.stdout
    env["TSNAV__SIM__WORKERS"] = "5"
    assert "workers = 5" in tsnav("config", "show", env=env).stdout
    assert "workers = 1" in tsnav("config", "show", "--defaults", env=env).stdout


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (("up", "--only", "nosuch"), "unknown service 'nosuch'; known services:"),
        (("up", "--config", "BAD"), "is not valid TOML"),
        (("config", "show", "--config", "BAD"), "is not valid TOML"),
        (("up", "--config", "UNKNOWN"), "unknown key 'colour'"),
        (("status", "--config", "missing.toml"), "cannot read config file"),
        (("serve", "nosuch"), "unknown service 'nosuch'"),
        (("up", "--secure", "--no-router"), "cannot go with --no-router"),
        (("up", "--secure", "--set", 'bus.router_listen=["udp/127.0.0.1:7447"]'), "not 'udp/127.0.0.1:7447'"),
    ],
)
def test_user_mistakes_are_one_line_errors(args, message, tmp_path):
    (tmp_path / "bad.toml").write_text("[bus\nnamespace = 1\n")
    (tmp_path / "unknown.toml").write_text('[bus]\ncolour = "red"\n')
    args = [
        {"BAD": str(tmp_path / "bad.toml"), "UNKNOWN": str(tmp_path / "unknown.toml")}.get(a, a) for a in args
    ]
    out = tsnav(*args, env=clean_env(tmp_path), timeout=30)
    assert out.returncode == 2, (out.stdout, out.stderr)
    assert message in out.stderr and "Traceback" not in out.stderr
    assert len(out.stderr.strip().splitlines()) == 1, out.stderr


def test_status_with_nothing_running_says_none_are_alive(tmp_path):
    out = tsnav(
        "status",
        "--connect",
        f"tcp/127.0.0.1:{free_port()}",
        "--set",
        "bus.namespace=quiet",
        env=clean_env(tmp_path),
    )
    assert out.returncode == 1
    assert "no services are alive in namespace quiet" in out.stdout and "Traceback" not in out.stderr


def test_help_has_examples(tmp_path):
    for cmd in ("up", "down", "serve", "status"):
        out = tsnav(cmd, "--help", env=clean_env(tmp_path))
        assert out.returncode == 0 and "Example" in out.stdout, cmd


# ------------------------------------------------------------------------------------------ a running system
@pytest.mark.slow
def test_up_prints_what_runs_where_and_prefixed_logs(system):
    text = system.out.text()
    assert "[router]" in text and "router listening on" in text
    system.out.wait_for("[sim]", "serving in namespace", system.ns)
    table = system.out.wait_for("│ sim")
    assert system.endpoint in system.out.lines[table]
    state = system.state()
    assert state["pid"] == system.proc.pid and state["namespace"] == system.ns
    assert state["router"]["listen"] == [system.endpoint]
    assert set(state["children"]) == {"router", "sim"}
    sim_argv = state["children"]["sim"]["argv"]  # the config file, overrides and --workers passed on
    assert sim_argv[1:3] == ["-m", "tsnav.services.sim"] and sim_argv[-2:] == ["--workers", "2"]
    assert sim_argv[sim_argv.index("--config") + 1] == str(system.config)
    assert f"bus.namespace={system.ns}" in sim_argv
    assert all(L.pid_alive(c["pid"]) for c in state["children"].values())


@pytest.mark.slow
def test_a_second_up_in_the_same_namespace_is_refused(system):
    out = tsnav("up", "--only", "sim", *system.sets, env=system.env, timeout=30)
    assert out.returncode == 2 and "already running" in out.stderr


@pytest.mark.slow
def test_status_from_another_process_lists_the_sim(system):
    rows = system.status_json()
    assert [r["service"] for r in rows] == ["sim"]
    assert rows[0]["pid"] == system.sim_pid() and rows[0]["host"] == L.local_host()
    table = tsnav("status", "--connect", system.endpoint, *system.sets, env=system.env)
    assert table.returncode == 0 and "sim" in table.stdout and str(system.sim_pid()) in table.stdout


@pytest.mark.slow
def test_reset_act_observe_through_the_router(system):
    got = run_client(system.ns, system.endpoint, system.env, worker=1)  # the second of --workers 2
    assert got["reset_episode"] == got["episode"]
    assert got["reset"]["x"] == pytest.approx(got["start"][0], abs=1e-3)
    assert got["step"] == 1 and got["views"] == 12 and got["depth_shape"][0] == 12


@pytest.mark.slow
def test_a_killed_sim_is_noticed_reported_and_restarted(system):
    import zenoh

    from tsnav.kernel import protocol
    from tsnav.kernel.bus import open_session
    from tsnav.kernel.config import load

    old = system.sim_pid()
    cfg = load(None, [s for s in system.sets if s != "--set"], env={})
    changes: list[tuple[bool, protocol.LiveInfo]] = []
    seen = threading.Condition()

    def on_sample(sample):  # never block in a Zenoh callback: just record
        with seen:
            changes.append(
                (sample.kind == zenoh.SampleKind.DELETE, protocol.LiveInfo.parse(str(sample.key_expr)))
            )
            seen.notify_all()

    def wait(pred, timeout=30):
        with seen:
            assert seen.wait_for(lambda: any(pred(d, i) for d, i in changes), timeout), changes

    mark = len(system.out.lines)
    with open_session(cfg.bus, mode="client", listen=[]) as session:
        sub = session.liveliness().declare_subscriber(
            protocol.live_selector(system.ns), on_sample, history=True
        )
        wait(lambda d, i: not d and i.pid == old)
        os.kill(old, signal.SIGKILL)
        wait(lambda d, i: d and i.pid == old)  # the DELETE of the killed sim's token
        wait(lambda d, i: not d and i.service == "sim" and i.pid != old)  # the restarted sim
        sub.undeclare()
    system.out.wait_for(f"sim (pid {old}) exited with code -9 (SIGKILL)", "restart 1 of 2", start=mark)
    system.out.wait_for("is on the bus again", start=mark)
    new = next(i.pid for d, i in changes if not d and i.pid != old)
    system.out.wait_for(f"sim (pid {new}) is on the bus again", start=mark)
    deadline = time.monotonic() + 10
    while system.sim_pid() != new and time.monotonic() < deadline:
        time.sleep(0.1)
    assert system.sim_pid() == new
    assert [r["pid"] for r in system.status_json()] == [new]


@pytest.mark.slow
def test_a_frozen_sim_is_killed_by_the_watchdog_and_restarted(system):
    old = system.sim_pid()
    mark = len(system.out.lines)
    os.kill(old, signal.SIGSTOP)  # alive, but silent: its Zenoh lease lapses and its token goes
    try:
        system.out.wait_for(f"sim (pid {old}) left the bus", timeout=40, start=mark)
        system.out.wait_for(f"sim (pid {old}) has had no liveliness token for 3 s", timeout=20, start=mark)
        system.out.wait_for(f"sim (pid {old}) exited with code -9 (SIGKILL)", timeout=20, start=mark)
        system.out.wait_for("is on the bus again", timeout=60, start=mark)
    finally:
        with contextlib.suppress(ProcessLookupError):
            os.kill(old, signal.SIGCONT)
    deadline = time.monotonic() + 10
    while system.sim_pid() == old and time.monotonic() < deadline:
        time.sleep(0.1)
    assert system.sim_pid() != old and not L.pid_alive(old)
    got = run_client(system.ns, system.endpoint, system.env)  # and it serves again
    assert got["reset_episode"] == got["episode"]


@pytest.mark.slow
def test_ctrl_c_stops_up_and_its_children(tmp_path):
    other = UpSystem(tmp_path)
    try:
        other.out.wait_for("service(s) up in", timeout=60)
        pids = [c["pid"] for c in other.state()["children"].values()]
        other.proc.send_signal(signal.SIGINT)
        assert other.proc.wait(timeout=30) == 0
        assert not any(L.pid_alive(p) for p in pids) and not other.state_file.exists()
    finally:
        other.close()


@pytest.mark.slow
def test_down_stops_everything(system):
    state = system.state()
    pids = [c["pid"] for c in state["children"].values()]
    out = tsnav("down", *system.sets, env=system.env, timeout=60)
    assert out.returncode == 0 and "stopped tsnav up" in out.stdout, out.stdout
    assert system.proc.wait(timeout=20) == 0
    assert not system.state_file.exists()
    assert not any(L.pid_alive(p) for p in pids)
    system.out.wait_for("stopped sim")
    system.out.wait_for("stopped router")
    after = tsnav("status", "--connect", system.endpoint, *system.sets, env=system.env)
    assert f"no services are alive in namespace {system.ns}" in after.stdout
    again = tsnav("down", *system.sets, env=system.env)
    assert again.returncode == 0 and "nothing is running" in again.stdout

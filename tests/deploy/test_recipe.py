"""deploy/README.md's multi-host recipe, run as it is written there, across simulated hosts (network
namespaces from `tsnav.ops.netns`, each reaching this machine over its own veth link only).

This machine is the router-and-sim host (`tsnav up --config deploy/tsnav-router-sim.toml`); the
reasoners host runs `tsnav up --config deploy/tsnav-reasoners.toml --no-router`, the perception host
`tsnav serve perception --config deploy/tsnav-perception.toml`; from the operator host `tsnav status
--connect`, `tsnav tap KEYEXPR --connect` (nothing else: no bus.mode) and `tsnav eval --config
deploy/tsnav-operator.toml --connect` see and use the system, and an `eval --connect` to an address
nobody listens on fails. Only the placeholder addresses, the namespace and the sim's worker count are
overridden, with the flags the README names, so the recipe stays true.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
import uuid
from pathlib import Path

import pytest

from tsnav.ops import local, netns

pytestmark = [
    pytest.mark.slow,
    pytest.mark.skipif(not netns.available(), reason="network namespaces need root and iproute2"),
]
PY = sys.executable
DEPLOY = Path(__file__).resolve().parents[2] / "deploy"
SERVICES = {"sim", "perception", "planner", "judge"}


@pytest.fixture
def hosts():
    """The reasoners, perception and operator hosts; this machine is the router's."""
    with netns.hosts(("reasoners", "perception", "operator")) as made:
        yield made


def test_the_multi_host_recipe_runs_as_the_readme_says(hosts, tmp_path):
    port, ns = local.free_port(), f"recipe{uuid.uuid4().hex[:6]}"
    op = hosts["operator"]
    router = f"tcp/{op.gateway}:{port}"  # the router's address, as the operator host reaches it
    logs = tmp_path / "logs"
    logs.mkdir()
    procs: dict[str, subprocess.Popen] = {}
    state_dirs: set[Path] = set()
    up_children: list[int] = []  # the services each `up` started, should one have to be killed

    def env(host: str) -> dict[str, str]:  # each host its own runtime folder (up's state file)
        out = {k: v for k, v in os.environ.items() if not k.upper().startswith("TSNAV")}
        run = tmp_path / "xdg" / host
        run.mkdir(parents=True, exist_ok=True)
        state_dirs.add(run / "tsnav" / "run")
        out.update(XDG_RUNTIME_DIR=str(run), PYTHONUNBUFFERED="1", COLUMNS="200")
        out.setdefault("MUJOCO_GL", "egl")
        return out

    def spawn(name: str, args: list[str], host: netns.Host | None = None) -> subprocess.Popen:
        prefix = host.prefix() if host else []
        out = (logs / f"{name}.log").open("w")
        proc = subprocess.Popen(
            [*prefix, PY, "-m", "tsnav", *args],
            env=env(host.name if host else "router-sim"),
            stdout=out,
            stderr=subprocess.STDOUT if name != "tap" else (logs / "tap.err").open("w"),
        )
        procs[name] = proc
        return proc

    def config(role: str, *command: str) -> list[str]:  # a command with its role's file, in this namespace
        return [*command, "--config", str(DEPLOY / f"tsnav-{role}.toml"), "--set", f"bus.namespace={ns}"]

    def operator(args: list[str], timeout: float) -> subprocess.CompletedProcess:
        cmd = [*op.prefix(), PY, "-m", "tsnav", *args]
        return subprocess.run(cmd, env=env("operator"), capture_output=True, text=True, timeout=timeout)

    try:
        # the router-and-sim host: its router listens on its address on every link, and on loopback
        listen = [f"tcp/{h.gateway}:{port}" for h in hosts.values()] + [f"tcp/127.0.0.1:{port}"]
        spawn(
            "router-sim",
            [
                *config("router-sim", "up"),
                "--workers",
                "2",
                "--set",
                f"bus.router_listen={json.dumps(listen)}",
            ],
        )
        local.wait_for_line(logs / "router-sim.log", "router listening", 60)
        reasoners, perception = hosts["reasoners"], hosts["perception"]
        spawn(
            "reasoners",
            [
                *config("reasoners", "up"),
                "--no-router",
                "--set",
                f'bus.connect=["tcp/{reasoners.gateway}:{port}"]',
            ],
            reasoners,
        )
        spawn(
            "perception",
            [*config("perception", "serve", "perception"), "--connect", f"tcp/{perception.gateway}:{port}"],
            perception,
        )

        # (a) the operator's status sees every service, the perception host's process among them
        due, rows = time.monotonic() + 90, []
        while time.monotonic() < due:
            listed = operator(["status", "--connect", router, "--namespace", ns, "--format", "json"], 60)
            assert listed.returncode == 0, listed.stderr + _tail(logs)
            rows = json.loads(listed.stdout)
            if {r["service"] for r in rows} >= SERVICES:
                break
            assert all(p.poll() is None for p in procs.values()), _tail(logs)
            time.sleep(1.0)
        assert {r["service"] for r in rows} >= SERVICES, (rows, _tail(logs))
        assert procs["perception"].pid in {r["pid"] for r in rows if r["service"] == "perception"}
        for path in state_dirs:  # up's children, for the clean-up should an up not stop them itself
            for state in path.glob("*.json"):
                children = json.loads(state.read_text()).get("children", {}).values()
                up_children.extend(c["pid"] for c in children if c.get("pid"))

        # (b) a tap on the operator host, given nothing but --connect, while (c) an evaluation runs there
        tap = spawn("tap", ["tap", f"tsnav/{ns}/**", "--connect", router, "--format", "json"], op)
        local.wait_for_line(logs / "tap.err", "tapping", 30)
        out = tmp_path / "run"
        evaluation = operator(
            [
                *config("operator", "eval"),
                "--connect",
                router,
                "--split",
                "val_seen",
                "--episodes",
                "2",
                "--out",
                str(out),
            ],
            150,
        )
        time.sleep(1.0)  # the last publications on their way
        tap.send_signal(signal.SIGINT)
        tap.wait(15)
        assert evaluation.returncode == 0, evaluation.stdout[-2000:] + evaluation.stderr[-2000:] + _tail(logs)
        assert "using the running tsnav system" in evaluation.stdout, evaluation.stdout[-2000:]
        stats = json.loads((out / "stats.json").read_text())
        assert stats["episodes"] == 2 and stats["errors"] == 0, stats
        records = [json.loads(line) for line in (out / "episodes.jsonl").read_text().splitlines() if line]
        assert {r["worker"] for r in records} == {0, 1}  # --parallel left out: every sim worker
        keys = [json.loads(line)["key"] for line in (logs / "tap.log").read_text().splitlines() if line]
        parts = [k.split("/") for k in keys]
        assert any(p[2:3] == ["sim"] and p[-1] == "pose" for p in parts), sorted(set(keys))
        assert any(p[2:3] == ["sim"] and p[-1] == "panorama" for p in parts), sorted(set(keys))
        assert any(p[2:3] == ["episode"] and p[-1] == "events" for p in parts), sorted(set(keys))

        # (d) a named router that does not answer: an error, no system started here, no run folder left
        nobody = f"tcp/{op.gateway}:{local.free_port()}"
        missing = tmp_path / "nowhere"
        refused = operator(
            [
                *config("operator", "eval"),
                "--connect",
                nobody,
                "--split",
                "val_seen",
                "--episodes",
                "1",
                "--out",
                str(missing),
            ],
            90,
        )
        assert refused.returncode == 2, refused.stdout + refused.stderr
        assert f"no tsnav router answers at {nobody}" in refused.stderr.replace("\n", " ")
        assert "Traceback" not in refused.stderr
        assert not (missing / "run.json").exists() and not missing.exists()
    finally:
        for name in ("tap", "perception", "reasoners", "router-sim"):  # services first, router last
            if name in procs and procs[name].poll() is None:
                procs[name].terminate()
        killed = False
        for proc in procs.values():
            try:
                proc.wait(30)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait(10)
                killed = True
        for pid in up_children if killed else ():  # an up killed before it could stop its children
            if "tsnav" in _cmdline(pid):
                os.kill(pid, signal.SIGKILL)


def _cmdline(pid: int) -> str:
    try:
        return Path(f"/proc/{pid}/cmdline").read_bytes().decode(errors="replace")
    except OSError:
        return ""


def _tail(logs: Path) -> str:
    return "\n" + "\n".join(f"{f.name}: {f.read_text()[-800:]}" for f in sorted(logs.glob("*.log")))

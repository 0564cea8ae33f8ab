"""Capacity across hosts: two sim hosts and two perception hosts as network namespaces this test makes
(each its own network stack, linked to this one by a veth pair), the router, planner, judge and the
evaluation here. The sims' workers get ids unique across the hosts, one evaluation runs on all of
them, and both perception instances serve its requests."""

from __future__ import annotations

import os
import subprocess
import sys
import time
import uuid
from pathlib import Path

import pytest

from tsnav.dataset.episodes import load_split
from tsnav.evaluation.evaluate import RunFolder, evaluate
from tsnav.kernel import protocol
from tsnav.kernel.bus import gather
from tsnav.kernel.config import load
from tsnav.navigator.config import NavConfig
from tsnav.ops import local, netns
from tsnav.ops.run_system import system_for_run

pytestmark = [
    pytest.mark.slow,
    pytest.mark.skipif(not netns.available(), reason="network namespaces need root and iproute2"),
]
PY = sys.executable


@pytest.fixture
def hosts():
    """Two simulated hosts, a and b, each reaching this one over its own veth link."""
    with netns.hosts(("a", "b")) as made:
        yield made


def test_two_sim_hosts_and_two_perception_hosts_serve_one_evaluation(hosts, tmp_path):
    port, ns = local.free_port(), f"hosts{uuid.uuid4().hex[:6]}"
    env = {k: v for k, v in os.environ.items() if not k.upper().startswith("TSNAV")}
    env.update(TSNAV__BUS__NAMESPACE=ns, MUJOCO_GL=env.get("MUJOCO_GL", "egl"))
    procs: list[subprocess.Popen] = []
    logs = tmp_path / "logs"
    logs.mkdir()

    def spawn(name: str, args: list[str], host: netns.Host | None = None) -> None:
        prefix = host.prefix() if host else []
        out = (logs / f"{name}.log").open("w")
        procs.append(subprocess.Popen([*prefix, PY, *args], env=env, stdout=out, stderr=subprocess.STDOUT))

    try:
        spawn("router", ["-m", "tsnav.kernel.router", "--listen", f"tcp/0.0.0.0:{port}"])
        local.wait_for_line(logs / "router.log", "router listening")
        here = f"tcp/127.0.0.1:{port}"
        for name, host in hosts.items():  # each host reaches the router over its own link
            there = ["--connect", f"tcp/{host.gateway}:{port}", "--set", "bus.mode=client"]
            spawn(f"sim-{name}", ["-m", "tsnav.services.sim", "--workers", "2", *there], host)
            spawn(f"perception-{name}", ["-m", "tsnav.services.perception", *there], host)
        for name in ("planner", "judge"):
            spawn(name, ["-m", f"tsnav.services.{name}", "--connect", here])
        cfg = load(flags={"bus.connect": (here,), "bus.namespace": ns}, env={})
        episodes = load_split("val_unseen")[:4]
        run = {"split": "val_unseen", "episodes": [e.episode_id for e in episodes]}
        with system_for_run(cfg, None, lambda _: None, required=True) as client:
            assert not client.wait_for(["sim", "perception", "planner", "judge"], 60), _tail(logs)
            ids = client.workers(timeout=10)
            assert ids == [0, 1, 2, 3], (ids, _tail(logs))
            owners = {w: gather(client.session, protocol.sim_key(ns, w, "info"), 5.0) for w in ids}
            assert all(len(o) == 1 for o in owners.values()), owners  # each worker served once
            assert len({o[0]["instance"] for o in owners.values()}) == 2  # two on each sim host
            # each sim names its own host, a perception's too: what the client asks near a worker
            sim_hosts = {o[0]["host"] for o in owners.values()}
            assert len(sim_hosts) == 2 and sim_hosts == {client.worker_host(w) for w in ids}
            due = time.monotonic() + 60
            while len(client._live["perception"]) < 2 and time.monotonic() < due:  # one may still load
                time.sleep(0.2)
            assert len(client._live["perception"]) == 2, _tail(logs)
            perception_hosts = {protocol.LiveInfo.parse(k).host for k in client._live["perception"]}
            assert perception_hosts == sim_hosts
            folder = RunFolder(tmp_path / "run", run, False)
            stats = evaluate(client, episodes, folder, NavConfig(max_steps=3), workers=ids)
        assert stats["episodes"] == 4 and stats["errors"] == 0, _tail(logs)
        ran_on = {r["worker"] for r in folder.records.values()}
        by_sim = {w: owners[w][0]["instance"] for w in ran_on}
        assert len(set(by_sim.values())) == 2, by_sim  # both sim hosts ran episodes
    finally:
        local.stop_processes(procs)


def _tail(logs: Path) -> str:
    return "\n".join(f"{f.name}: {f.read_text()[-600:]}" for f in sorted(logs.glob("*.log")))

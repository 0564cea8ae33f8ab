"""`tsnav bench dashboard`: what watching costs. The same episodes are evaluated through a local system
without a dashboard and with one (and a page reading its pushes and pictures, as a browser does),
alternately; reported are the dashboard's own CPU time against the evaluation's wall time and the
whole system's CPU time, the evaluation's wall time with it against without, and how many panoramas
it drew or dropped (it draws the newest only, at `dashboard.frame_hz`).
"""

from __future__ import annotations

import os
import subprocess
import sys
import tempfile
import threading
import time
import urllib.request
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from tsnav.dataset.episodes import find_episode
from tsnav.evaluation.evaluate import RunFolder, evaluate, run_manifest
from tsnav.kernel.config import load
from tsnav.navigator.client import SystemClient
from tsnav.ops import local

SERVICES = [("sim", []), ("perception", []), ("planner", []), ("judge", [])]
TICKS = os.sysconf("SC_CLK_TCK")


def cpu_s(pid: int) -> float:
    """User + system CPU seconds a process (its threads included) has used, from /proc."""
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / TICKS


class _Page:
    """A page's traffic: the server-sent stream read to the end, and a picture fetched per push."""

    def __init__(self, port: int):
        self.url, self.pushes, self.pictures = f"http://127.0.0.1:{port}", 0, 0
        self.stop = threading.Event()
        self.thread = threading.Thread(target=self._read, daemon=True)
        self.thread.start()

    def _read(self) -> None:
        import json

        with urllib.request.urlopen(f"{self.url}/stream", timeout=30) as stream:
            for line in stream:
                if self.stop.is_set():
                    return
                if line.startswith(b"data: "):
                    self.pushes += 1
                    for eid, snap in json.loads(line[6:]).get("episodes", {}).items():
                        if snap.get("picture"):
                            try:
                                urllib.request.urlopen(f"{self.url}/frame/{eid}.jpg", timeout=5).read()
                                self.pictures += 1
                            except OSError:
                                pass


def _evaluate(system, episodes, out: Path) -> float:
    """Wall seconds of an evaluation of `episodes` through `system` (events and progress published)."""
    cfg = load(env={})
    client = SystemClient(system.session, system.namespace, 60.0)
    folder = RunFolder(out, run_manifest("val_seen", episodes, cfg, "three-step"), False)
    t0 = time.perf_counter()
    evaluate(client, episodes, folder, cfg.nav, publish=client.publish, announce=client.announce)
    return time.perf_counter() - t0


def _system_cpu(system) -> float:
    return sum(cpu_s(p.pid) for p in system.procs.values() if p.poll() is None) + sum(os.times()[:2])


def run_dashboard_bench(episodes: int = 4, rounds: int = 2, progress=lambda _: None) -> dict[str, Any]:
    """`rounds` of (without, with) over the first `episodes` of val_seen; the figures as a dict. The
    dashboard is started afresh for each run with it, and stopped for each without (a stopped process
    would hold up the sim's blocking publications, so it is not merely paused)."""
    eps = [find_episode(f"val_seen:{i}") for i in range(episodes)]
    runs: dict[str, list[dict[str, float]]] = {"without": [], "with": []}
    with tempfile.TemporaryDirectory() as tmp, local.running(SERVICES, "benchdash") as system:
        for k in range(rounds):
            for mode in ("without", "with"):
                progress(f"round {k + 1}/{rounds}, {mode} the dashboard")
                out = Path(tmp) / f"{mode}{k}"
                if mode == "without":
                    s0 = _system_cpu(system)
                    wall = _evaluate(system, eps, out)
                    runs[mode].append({"wall_s": wall, "system_cpu_s": _system_cpu(system) - s0})
                    continue
                with _dashboard(system) as (dash, port):
                    page = _Page(port)
                    d0, s0 = cpu_s(dash.pid), _system_cpu(system)
                    wall = _evaluate(system, eps, out)
                    used = cpu_s(dash.pid) - d0
                    page.stop.set()
                    frames = _state(port)["frames"]
                    runs[mode].append(
                        {
                            "wall_s": wall,
                            "dashboard_cpu_s": used,
                            "system_cpu_s": _system_cpu(system) - s0,
                            "pictures_drawn": frames["drawn"],
                            "panoramas_dropped": frames["dropped"],
                            "page_pushes": page.pushes,
                            "page_pictures": page.pictures,
                        }
                    )
    w, d = runs["without"], runs["with"]
    wall_with = sum(r["wall_s"] for r in d)
    dash_cpu = sum(r["dashboard_cpu_s"] for r in d)
    return {
        "episodes": episodes,
        "rounds": rounds,
        "runs": runs,
        "dashboard_cpu_share_of_a_core": dash_cpu / wall_with,
        "dashboard_cpu_share_of_system": dash_cpu / (sum(r["system_cpu_s"] for r in d) + dash_cpu),
        "eval_wall_with_over_without": wall_with / sum(r["wall_s"] for r in w),
        "pictures_drawn": sum(r["pictures_drawn"] for r in d),
        "panoramas_dropped": sum(r["panoramas_dropped"] for r in d),
        "page_pushes": sum(r["page_pushes"] for r in d),
    }


@contextmanager
def _dashboard(system):
    """A dashboard process on the system, answering on a free port; stopped afterwards."""
    port = local.free_port()
    dash = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "tsnav.services.dashboard",
            "--connect",
            system.endpoint,
            "--set",
            f"dashboard.port={port}",
        ],
        env=system.env,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    try:
        _wait_for(port)
        yield dash, port
    finally:
        dash.terminate()
        dash.wait(10)


def _wait_for(port: int, timeout: float = 30.0) -> None:
    deadline = time.time() + timeout
    while time.time() < deadline:
        try:
            _state(port)
            return
        except OSError:
            time.sleep(0.3)
    raise RuntimeError(f"the dashboard did not answer on port {port} within {timeout:.0f} s")


def _state(port: int) -> dict[str, Any]:
    import json

    with urllib.request.urlopen(f"http://127.0.0.1:{port}/state", timeout=5) as r:
        return json.loads(r.read())

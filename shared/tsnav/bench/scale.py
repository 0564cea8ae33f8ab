"""`tsnav bench scale`: episodes per minute against the number of sim workers, with the ideal line.

The same val_seen episodes (the first N, the `rules` reasoner, decisions capped) are evaluated through
the real system at each point, as `tsnav eval` runs them (`evaluate(..., workers=ids)`), and each
point's episodes per minute is set against the ideal: n workers × the rate measured with one worker in
the same run.

- **One host**: a local system (`tsnav.ops.local`: router, one sim with as many workers as the largest
  point, one perception, planner and judge, each its own process over Zenoh, as `tsnav up --workers n`
  starts them); each point uses the first n of the sim's workers. Two more points run two workers
  with two perception instances (one serves one request at a time), from one sim and from two sims
  of one worker each (a sim's workers are threads of one process), to tell which of the host's cores,
  its one perception or its one sim process stops the curve.
- **Two simulated hosts** (`tsnav.ops.netns`, needs root): two network namespaces, each running a sim
  with one worker and a perception, peers of each other on the host's loopback, joined over the
  host's veth link to a router in this namespace, where the planner, the judge and the evaluation
  run. Three points on the one pair of hosts, in turn: the links as they are, then shaped to a thin
  rate (a token-bucket filter) with perception fetching each panorama from its sim (the default,
  nav.perception_fetches), and shaped with the navigator carrying every panorama instead. Each
  worker's perception requests go to the perception on its own host (the client asks near the sim
  worker's host, which each sim names in its `info`), so a fetched panorama stays on the host while a
  carried one crosses its link twice; the bytes that crossed the
  hosts' links are counted from their interfaces. The router uses no shared memory, so that what
  crosses a link is bytes, as between real hosts (a host's own peers keep it).

Each point also says the CPU seconds the system's processes and the evaluation used, per wall second
(`cores_busy`). Every simulated host shares this machine's cores, so on a machine with few cores the
measured curve flattens once they are busy: the ideal line is what workers with cores of their own
would give (the result's `note` says so).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
import time
import uuid
from collections.abc import Callable, Iterator, Sequence
from contextlib import ExitStack, contextmanager
from dataclasses import replace
from pathlib import Path
from typing import Any

from tsnav.bench.dashboard import cpu_s
from tsnav.dataset.episodes import Episode, load_split
from tsnav.evaluation.evaluate import REQUIRED, RunFolder, evaluate, preflight, run_manifest, stage_backends
from tsnav.kernel import protocol
from tsnav.kernel.bus import open_session
from tsnav.kernel.config import TsnavConfig, load
from tsnav.navigator.client import SystemClient
from tsnav.navigator.config import NavConfig
from tsnav.ops import local, netns

SPLIT = "val_seen"
NO_SHM = ["--set", "bus.shared_memory=false"]
READY_S = 90.0  # how long a system's services (perception loads its models) may take to come up


def figures(points: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Each measured point with its episodes per minute, the ideal line's value at its number of
    workers (workers × the episodes per minute of the one-worker, one-host point) and its efficiency
    (measured / ideal); a skipped point (`skipped`: why) as it is. ValueError without a one-worker
    point to draw the ideal line from."""
    base = next((p for p in points if not p.get("skipped") and p["workers"] == 1 and p["hosts"] == 1), None)
    if base is None or base["episodes"] <= 0 or base["wall_s"] <= 0:
        raise ValueError("the ideal line needs a measured one-worker point with episodes")
    one = 60.0 * base["episodes"] / base["wall_s"]
    out = []
    for p in points:
        if p.get("skipped"):
            out.append(dict(p))
            continue
        rate = 60.0 * p["episodes"] / p["wall_s"]
        ideal = p["workers"] * one
        out.append(
            {
                **p,
                "episodes_per_min": round(rate, 3),
                "ideal_episodes_per_min": round(ideal, 3),
                "efficiency": round(rate / ideal, 3),
            }
        )
    return out


def cpu_ceiling(points: list[dict[str, Any]], cores: int) -> float:
    """Episodes per minute with every one of `cores` busy at the one-worker, one-host point's CPU
    seconds per episode (its processes' and the evaluation's): what no number of workers on this
    machine can pass while an episode costs what it cost there."""
    base = next(p for p in points if not p.get("skipped") and p["workers"] == 1 and p["hosts"] == 1)
    return round(60.0 * cores * base["episodes"] / base["cpu_s"], 3)


def _nav(cfg: TsnavConfig, max_steps: int) -> NavConfig:
    """The navigator's settings with its decisions capped at `max_steps` (a plan's sub-goals get one
    decision each at least, so the cap holds for every plan of up to `max_steps` sub-goals)."""
    return replace(cfg.nav, max_steps=max_steps, steps_per_sub_goal=1)


def _measure(
    client: SystemClient,
    cfg: TsnavConfig,
    episodes: list[Episode],
    nav: NavConfig,
    workers: list[int],
    out: Path,
    pids: Sequence[int] = (),
    links: Sequence[netns.Host] = (),
) -> dict[str, Any]:
    """One point: the episodes evaluated on `workers`, timed; the CPU time the system's processes
    (`pids`) and this one used meanwhile, and the bytes that crossed the `links`."""
    folder = RunFolder(out, run_manifest(SPLIT, episodes, replace(cfg, nav=nav), "three-step"), False)
    before, cpu0 = [_link_bytes(h) for h in links], _cpu(pids)
    t0 = time.perf_counter()
    stats = evaluate(client, episodes, folder, nav, workers=workers)
    wall, cpu = time.perf_counter() - t0, _cpu(pids) - cpu0
    records = list(folder.records.values())
    point: dict[str, Any] = {
        "episodes": stats["episodes"],
        "errors": stats["errors"],
        "decisions": sum(r.get("decisions", 0) for r in records),
        "wall_s": round(wall, 2),
        "cpu_s": round(cpu, 1),
        "cores_busy": round(cpu / wall, 2),  # CPU seconds a second: at most the machine's cores
        "ran_on_workers": sorted({r["worker"] for r in records}),
    }
    if links:
        crossed = sum(_link_bytes(h) - b for h, b in zip(links, before, strict=True)) / 1e6
        point["link_mb"] = round(crossed, 2)
        point["link_mb_per_decision"] = round(crossed / max(1, point["decisions"]), 3)
    return point


def _warm_up(
    client: SystemClient,
    cfg: TsnavConfig,
    nav: NavConfig,
    timed: list[Episode],
    workers: list[int],
    out: Path,
) -> None:
    """One short episode on each worker, untimed, so that no point pays for a fresh system's first
    renders and inferences; from houses the timed episodes do not use, so that every point still
    builds its own houses."""
    houses = {e.scene for e in timed}
    others = [e for e in load_split(SPLIT) if e.scene not in houses][: len(workers)]
    _measure(client, cfg, others, replace(nav, max_steps=1), workers, out)


def _cpu(pids: Sequence[int]) -> float:
    """CPU seconds (user + system, every thread) the processes `pids` and this one have used."""
    return sum(cpu_s(pid) for pid in pids if Path(f"/proc/{pid}").exists()) + sum(os.times()[:2])


def _link_bytes(host: netns.Host) -> int:
    """Bytes received and sent on the host's end of its link (its one interface besides loopback)."""
    shown = subprocess.run(
        ["ip", "-n", host.netns, "-j", "-s", "link", "show"], check=True, capture_output=True, text=True
    )
    link = next(i for i in json.loads(shown.stdout) if i["ifname"] != "lo")
    return int(link["stats64"]["rx"]["bytes"]) + int(link["stats64"]["tx"]["bytes"])


def run_scale_bench(
    workers: tuple[int, ...] = (1, 2, 3),
    episodes: int = 6,
    max_steps: int = 8,
    hosts: bool = True,
    rate_mbit: float = 100.0,
    progress: Callable[[str], None] = lambda _: None,
) -> dict[str, Any]:
    """Every point (one host at each of `workers`, 1 included; then the two-host points when `hosts`
    and this process may make network namespaces, else reported as skipped) over the first `episodes`
    of val_seen with at most `max_steps` decisions each; the figures as a dict."""
    counts = sorted({1, *workers})
    cfg = load(env={})
    nav = _nav(cfg, max_steps)
    eps = load_split(SPLIT)[:episodes]
    points: list[dict[str, Any]] = []
    t_all, load_start = time.perf_counter(), os.getloadavg()[0]
    with tempfile.TemporaryDirectory(prefix="tsnav-scale-") as tmp:
        progress(f"one host: starting a system with a sim of {max(counts)} workers")
        with _one_host(cfg, [max(counts)], 1) as (client, pids):
            _warm_up(client, cfg, nav, eps, list(range(max(counts))), Path(tmp) / "warm-one")
            for n in counts:
                name = f"one host, {n} worker{'s' if n > 1 else ''}"
                progress(f"{name}: {len(eps)} episodes")
                measured = _measure(client, cfg, eps, nav, list(range(n)), Path(tmp) / f"one{n}", pids)
                points.append({**_point(name, n, 1, 1, 1, "loopback", nav.perception_fetches), **measured})
        # what stops one host's curve: its cores, its one perception (serving one request at a time), or
        # its one sim process (its workers are threads of one Python process)?
        variants = [
            ("one host, 2 workers, 2 perceptions", [2]),
            ("one host, 2 sims of 1 worker, 2 perceptions", [1, 1]),
        ]
        for name, sims in variants if max(counts) >= 2 else []:
            progress(f"{name}: starting it")
            with _one_host(cfg, sims, 2) as (client, pids):
                _warm_up(client, cfg, nav, eps, [0, 1], Path(tmp) / f"warm-{len(points)}")
                progress(f"{name}: {len(eps)} episodes")
                measured = _measure(client, cfg, eps, nav, [0, 1], Path(tmp) / f"one-{len(points)}", pids)
                points.append(
                    {**_point(name, 2, 1, len(sims), 2, "loopback", nav.perception_fetches), **measured}
                )
        two = [
            ("two hosts, 1 worker each", None, True),
            (f"two hosts, links {rate_mbit:g} Mbit, perception fetches", rate_mbit, True),
            (f"two hosts, links {rate_mbit:g} Mbit, navigator carries", rate_mbit, False),
        ]
        if not hosts:
            points += [_skipped(name, rate, fetch, "not asked (--no-hosts)") for name, rate, fetch in two]
        elif not netns.available():
            why = "network namespaces need root and iproute2"
            points += [_skipped(name, rate, fetch, why) for name, rate, fetch in two]
        else:
            progress("two hosts: starting them")
            with _two_hosts(Path(tmp) / "logs") as (client, made, pids):
                preflight(client, stage_backends(cfg))
                ids = client.worker_ids
                _warm_up(client, cfg, nav, eps, ids, Path(tmp) / "warm-two")
                for name, rate, fetch in two:
                    if rate is not None:
                        for host in made.values():
                            netns.shape(host, rate)
                    progress(f"{name}: {len(eps)} episodes")
                    point_nav = replace(nav, perception_fetches=fetch)
                    out = Path(tmp) / f"two{len(points)}"
                    measured = _measure(client, cfg, eps, point_nav, ids, out, pids, list(made.values()))
                    link = "veth" if rate is None else f"veth, tbf {rate:g} Mbit"
                    points.append({**_point(name, len(ids), 2, 2, 2, link, fetch), **measured})
    cores = os.cpu_count() or 1
    points = figures(points)
    return {
        "split": SPLIT,
        "episodes": [e.episode_id for e in eps],
        "max_steps": max_steps,
        "reasoner": "rules",
        "describer": cfg.nav.describer or cfg.perception.describer,
        "rate_mbit": rate_mbit,
        "cores": cores,
        "points": points,
        "cpu_ceiling_episodes_per_min": cpu_ceiling(points, cores),
        "bench_s": round(time.perf_counter() - t_all, 1),
        # the machine's 1-minute load average as the bench began and ended (its own processes included)
        "load_average": {"start": round(load_start, 2), "end": round(os.getloadavg()[0], 2)},
        "note": (
            f"{cores} cores: every worker's sim and perception, the planner, the judge and the router share "
            "them (the simulated hosts too), so the measured curve flattens once they are busy, at the "
            "cores' ceiling at most; the ideal line is n x the one-worker rate, what workers with cores of "
            "their own would give"
        ),
    }


def _point(
    name: str, workers: int, hosts: int, sims: int, perceptions: int, link: str, fetches: bool
) -> dict[str, Any]:
    """What a point is, before its figures."""
    return {
        "name": name,
        "workers": workers,
        "hosts": hosts,
        "sims": sims,
        "perception_instances": perceptions,
        "link": link,
        "perception_fetches": fetches,
    }


@contextmanager
def _one_host(
    cfg: TsnavConfig, sims: list[int], perceptions: int
) -> Iterator[tuple[SystemClient, list[int]]]:
    """A local system (router, a sim of each of `sims` workers, their ids one after another,
    `perceptions` perception instances, planner, judge) and a client of it, preflighted as `tsnav eval`
    does; the pids of its processes."""
    firsts = [sum(sims[:k]) for k in range(len(sims))]
    services = [
        *[
            ("sim", ["--workers", str(n), "--set", f"sim.first_worker={f}"])
            for n, f in zip(sims, firsts, strict=True)
        ],
        *[("perception", [])] * perceptions,
    ]
    system = local.start(
        [*services, ("planner", []), ("judge", [])], "benchscale", READY_S, {"MUJOCO_GL": _gl()}
    )
    try:
        client = SystemClient(system.session, system.namespace, cfg.bus.timeout_s)
        try:
            due = time.monotonic() + READY_S
            while len(client._live["perception"]) < perceptions and time.monotonic() < due:
                time.sleep(0.2)
            preflight(client, stage_backends(cfg))  # the stage budgets, perception's describer
            yield client, [p.pid for p in system.procs.values()]
        finally:
            client.close()
    finally:
        local.stop(system)


def _skipped(name: str, rate: float | None, fetch: bool, why: str) -> dict[str, Any]:
    link = "veth" if rate is None else f"veth, tbf {rate:g} Mbit"
    return {**_point(name, 2, 2, 2, 2, link, fetch), "skipped": why}


def _gl() -> str:
    return os.environ.get("MUJOCO_GL", "egl")


@contextmanager
def _two_hosts(logs: Path) -> Iterator[tuple[SystemClient, dict[str, netns.Host], list[int]]]:
    """Hosts a and b as network namespaces, each with a sim of one worker (ids 0 and 1) and a
    perception, peers on the host's loopback that reach the router here over the host's link; the
    planner and the judge here. A client of the system (its workers in `worker_ids`), the
    hosts, and the pids of the system's processes."""
    logs.mkdir(parents=True, exist_ok=True)
    port, ns = local.free_port(), f"scale{uuid.uuid4().hex[:6]}"
    env = {k: v for k, v in os.environ.items() if not k.upper().startswith("TSNAV")}
    env.update(TSNAV__BUS__NAMESPACE=ns, MUJOCO_GL=_gl())
    procs: list[subprocess.Popen] = []

    def spawn(name: str, args: list[str], host: netns.Host | None = None) -> subprocess.Popen:
        with (logs / f"{name}.log").open("w") as out:
            proc = subprocess.Popen(
                [*(host.prefix() if host else []), sys.executable, "-m", *args],
                env=env,
                stdout=out,
                stderr=subprocess.STDOUT,
            )
        procs.append(proc)
        return proc

    with ExitStack() as stack:
        made = stack.enter_context(netns.hosts(("a", "b")))
        stack.callback(local.stop_processes, procs)
        # no shared memory at the router: every process is on this one machine, and a host's link to the
        # router would pass panoramas as shared-memory handles instead of bytes (its own peers keep it)
        spawn("router", ["tsnav.kernel.router", "--listen", f"tcp/0.0.0.0:{port}", *NO_SHM])
        local.wait_for_line(logs / "router.log", "router listening")
        here = f"tcp/127.0.0.1:{port}"
        pids: dict[int, int] = {}
        for k, (name, host) in enumerate(made.items()):
            there = ["--connect", f"tcp/{host.gateway}:{port}"]  # peer mode: linked on the host's loopback
            sim = ["tsnav.services.sim", "--workers", "1", "--set", f"sim.first_worker={k}"]
            spawn(f"sim-{name}", [*sim, *there], host)
            pids[k] = spawn(f"perception-{name}", ["tsnav.services.perception", *there], host).pid
        for name in ("planner", "judge"):
            spawn(name, [f"tsnav.services.{name}", "--connect", here])
        bus = load(flags={"bus.connect": (here,), "bus.namespace": ns}, env={}).bus
        session = open_session(bus, mode="client")  # as `tsnav eval` opens it to a running system
        stack.callback(session.close)
        client = SystemClient(session, ns, bus.timeout_s)
        stack.callback(client.close)
        missing = client.wait_for(list(REQUIRED), READY_S)
        due = time.monotonic() + READY_S
        while not _ready(client, pids) and time.monotonic() < due:  # a perception may still load
            time.sleep(0.2)
        ids = client.workers(timeout=10)
        if missing or ids != [0, 1] or not _ready(client, pids):
            tails = "\n".join(f"{f.name}: {f.read_text()[-400:]}" for f in sorted(logs.glob("*.log")))
            raise RuntimeError(f"the two hosts did not come up (missing {missing}, workers {ids}):\n{tails}")
        client.worker_ids = ids
        yield client, made, [p.pid for p in procs]


def _ready(client: SystemClient, pids: dict[int, int]) -> bool:
    """Whether a perception token of each of `pids` is live."""
    with client._lock:
        live = {protocol.LiveInfo.parse(k).pid for k in client._live["perception"]}
    return set(pids.values()) <= live


def plot(result: dict[str, Any], path: Path) -> None:
    """Episodes per minute against workers: the ideal line (n x the one-worker rate), the one-host
    points joined, and each two-host point marked at its workers, keyed with its figures."""
    import cv2
    import numpy as np

    from tsnav.evaluation.report import MUTED, Axes, _axes, _canvas, _legend, _line, _text, _ticks, _width
    from tsnav.evaluation.report import _save as save

    measured = [p for p in result["points"] if not p.get("skipped")]
    one = [p for p in measured if p["hosts"] == p.get("sims", 1) == p.get("perception_instances", 1) == 1]
    marked = [p for p in measured if p not in one]
    top = max(p["workers"] for p in measured)
    rate1 = next(p for p in one if p["workers"] == 1)["episodes_per_min"]
    ceiling = result.get("cpu_ceiling_episodes_per_min")
    ticks = _ticks(max([top * rate1, ceiling or 0.0, *(p["episodes_per_min"] for p in measured)]))
    ideal, line, roof = (150, 150, 150), (200, 120, 40), (70, 70, 70)
    marks = ((60, 160, 60), (40, 90, 200), (150, 60, 160), (30, 160, 200), (160, 150, 30), (40, 70, 130))
    entries = [
        (ideal, f"ideal: n x {rate1:.1f}, the one-worker rate"),
        (line, "one host, one sim of n workers: " + ", ".join(_entry(p) for p in one)),
        *(
            [(roof, f"the cores' ceiling: {result['cores']} cores / the one-worker CPU time = {ceiling:.1f}")]
            if ceiling
            else []
        ),
        *((marks[k % len(marks)], f"{p['name']}: {_entry(p)}") for k, p in enumerate(marked)),
    ]
    notes = [
        f"{result['cores']} cores run every process (the simulated hosts too), so the measured curve",
        "flattens once they are busy. Each figure: episodes / minute (efficiency, measured / ideal).",
    ]
    width = max(640, 110 + max(_width(text) for _, text in entries))
    img = _canvas(width, 372 + 17 * (len(entries) + len(notes)))
    ax = Axes(70, 60, width - 40, 300, (0.6, top + 0.4), (0.0, ticks[-1]))
    title = f"tsnav bench scale: episodes per minute against sim workers ({len(result['episodes'])} a point)"
    _axes(img, ax, ticks, "{:g}".format, [(n, str(n)) for n in range(1, top + 1)], title, "sim workers")
    _line(img, ax, [(n, n * rate1) for n in range(1, top + 1)], ideal)
    if ceiling:  # dashed, across the plot
        y, x0, x1 = ax.px(1, ceiling)[1], ax.left, ax.right
        for x in range(x0, x1, 12):
            cv2.line(img, (x, y), (min(x + 6, x1), y), roof, 1, cv2.LINE_AA)
    _line(img, ax, [(p["workers"], p["episodes_per_min"]) for p in one], line)
    for k, p in enumerate(marked):  # side by side around their workers, so that none hides another
        x, y = ax.px(p["workers"] + 0.07 * (k - (len(marked) - 1) / 2), p["episodes_per_min"])
        diamond = np.array([(x, y - 6), (x + 6, y), (x, y + 6), (x - 6, y)], np.int32)
        cv2.fillPoly(img, [diamond], marks[k % len(marks)], cv2.LINE_AA)
    _legend(img, (ax.left, ax.bottom + 54), entries)
    for i, text in enumerate(notes):
        _text(img, text, (ax.left, ax.bottom + 62 + 17 * (len(entries) + i)), colour=MUTED)
    save(img, path)


def _entry(point: dict[str, Any]) -> str:
    return f"{point['episodes_per_min']:.1f} ({point['efficiency']:.2f})"

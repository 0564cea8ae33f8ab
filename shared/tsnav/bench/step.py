"""`tsnav bench step`: one decision step of the navigator, broken into where its time goes.

A local system (router, sim, perception, planner, judge as processes; the `rules` reasoner, so no
model's time hides in the figures) runs whole episodes. The client times every request, counts its
payload bytes each way (the navigator's link) and keeps what each reply says of its own time: the
sim's `timing_ms` (render, drive), perception's (fetch, predict, describe), every stateless service's
`served_ms`. Each episode runs three times in turn: as shipped; `carried`, where the navigator carries
each panorama to perception (nav.perception_fetches false); and the same-run baseline, carried and
rendering every panorama's segmentation too, as the navigator did before. A step is everything from one look-now
answer to the next: the move and its panorama, perception, the judge when an audit falls in it, and
look now. Its parts are medians over the steps; transport is each request's round trip less the
time its service says it spent; the navigator's own is the step's wall time less all round trips.
"""

from __future__ import annotations

import statistics
import time
from dataclasses import replace
from typing import Any

from tsnav.dataset.episodes import find_episode
from tsnav.evaluation.episode import spec_of
from tsnav.kernel.config import load
from tsnav.navigator.client import SystemClient
from tsnav.navigator.loop import Navigator
from tsnav.ops import local

SERVICES = [("sim", []), ("perception", []), ("planner", []), ("judge", [])]
PARTS = ("render", "drive", "sim transport", "fetch", "predict", "describe", "perception transport",
         "planner", "planner transport", "judge", "judge transport", "navigator")  # fmt: skip
VARIANTS = ("baseline", "carried", "shipped")
LINK_TARGET_MB = 0.5  # the target for the bytes of one decision on the navigator's link
TARGET_MS = 150.0  # the target for a non-MLLM decision step on this machine


class TimedClient(SystemClient):
    """A SystemClient that notes each request: its service and operation, its round trip and the
    reply's own timings, and when it ended."""

    def __init__(self, *args: Any, **kwargs: Any):
        super().__init__(*args, **kwargs)
        self.samples: list[dict[str, Any]] = []
        self.baseline = False  # the same-run baseline: every panorama with its segmentation, as before
        self._bytes = 0
        self.meter = self._count

    def _count(self, sent: int, received: int) -> None:
        self._bytes += sent + received

    def _seeing(self, panorama: bool) -> dict[str, Any]:
        return {"panorama": panorama} if self.baseline else super()._seeing(panorama)

    def _call(self, service: str, key: str, timeout: float | None = None, /, **fields: Any) -> dict[str, Any]:
        began, self._bytes = time.perf_counter(), 0
        reply = super()._call(service, key, timeout, **fields)
        ended = time.perf_counter()
        chunks = key.split("/")
        op = chunks[4] if service == "sim" else chunks[3]  # tsnav/ns/sim/<w>/<op>, tsnav/ns/<svc>/<op>[/inst]
        self.samples.append(
            {
                "service": service,
                "op": op,
                "ms": 1000 * (ended - began),
                "ended": ended,
                "timing": dict(reply.get("timing_ms") or {}),
                "served": reply.get("served_ms"),
                "bytes": self._bytes,
            }
        )
        return reply


def split_steps(samples: list[dict[str, Any]]) -> list[dict[str, float]]:
    """Each step's parts in ms (PARTS) and its wall time: the requests after one look-now answer up to
    and including the next."""
    steps, group, last_now = [], [], None
    for s in samples:
        group.append(s)
        if s["service"] == "planner" and s["op"] == "now":
            if last_now is not None:
                steps.append(_parts(group, s["ended"] - last_now))
            group, last_now = [], s["ended"]
    return steps


def _parts(group: list[dict[str, Any]], wall_s: float) -> dict[str, float]:
    out = dict.fromkeys(PARTS, 0.0)
    for s in group:
        t, served = s["timing"], s["served"]
        if s["service"] == "sim":
            out["render"] += t.get("render", 0.0)
            out["drive"] += t.get("drive", 0.0)
            out["sim transport"] += s["ms"] - t.get("render", 0.0) - t.get("drive", 0.0)
        elif s["service"] == "perception":
            out["fetch"] += t.get("fetch", 0.0)
            out["predict"] += t.get("predict", 0.0)
            out["describe"] += t.get("describe", 0.0)
            out["perception transport"] += s["ms"] - (served if served is not None else s["ms"])
        elif s["service"] in ("planner", "judge"):
            out[s["service"]] += served if served is not None else s["ms"]
            out[f"{s['service']} transport"] += s["ms"] - (served if served is not None else s["ms"])
    out["navigator"] = 1000 * wall_s - sum(s["ms"] for s in group)
    out["step"] = 1000 * wall_s
    out["link_mb"] = sum(s["bytes"] for s in group) / 1e6
    return out


def run_step_bench(episodes: int = 3, progress=lambda _: None) -> dict[str, Any]:
    """Whole episodes of val_seen through a local system, each run in turn as the baseline (carried,
    with every panorama's segmentation), carried, and shipped; the step's parts as medians (ms) and
    the bytes a decision moves over the navigator's link (MB), for each."""
    cfg = load(env={})
    navs = {
        "baseline": replace(cfg.nav, perception_fetches=False),
        "carried": replace(cfg.nav, perception_fetches=False),
        "shipped": cfg.nav,
    }
    steps: dict[str, list[dict[str, float]]] = {v: [] for v in VARIANTS}
    with local.running(SERVICES, "benchstep") as system:
        client = TimedClient(system.session, system.namespace, 60.0)
        try:
            client.preflight()  # as `tsnav eval` does: the stage budgets, perception's describer
            for i in range(episodes):
                for variant in VARIANTS:
                    progress(f"episode {i + 1}/{episodes}, {variant}")
                    client.samples, client.baseline = [], variant == "baseline"
                    Navigator(client, navs[variant], 0).run(spec_of(find_episode(f"val_seen:{i}")))
                    steps[variant] += split_steps(client.samples)
        finally:
            client.close()
    out: dict[str, Any] = {
        "episodes": episodes,
        "describer": cfg.nav.describer or client.perception_describer,
        "target_ms": TARGET_MS,
        "link_target_mb": LINK_TARGET_MB,
    }
    for variant, found in steps.items():
        medians = {k: statistics.median(s[k] for s in found) for k in (*PARTS, "step", "link_mb")}
        out[variant] = {
            "steps": len(found),
            "median_ms": {k: round(v, 2) for k, v in medians.items() if k != "link_mb"},
            "mean_step_ms": round(statistics.fmean(s["step"] for s in found), 2),
            "link_mb": {
                "median": round(medians["link_mb"], 4),
                "max": round(max(s["link_mb"] for s in found), 4),
            },
        }
    base = out["baseline"]["median_ms"]["step"]
    out["step_ratio"] = round(out["shipped"]["median_ms"]["step"] / base, 3)
    out["carried_ratio"] = round(out["carried"]["median_ms"]["step"] / base, 3)
    return out

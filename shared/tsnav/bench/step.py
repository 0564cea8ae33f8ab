"""`tsnav bench step`: one decision step of the navigator, broken into where its time goes.

A local system (router, sim, perception, planner, judge as processes; the `rules` reasoner, so no
model's time hides in the figures) runs whole episodes. The client times every request and keeps
what each reply says of its own time: the sim's `timing_ms` (render, drive), perception's
(predict, describe), every stateless service's `served_ms`. Each episode runs twice in turn, as shipped and as
a same-run baseline that renders every panorama's segmentation. A step is everything from one look-now
answer to the next: the move and its panorama, perception, the judge when an audit falls in it, and
look now. Its parts are medians over the steps; transport is each request's round trip less the
time its service says it spent; the navigator's own is the step's wall time less all round trips.
"""

from __future__ import annotations

import statistics
import time
from typing import Any

from tsnav.dataset.episodes import find_episode
from tsnav.evaluation.episode import spec_of
from tsnav.kernel.config import load
from tsnav.navigator.client import SystemClient
from tsnav.navigator.loop import Navigator
from tsnav.ops import local

SERVICES = [("sim", []), ("perception", []), ("planner", []), ("judge", [])]
PARTS = ("render", "drive", "sim transport", "predict", "describe", "perception transport", "planner",
         "planner transport", "judge", "judge transport", "navigator")  # fmt: skip
TARGET_MS = 150.0  # the target for a non-MLLM decision step on this machine


class TimedClient(SystemClient):
    """A SystemClient that notes each request: its service and operation, its round trip and the
    reply's own timings, and when it ended."""

    def __init__(self, *args: Any, **kwargs: Any):
        super().__init__(*args, **kwargs)
        self.samples: list[dict[str, Any]] = []
        self.baseline = False  # the same-run baseline: every panorama with its segmentation, as before

    def _seeing(self, panorama: bool) -> dict[str, Any]:
        return {"panorama": panorama} if self.baseline else super()._seeing(panorama)

    def _call(self, service: str, key: str, timeout: float | None = None, /, **fields: Any) -> dict[str, Any]:
        began = time.perf_counter()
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
            out["predict"] += t.get("predict", 0.0)
            out["describe"] += t.get("describe", 0.0)
            out["perception transport"] += s["ms"] - (served if served is not None else s["ms"])
        elif s["service"] in ("planner", "judge"):
            out[s["service"]] += served if served is not None else s["ms"]
            out[f"{s['service']} transport"] += s["ms"] - (served if served is not None else s["ms"])
    out["navigator"] = 1000 * wall_s - sum(s["ms"] for s in group)
    out["step"] = 1000 * wall_s
    return out


def run_step_bench(episodes: int = 3, progress=lambda _: None) -> dict[str, Any]:
    """Whole episodes of val_seen through a local system, each run twice in turn: as shipped, and as
    the baseline that renders every panorama's segmentation (which a pixels-only describer never
    reads); the step's parts as medians (ms), for both."""
    cfg = load(env={})
    steps: dict[str, list[dict[str, float]]] = {"shipped": [], "baseline": []}
    with local.running(SERVICES, "benchstep") as system:
        client = TimedClient(system.session, system.namespace, 60.0)
        try:
            client.preflight()  # as `tsnav eval` does: the stage budgets, perception's describer
            for i in range(episodes):
                for variant in ("baseline", "shipped"):
                    progress(f"episode {i + 1}/{episodes}, {variant}")
                    client.samples, client.baseline = [], variant == "baseline"
                    Navigator(client, cfg.nav, 0).run(spec_of(find_episode(f"val_seen:{i}")))
                    steps[variant] += split_steps(client.samples)
        finally:
            client.close()
    out: dict[str, Any] = {
        "episodes": episodes,
        "describer": cfg.nav.describer or client.perception_describer,
        "target_ms": TARGET_MS,
    }
    for variant, found in steps.items():
        medians = {k: statistics.median(s[k] for s in found) for k in (*PARTS, "step")}
        out[variant] = {
            "steps": len(found),
            "median_ms": {k: round(v, 2) for k, v in medians.items()},
            "mean_step_ms": round(statistics.fmean(s["step"] for s in found), 2),
        }
    out["step_ratio"] = round(out["shipped"]["median_ms"]["step"] / out["baseline"]["median_ms"]["step"], 3)
    return out

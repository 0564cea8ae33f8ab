"""`tsnav bench fabric`: what the Zenoh fabric costs, against same-run baselines.

1. A full panorama observation through the sim service from another process, against rendering the
   same panorama in this process.
2. The observation's exact payload served by a plain zenoh-python queryable and fetched with a plain
   get (no tsnav encoding, decoding or service code), against the same message through tsnav's
   protocol (request envelope, msgpack, the reply decoded to arrays), served as the sim serves a
   `frame`: rendered into shared memory, the reply a pointer to it for this same-host client. For
   comparison, the same from a FrameBuffer (bus.shared_memory off: the frame encoded where it lies)
   and from plain arrays, a fresh frame per reply (what a client on another host gets).
3. The sim's step time (an act round trip) with and without a `tsnav tap --hz` on the pose topic.
Everything runs as separate processes meeting at a router on free local ports, torn down at the end.
"""

from __future__ import annotations

import os
import statistics
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

from tsnav.dataset.episodes import find_episode
from tsnav.kernel import protocol
from tsnav.kernel.bus import open_session, request
from tsnav.kernel.config import load
from tsnav.ops import local

MODES = ("raw", "tsnav", "inline", "fresh")


def serve_blob(endpoint: str, ns: str, path: str, mode: str) -> None:
    """A stand-in server (run in its own process): replies to every query with a recorded observation,
    either as the raw bytes with plain zenoh-python ("raw") or through tsnav's handler, its panorama
    held in a slot of a shared-memory ring as the sim renders it, answered as the sim answers `frame`
    ("tsnav": a pointer, to this same-host client), held in a FrameBuffer as the sim renders it with
    bus.shared_memory off ("inline"), or held as plain arrays, so that every reply builds a fresh
    frame ("fresh": what a client on another host gets from the ring, and every reply before round 24)."""
    from tsnav.kernel import shm
    from tsnav.kernel.bus import handle_query

    cfg = load(flags={"bus.connect": (endpoint,), "bus.namespace": ns}, env={})
    payload = Path(path).read_bytes()
    cached = {k: v for k, v in protocol.decode(payload).items() if k not in ("v", "id", "ok")}
    pixels = {k: v for k, v in cached["panorama"].items() if isinstance(v, np.ndarray)}
    layout = {k: (v.shape, v.dtype) for k, v in pixels.items()}
    ring = shm.SharedFrames() if mode == "tsnav" else None
    if ring is not None:
        held = ring.arrays(layout)
        if held is None:
            raise RuntimeError(f"{shm.SHM_DIR} has no room for a ring of frames")
    elif mode == "inline":
        held = protocol.FrameBuffer.arrays(layout)
    else:
        held = {k: np.empty_like(v) for k, v in pixels.items()}
    for k, v in pixels.items():
        held[k][...] = v  # the bytes copied out of the recording, which the decoded views point into
    cached["panorama"] = {**cached["panorama"], **held}
    session = open_session(cfg.bus)

    def raw(query) -> None:
        query.reply(query.key_expr, payload)

    def ours(query) -> None:
        handle_query(query, lambda _msg: cached, ring)

    queryable = session.declare_queryable(f"bench/{ns}/{mode}", raw if mode == "raw" else ours)
    print("ready", flush=True)
    sys.stdin.read()  # until the benchmark closes our stdin
    queryable.undeclare()
    session.close()
    if ring is not None:
        ring.close()


def _median_ms(fn: Callable[[], object], rounds: int) -> float:
    fn()
    samples = []
    for _ in range(rounds):
        t = time.perf_counter()
        fn()
        samples.append((time.perf_counter() - t) * 1000)
    return statistics.median(samples)


def run_fabric_bench(episode: str = "val_unseen:0", rounds: int = 20, progress=lambda _: None) -> dict:
    """The three measurements of the module docstring on a local system with one sim worker, as a dict."""
    from tsnav.services.sim.world import World
    from tsnav.world.generator import generate_house

    e = find_episode(episode)
    ep_map = {
        "episode_id": e.episode_id,
        "scene": e.scene,
        "start_position": list(e.start_position),
        "start_heading": e.start_heading,
    }
    world = World(generate_house(e.scene))
    world.reset(*e.start_position, e.start_heading)
    out: dict = {"episode": episode, "rounds": rounds}
    with local.running([("sim", [])], "bench") as system:
        out["panorama"] = _panorama_round_trip(system, ep_map, world, rounds, progress)
        out["protocol"] = _protocol_overhead(system, rounds, progress)
        out["tap"] = _tap_cost(system, rounds, progress)
    world.close()
    return out


def _panorama_round_trip(system, ep_map: dict, world, rounds: int, progress) -> dict:
    """A panorama observed through the sim service from this process, against rendering it here."""
    session, ns = system.session, system.namespace
    progress("panorama round trip")
    request(session, protocol.sim_key(ns, 0, "reset"), 60, episode=ep_map)
    observe = protocol.sim_key(ns, 0, "observe")
    samples: dict[str, list[float]] = {"remote": [], "local": []}
    request(session, observe, 30)
    world.panorama()
    for _ in range(rounds):  # interleaved, so both see the same machine load
        t = time.perf_counter()
        request(session, observe, 30)
        samples["remote"].append((time.perf_counter() - t) * 1000)
        t = time.perf_counter()
        world.panorama()
        samples["local"].append((time.perf_counter() - t) * 1000)
    remote, in_process = statistics.median(samples["remote"]), statistics.median(samples["local"])
    return {
        "ms_through_sim_service": round(remote, 2),
        "ms_rendered_in_process": round(in_process, 2),
        "transport_overhead": round(remote / in_process - 1, 3),
    }


def _protocol_overhead(system, rounds: int, progress) -> dict:
    """The same reply's bytes served by a bare zenoh-python queryable and by tsnav's protocol."""
    session, ns, endpoint, env = system.session, system.namespace, system.endpoint, system.env
    observe = protocol.sim_key(ns, 0, "observe")
    progress("protocol vs raw zenoh")
    reply_msg = request(session, observe, 30)
    payload = protocol.reply(
        reply_msg["id"], **{k: v for k, v in reply_msg.items() if k not in ("v", "id", "ok")}
    )
    blob = os.path.join(os.environ.get("TMPDIR", "/tmp"), f"tsnav_bench_{os.getpid()}.bin")
    with open(blob, "wb") as f:
        f.write(payload)
    servers = []
    for mode in MODES:
        code = (
            f"from tsnav.bench.fabric import serve_blob; serve_blob({endpoint!r}, {ns!r}, {blob!r}, {mode!r})"
        )
        srv = subprocess.Popen(
            [sys.executable, "-c", code],
            env=env,
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            text=True,
        )
        srv.stdout.readline()
        servers.append(srv)
    time.sleep(0.5)
    try:

        def raw_get() -> None:
            for rep in session.get(f"bench/{ns}/raw", timeout=30):
                rep.ok.payload.to_bytes()

        def tsnav_get(mode: str) -> Callable[[], object]:
            return lambda: request(session, f"bench/{ns}/{mode}", 30)

        gets = {"raw": raw_get, **{mode: tsnav_get(mode) for mode in MODES[1:]}}
        samples: dict[str, list[float]] = {mode: [] for mode in MODES}
        for get in gets.values():
            get()
        for _ in range(rounds):  # interleaved round by round
            for mode, get in gets.items():
                samples[mode].append(_median_ms(get, 1))
        r, o, i, f = (statistics.median(samples[m]) for m in MODES)
        return {
            "payload_bytes": len(payload),
            "ms_raw_zenoh_get": round(r, 2),
            "ms_tsnav_request": round(o, 2),
            "protocol_overhead": round(o / r - 1, 3),
            "ms_tsnav_request_inline": round(i, 2),
            "inline_overhead": round(i / r - 1, 3),
            "ms_tsnav_request_fresh_frame": round(f, 2),
            "fresh_frame_overhead": round(f / r - 1, 3),
        }
    finally:
        for p in servers:
            p.stdin.close()
            p.wait(10)
        os.remove(blob)


def _tap_cost(system, rounds: int, progress) -> dict:
    """A sim step's time alone, and with `tsnav tap --hz` subscribed to its poses."""
    session, ns, endpoint, env = system.session, system.namespace, system.endpoint, system.env
    progress("step time with a tap")
    act = protocol.sim_key(ns, 0, "act")

    def step() -> None:
        request(session, act, 30, action="TURN_LEFT", panorama=False)

    alone = _median_ms(step, rounds * 5)
    tap = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "tsnav",
            "tap",
            protocol.sim_key(ns, 0, "pose"),
            "--hz",
            "--connect",
            endpoint,
            "--duration",
            "120",
        ],
        env=env,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    time.sleep(2.0)
    try:
        tapped = _median_ms(step, rounds * 5)
    finally:
        tap.terminate()
        tap.wait(10)
    return {
        "ms_step_alone": round(alone, 3),
        "ms_step_with_tap_hz": round(tapped, 3),
        "ratio": round(tapped / alone, 3),
    }

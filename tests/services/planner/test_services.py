"""Planner and judge as real processes over a real router: the three stages end to end with `rules`."""

from __future__ import annotations

import os
import socket
import subprocess
import sys
import time

import pytest

from tsnav import protocol
from tsnav.bus import RemoteError, open_session, request
from tsnav.config import load


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture(scope="module")
def system():
    ep = f"tcp/127.0.0.1:{free_port()}"
    ns = f"pl{os.getpid()}"
    env = {**os.environ, "TSNAV__BUS__NAMESPACE": ns}
    procs = [
        subprocess.Popen(
            [sys.executable, "-m", "tsnav.router", "--listen", ep], env=env, stderr=subprocess.DEVNULL
        )
    ]
    time.sleep(0.3)
    for name in ("planner", "judge"):
        procs.append(
            subprocess.Popen(
                [sys.executable, "-m", f"tsnav.services.{name}", "--connect", ep],
                env=env,
                stdout=subprocess.DEVNULL,
                stderr=subprocess.DEVNULL,
            )
        )
    session = open_session(load(flags={"bus.connect": (ep,), "bus.namespace": ns}, env={}).bus)
    try:
        deadline = time.time() + 60
        while len(list(session.liveliness().get(protocol.live_selector(ns), timeout=1.0))) < 2:
            if time.time() > deadline:
                pytest.fail("planner and judge did not come up")
            time.sleep(0.2)
        time.sleep(0.3)
        yield session, ns
    finally:
        session.close()
        for p in procs[::-1]:
            p.terminate()
            try:
                p.wait(10)
            except subprocess.TimeoutExpired:
                p.kill()


def test_three_stages_over_zenoh(system):
    s, ns = system
    plan = request(
        s,
        protocol.service_key(ns, "planner", "forward"),
        30,
        instruction="Walk out of the bedroom and turn left. Stop next to the fridge.",
    )
    subs = plan["sub_instructions"]
    assert len(subs) >= 2 and plan["call"]["backend"] == "rules" and not plan["call"]["fallback"]
    cands = [
        {
            "index": 0,
            "heading": -1.5,
            "heading_word": "left",
            "distance": 2.0,
            "description": "a doorway into a hallway",
            "room": "bedroom",
            "leads_to": "hallway",
            "objects": [],
        },
        {
            "index": 1,
            "heading": 0.2,
            "heading_word": "ahead",
            "distance": 1.2,
            "description": "a white refrigerator 1.8 m ahead",
            "room": "kitchen",
            "objects": [{"name": "white refrigerator", "heading": 0.2, "distance": 1.8}],
        },
    ]
    now = request(
        s,
        protocol.service_key(ns, "planner", "now"),
        30,
        sub_instruction=subs[-1]["text"],
        landmarks=subs[-1]["landmarks"],
        candidates=cands,
        history=[],
    )
    assert now["choice"] == 1 and now["complete"] is True and now["distance_m"] < 1.5
    verdict = request(
        s,
        protocol.service_key(ns, "judge", "backward"),
        30,
        finished=[x["text"] for x in subs[:-1]],
        current=subs[-1]["text"],
        current_landmarks=subs[-1]["landmarks"],
        replay=[
            {
                "seen": "a white refrigerator 0.6 m ahead",
                "room": "kitchen",
                "distance_m": 1.2,
                "turn_deg": 10.0,
                "objects": ["white refrigerator"],
            }
        ],
    )
    assert verdict["decision"] == "continue" and 0 <= verdict["confidence"] <= 10
    with pytest.raises(RemoteError, match="no candidates"):
        request(s, protocol.service_key(ns, "planner", "now"), 30, sub_instruction="Go.", candidates=[])
    assert request(s, protocol.service_key(ns, "planner", "forward"), 30, instruction="Turn left.")[
        "sub_instructions"
    ]

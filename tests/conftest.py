"""Fixtures shared across the suite: a small hand-made house, and tsnav systems of real processes."""

from __future__ import annotations

import os
import socket
import subprocess
import sys
import time
from collections.abc import Iterator
from dataclasses import dataclass, field

import pytest

from tsnav import protocol
from tsnav.bus import open_session
from tsnav.config import load
from tsnav.services.sim.house import Rect
from tsnav.services.sim.scenes import hand_built_house
from tsnav.services.sim.world import World


@pytest.fixture(scope="session")
def two_rooms() -> Iterator[World]:
    """Two 4 x 3 m rooms side by side, joined by a 0.9 m door in the middle of the shared wall."""
    house = hand_built_house(
        [("bedroom", Rect(0.0, 0.0, 4.0, 3.0)), ("kitchen", Rect(4.0, 0.0, 8.0, 3.0))],
        [(0, 1, 4.0, 1.5, "y", 0.9)],
    )
    world = World(house)
    yield world
    world.close()


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@dataclass
class System:
    """A router and services, each its own process, meeting only at the router's endpoint."""

    session: object
    namespace: str
    endpoint: str
    procs: dict[str, subprocess.Popen] = field(default_factory=dict)


def start_system(services: list[tuple[str, list[str]]], tag: str) -> System:
    """Starts `python -m tsnav.router` and each `python -m tsnav.services.<name> ARGS…`, then waits
    until every service's liveliness token is visible. Stop it with stop_system."""
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    ns = f"{tag}{os.getpid()}"
    env = {**os.environ, "TSNAV__BUS__NAMESPACE": ns}
    procs = {
        "router": subprocess.Popen(
            [sys.executable, "-m", "tsnav.router", "--listen", endpoint], env=env, stderr=subprocess.DEVNULL
        )
    }
    time.sleep(0.3)
    for k, (name, args) in enumerate(services):
        procs[f"{name}{k}"] = subprocess.Popen(
            [sys.executable, "-m", f"tsnav.services.{name}", "--connect", endpoint, *args],
            env=env,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
        )
    session = open_session(load(flags={"bus.connect": (endpoint,), "bus.namespace": ns}, env={}).bus)
    system = System(session, ns, endpoint, procs)
    deadline = time.time() + 60
    while len(list(session.liveliness().get(protocol.live_selector(ns), timeout=1.0))) < len(services):
        if time.time() > deadline:
            stop_system(system)
            pytest.fail(f"services {[s for s, _ in services]} did not come up")
        time.sleep(0.2)
    time.sleep(0.3)  # queryable declarations travel with the tokens; give them a moment
    return system


def stop_system(system: System) -> None:
    system.session.close()
    for p in list(system.procs.values())[::-1]:
        if p.poll() is None:
            p.terminate()
            try:
                p.wait(10)
            except subprocess.TimeoutExpired:
                p.kill()


@pytest.fixture(scope="module")
def bus_system():
    """A factory: bus_system([("sim", ["--workers", "2"])], "tag") -> System, stopped after the module."""
    started: list[System] = []

    def start(services: list[tuple[str, list[str]]], tag: str) -> System:
        started.append(start_system(services, tag))
        return started[-1]

    yield start
    for s in started:
        stop_system(s)

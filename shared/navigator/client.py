"""The navigator's view of a running tsnav system: every service call over one Zenoh session.

A liveliness subscriber keeps the set of live instances per service, so a request to a service with no
live instance fails at once with `ServiceGone` naming it (DESIGN.md: notice a vanished service instead
of waiting out a timeout), and a silent request to a service that died meanwhile says so too.
"""

from __future__ import annotations

import threading
from collections import defaultdict
from typing import Any

import numpy as np
import zenoh

from tsnav import protocol
from tsnav.bus import NoReply, RemoteError, request

TOKEN_GRACE_S = 1.0  # a fresh client learns the live tokens asynchronously: give them this long
HOW_TO_START = "start it with `tsnav up` (or `tsnav serve {service}` on another host)"


class ServiceGone(RuntimeError):
    """A service the navigator needs has no live instance."""

    def __init__(self, service: str, detail: str = ""):
        what = f"the {service} service is not running"
        super().__init__(f"{what}{f' ({detail})' if detail else ''}: {HOW_TO_START.format(service=service)}")
        self.service = service


class SystemClient:
    """Requests to sim workers, perception, planner and judge, and event publication."""

    def __init__(self, session: zenoh.Session, namespace: str, timeout_s: float):
        self.session = session
        self.ns = namespace
        self.timeout = timeout_s
        self._live: dict[str, set[str]] = defaultdict(set)
        self._lock = threading.Lock()
        self._changed = threading.Condition(self._lock)
        self._sub = session.liveliness().declare_subscriber(
            protocol.live_selector(namespace), self._on_token, history=True
        )

    def _on_token(self, sample: zenoh.Sample) -> None:
        try:
            info = protocol.LiveInfo.parse(str(sample.key_expr))
        except ValueError:
            return
        with self._lock:
            if sample.kind == zenoh.SampleKind.DELETE:
                self._live[info.service].discard(info.key)
            else:
                self._live[info.service].add(info.key)
            self._changed.notify_all()

    def close(self) -> None:
        self._sub.undeclare()

    # ------------------------------------------------------------------ liveliness
    def alive(self, service: str) -> bool:
        with self._lock:
            return bool(self._live[service])

    def wait_for(self, services: list[str], timeout: float) -> list[str]:
        """Waits until each service has a live instance; returns those still missing after `timeout`."""
        with self._lock:
            self._changed.wait_for(lambda: all(self._live[s] for s in services), timeout)
            return [s for s in services if not self._live[s]]

    def _call(self, service: str, key: str, timeout: float | None = None, **fields: Any) -> dict[str, Any]:
        if not self.alive(service) and self.wait_for([service], TOKEN_GRACE_S):
            raise ServiceGone(service)
        try:
            return request(self.session, key, timeout or self.timeout, **fields)
        except NoReply as exc:
            if not self.alive(service):
                raise ServiceGone(service, "it vanished during the request") from exc
            raise

    # ------------------------------------------------------------------ sim
    def reset(self, worker: int, episode: dict[str, Any], panorama: bool = True) -> dict[str, Any]:
        return self._call(
            "sim", protocol.sim_key(self.ns, worker, "reset"), episode=episode, panorama=panorama
        )

    def move_to(self, worker: int, heading: float, distance: float, panorama: bool = True) -> dict[str, Any]:
        return self._call(
            "sim",
            protocol.sim_key(self.ns, worker, "act"),
            move_to={"heading": float(heading), "distance": float(distance)},
            panorama=panorama,
        )

    def action(self, worker: int, name: str, panorama: bool = False) -> dict[str, Any]:
        return self._call("sim", protocol.sim_key(self.ns, worker, "act"), action=name, panorama=panorama)

    def trajectory(self, worker: int) -> dict[str, Any]:
        return self._call("sim", protocol.sim_key(self.ns, worker, "trajectory"))

    def geodesic(
        self, worker: int, goal: tuple[float, float], positions: np.ndarray | None = None
    ) -> np.ndarray:
        fields: dict[str, Any] = {"goal": [float(goal[0]), float(goal[1])]}
        if positions is not None:
            fields["positions"] = np.ascontiguousarray(positions, dtype=np.float64).reshape(-1, 2)
        # the first query of a house builds its navigable grid (about a second)
        reply = self._call("sim", protocol.sim_key(self.ns, worker, "geodesic"), self.timeout * 3, **fields)
        return np.asarray(reply["distances"], dtype=np.float64)

    # ------------------------------------------------------------------ perception, planner, judge
    def candidates(self, panorama: dict[str, Any], describer: str = "") -> list[dict[str, Any]]:
        fields: dict[str, Any] = {"panorama": panorama}
        if describer:
            fields["describer"] = describer
        reply = self._call("perception", protocol.service_key(self.ns, "perception", "candidates"), **fields)
        return list(reply["candidates"])

    def forward(self, instruction: str, candidates: list[dict[str, Any]] | None = None) -> dict[str, Any]:
        return self._call(
            "planner",
            protocol.service_key(self.ns, "planner", "forward"),
            instruction=instruction,
            candidates=candidates or [],
        )

    def now(self, **request_fields: Any) -> dict[str, Any]:
        return self._call("planner", protocol.service_key(self.ns, "planner", "now"), **request_fields)

    def backward(self, **request_fields: Any) -> dict[str, Any]:
        return self._call("judge", protocol.service_key(self.ns, "judge", "backward"), **request_fields)

    # ------------------------------------------------------------------ events
    def publish(self, episode_id: str, event: dict[str, Any]) -> None:
        self.session.put(protocol.events_key(self.ns, episode_id), protocol.encode(event))


__all__ = ["NoReply", "RemoteError", "ServiceGone", "SystemClient"]

"""The navigator's view of a running tsnav system: every service call over one Zenoh session.

A liveliness subscriber keeps the set of live instances per service, so a request to a service with no
live instance fails at once with `ServiceGone` naming it (notice a vanished service instead of waiting
out a timeout), and a silent request to a service that died meanwhile says so too.

Each request waits as long as its stage may take: `bus.timeout_s` by default, and for a model-backed
stage the budget its service states in `info` (the model's attempts, timeouts and back-off), which
`preflight` reads before any episode. The request carries that wait as `deadline_s`, so the service
gives up at the same moment. A `busy` answer (the service's inbox is full) is asked again after a
short, growing wait, within the same deadline.
"""

from __future__ import annotations

import logging
import threading
import time
from collections import defaultdict
from typing import Any

import numpy as np
import zenoh

from tsnav.kernel import protocol
from tsnav.kernel.bus import Meter, NoReply, RemoteError, request, sim_workers

log = logging.getLogger("tsnav.navigator")
TOKEN_GRACE_S = 1.0  # a fresh client learns the live tokens asynchronously: give them this long
HOW_TO_START = "start it with `tsnav up` (or `tsnav serve {service}` on another host)"
INFO_WAIT_S = 3.0  # a sim worker's `info` is answered at once, from its Zenoh thread
INFO_TIMEOUT_S = 150.0  # an info request may probe a model endpoint (a cold local model loads first)
BUSY_WAIT_S = (0.05, 2.0)  # first and longest wait before asking a busy service again
FROZEN_WAIT_S = 15.0  # after a silent timeout: Zenoh's lease (10 s) ends a frozen process's token
ROUTER_POLL_S = 0.2  # how often a wait for services looks whether a lost router is back
ROUTE_GONE_WAIT_S = 3.0  # after a request Zenoh ended early: the dead service's token deletion on its way
MODEL_SERVICES = ("planner", "judge", "perception")
SHUN_S = 60.0  # an instance that left a request unanswered gets no other for this long
NO_ROUTE_S = ROUTE_GONE_WAIT_S + 2.0  # a silence this soon: no queryable serves the instance key
# the operation each stage's budget applies to
STAGE_OPS = {"forward": ("planner", "forward"), "now": ("planner", "now"), "backward": ("judge", "backward")}


def has_pixels(panorama: dict[str, Any]) -> bool:
    """Whether a panorama map carries its pixels, or only its frame number (sim's `pixels: false`)."""
    return "rgb" in panorama or "rgb_jpeg" in panorama or "frame" not in panorama


class ServiceGone(RuntimeError):
    """A service the navigator needs has no live instance."""

    def __init__(self, service: str, detail: str = ""):
        what = f"the {service} service is not running"
        super().__init__(f"{what}{f' ({detail})' if detail else ''}: {HOW_TO_START.format(service=service)}")
        self.service = service


class RouterLost(ServiceGone):
    """The navigator's session lost its router: every service looks gone, though none may have died."""

    def __init__(self, service: str):
        RuntimeError.__init__(
            self,
            f"the connection to the router was lost during a request to the {service} service: "
            "is the router (`tsnav up`) still running?",
        )
        self.service = service


class SystemClient:
    """Requests to sim workers, perception, planner and judge, and event publication."""

    def __init__(self, session: zenoh.Session, namespace: str, timeout_s: float):
        """Subscribes to the namespace's liveliness tokens, those already there included, to know each
        service's live instances; requests wait `timeout_s` unless a stage's budget says otherwise."""
        self.session = session
        self.ns = namespace
        self.timeout = timeout_s
        self._live: dict[str, set[str]] = defaultdict(set)
        self._lock = threading.Lock()
        self._changed = threading.Condition(self._lock)
        self.budgets: dict[str, float] = {}  # key expression -> seconds its requests may take
        self.worker_ids: list[int] = [0]  # the sim workers a run uses (system_for_run sets them)
        # perception's own describer (its `info`, asked by preflight) and whether observations carry
        # the segmentation: None, the sim's default, until a navigator that knows its describer says
        self.perception_describer: str | None = None
        self.segmenter_reading: dict[str, Any] | None = None  # perception's, for run.json (preflight)
        self.segmentation: bool | None = None
        # whether observations carry only their frame number, for perception to fetch (the navigator
        # says, from nav.perception_fetches); off for good once perception has shown it cannot fetch
        self.perception_fetches = False
        self._fetch_refused = False
        self.meter: Meter | None = None  # told each round trip's payload bytes (a benchmark's count)
        self._in_hand: dict[str, int] = defaultdict(int)  # instance -> this client's requests it holds
        self._worker_hosts: dict[int, str | None] = {}  # sim worker -> its host (its `info`), once asked
        self._shunned: dict[str, float] = {}  # instance -> until when it gets no request
        self._had_router = bool(session.info.routers_zid())  # a peer system may run without one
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

    def workers(self, timeout: float = 10.0) -> list[int]:
        """The ids of every sim worker in the namespace, on every host (each answers `sim/*/info`)."""
        found = sim_workers(self.session, self.ns, timeout)
        for w, about in found.items():  # each says its host too: where a perception is near it
            host = about.get("host")
            self._worker_hosts[w] = host if isinstance(host, str) else None
        return sorted(found)

    def close(self) -> None:
        """Undeclares the liveliness subscriber."""
        self._sub.undeclare()

    # ------------------------------------------------------------------ liveliness
    def alive(self, service: str) -> bool:
        """Whether the service has a live instance, as the tokens seen so far tell."""
        with self._lock:
            return bool(self._live[service])

    def router_lost(self) -> bool:
        """Whether this session came through a router and is now linked to nothing: no router (it
        reconnects by itself) and no peer (a peer's direct links to the services outlive the router)."""
        info = self.session.info
        return self._had_router and not info.routers_zid() and not info.peers_zid()

    def wait_for(self, services: list[str], timeout: float) -> list[str]:
        """Waits until each service has a live instance; returns those still missing after `timeout`.

        Without its router a client reaches nothing, and the tokens it still holds may be on their way
        out: then every service counts as missing until the router is back.
        """
        due = time.monotonic() + timeout
        while True:
            lost = self.router_lost()  # asked of Zenoh outside the lock its token callbacks take
            with self._lock:
                missing = list(services) if lost else [s for s in services if not self._live[s]]
                left = due - time.monotonic()
                if not missing or left <= 0:
                    return missing
                self._changed.wait(min(left, ROUTER_POLL_S))  # a router's return sends no token

    def _lapses(self, service: str, within: float = FROZEN_WAIT_S) -> bool:
        """Whether the service's every token goes within `within` seconds: after a silent timeout, this
        tells a frozen process (SIGSTOP, a wedged host: its lease runs out) from a merely slow answer."""
        with self._lock:
            return self._changed.wait_for(lambda: not self._live[service], within)

    def _call(self, service: str, key: str, timeout: float | None = None, /, **fields: Any) -> dict[str, Any]:
        """The service's answer to a request on `key`, within `timeout` or the key's budget, asked again
        while the service is busy. A silence is ServiceGone or RouterLost where a vanished service or lost
        router explains it, else NoReply."""
        if not self.alive(service) and self.wait_for([service], TOKEN_GRACE_S):
            raise RouterLost(service) if self.router_lost() else ServiceGone(service)
        wait = timeout or self.budgets.get(key, self.timeout)
        start = time.monotonic()
        due = start + wait
        pause = BUSY_WAIT_S[0]
        while True:
            try:
                return request(self.session, key, max(0.1, due - time.monotonic()), self.meter, **fields)
            except NoReply as exc:
                waited = time.monotonic() - start
                if self.router_lost():
                    raise RouterLost(service) from exc
                if not self.alive(service):
                    raise ServiceGone(
                        service, f"it vanished during the request, after {waited:.1f} s"
                    ) from exc
                if waited >= wait - 0.5 and self._lapses(service):
                    raise ServiceGone(
                        service,
                        f"it stopped answering ({waited:.1f} s) and its token lapsed: frozen or cut off",
                    ) from exc
                if waited < wait - 0.5:  # Zenoh ended the query early: the route to the service went
                    # a killed process's link closes at once, and the query ends a moment before its
                    # token's deletion arrives: give that moment before calling it anything else
                    if self._lapses(service, ROUTE_GONE_WAIT_S):
                        raise ServiceGone(
                            service, f"its link closed during the request, after {waited:.1f} s"
                        ) from exc
                    raise NoReply(
                        f"{key}: the request ended without an answer after {waited:.1f} s "
                        f"(of the {wait:.1f} s this stage may take)"
                    ) from exc
                raise NoReply(
                    f"{key}: no answer within {waited:.1f} s, the time this stage may take"
                ) from exc
            except RemoteError as exc:
                if exc.code != protocol.BUSY or time.monotonic() + pause >= due:
                    raise
            time.sleep(pause)
            pause = min(2 * pause, BUSY_WAIT_S[1])

    def _shared(self, service: str, key: str, near: str | None = None, /, **fields: Any) -> dict[str, Any]:
        """A request to one instance of a stateless service: of those on host `near` if any (else of
        all), the one with the fewest of this client's requests in hand, past those that left one
        unanswered lately; after a silence, to the next one.
        With no instance known by its token, or one whose instance key nothing serves (an older service
        answers at once with no route), the service's shared key, which every instance serves."""
        wait = self.budgets.get(key, self.timeout)
        tried: list[str] = []
        while (instance := self._pick(service, tried, near)) is not None:
            with self._lock:
                self._in_hand[instance] += 1
            asked = time.monotonic()
            try:
                return self._call(service, protocol.instance_key(key, instance), wait, **fields)
            except NoReply:
                if time.monotonic() - asked < NO_ROUTE_S:
                    break  # nothing serves that key: an instance that only serves the shared one
                with self._lock:
                    self._shunned[instance] = time.monotonic() + SHUN_S
                tried.append(instance)
            finally:
                with self._lock:
                    self._in_hand[instance] -= 1
        if tried:
            raise NoReply(
                f"{key}: no instance of {service} answered within {wait:.1f} s ({', '.join(tried)})"
            )
        return self._call(service, key, wait, **fields)

    def _pick(self, service: str, tried: list[str], near: str | None = None) -> str | None:
        """The live instance of `service` to ask next (on host `near` while one there is left to try),
        or None when there is none left to try."""
        now = time.monotonic()
        with self._lock:
            infos = [protocol.LiveInfo.parse(k) for k in self._live[service]]
            names = {i.instance for i in infos} - set(tried)
            close = {i.instance for i in infos if i.host == near} & names
            names = close or names
            fresh = [n for n in names if self._shunned.get(n, 0.0) <= now] or sorted(names)
            return min(fresh, key=lambda n: (self._in_hand[n], n)) if fresh else None

    def worker_host(self, worker: int) -> str | None:
        """The host of sim worker `worker`, from its `info` (as `workers` found it, else asked once);
        None if it does not say."""
        if worker not in self._worker_hosts:
            try:
                about = self._call("sim", protocol.sim_key(self.ns, worker, "info"), INFO_WAIT_S)
                host = about.get("host")
            except (NoReply, RemoteError):
                host = None
            self._worker_hosts[worker] = host if isinstance(host, str) else None
        return self._worker_hosts[worker]

    # ------------------------------------------------------------------ what the services serve
    def preflight(self, services: tuple[str, ...] = MODEL_SERVICES) -> dict[str, dict[str, Any]]:
        """Each service's `info` (its reasoners, models, budgets, endpoint checks), asked before any
        episode; the stage budgets found become the waits of their requests. A service that does not
        answer `info` (another implementation) keeps the default wait."""
        infos: dict[str, dict[str, Any]] = {}
        for service in services:
            try:
                info = self._call(service, protocol.service_key(self.ns, service, "info"), INFO_TIMEOUT_S)
            except (NoReply, RemoteError):
                continue
            infos[service] = info
            if service == "perception" and isinstance(info.get("describer"), str):
                self.perception_describer = info["describer"]
            if service == "perception" and isinstance(info.get("segmenter"), dict):
                self.segmenter_reading = info["segmenter"]
            for stage, about in (info.get("stages") or {}).items():
                budget = about.get("budget_s")
                if stage in STAGE_OPS and isinstance(budget, int | float):
                    self.budgets[protocol.service_key(self.ns, *STAGE_OPS[stage])] = float(budget)
                elif stage == "describe" and isinstance(budget, int | float):
                    key = protocol.service_key(self.ns, "perception", "candidates")
                    self.budgets[key] = self.timeout + float(budget)
        return infos

    # ------------------------------------------------------------------ sim
    def _seeing(self, panorama: bool) -> dict[str, Any]:
        """An observation request's `panorama`, `pixels` (none when perception fetches the frame) and
        `segmentation` when the run has said (see loop)."""
        return {
            "panorama": panorama,
            **({"pixels": False} if panorama and self.perception_fetches and not self._fetch_refused else {}),
            **({} if self.segmentation is None else {"segmentation": self.segmentation}),
        }

    def reset(self, worker: int, episode: dict[str, Any], panorama: bool = True) -> dict[str, Any]:
        """Starts `episode` on a sim worker; its first observation (with the panorama unless told not to)."""
        return self._call(
            "sim", protocol.sim_key(self.ns, worker, "reset"), episode=episode, **self._seeing(panorama)
        )

    def move_to(self, worker: int, heading: float, distance: float, panorama: bool = True) -> dict[str, Any]:
        """Turns a sim worker to `heading` and drives up to `distance` m; the observation after it,
        with `collided` and `steps`."""
        return self._call(
            "sim",
            protocol.sim_key(self.ns, worker, "act"),
            move_to={"heading": float(heading), "distance": float(distance)},
            **self._seeing(panorama),
        )

    def action(self, worker: int, name: str, panorama: bool = False) -> dict[str, Any]:
        """One low-level action (TURN_LEFT, STOP...) on a sim worker; the observation after it."""
        return self._call(
            "sim", protocol.sim_key(self.ns, worker, "act"), action=name, **self._seeing(panorama)
        )

    def trajectory(self, worker: int) -> dict[str, Any]:
        """Every position a sim worker's agent took since reset, and whether it stopped: what is scored."""
        return self._call("sim", protocol.sim_key(self.ns, worker, "trajectory"))

    def geodesic(
        self, worker: int, goal: tuple[float, float], positions: np.ndarray | None = None
    ) -> np.ndarray:
        """Geodesic metres to `goal` from `positions` (default: the trajectory): ground truth, to score."""
        fields: dict[str, Any] = {"goal": [float(goal[0]), float(goal[1])]}
        if positions is not None:
            fields["positions"] = np.ascontiguousarray(positions, dtype=np.float64).reshape(-1, 2)
        # the first query of a house builds its navigable grid (about a second)
        reply = self._call("sim", protocol.sim_key(self.ns, worker, "geodesic"), self.timeout * 3, **fields)
        return np.asarray(reply["distances"], dtype=np.float64)

    # ------------------------------------------------------------------ perception, planner, judge
    def candidates(
        self,
        panorama: dict[str, Any],
        describer: str = "",
        calls: list[dict[str, Any]] | None = None,
        views: bool = True,
    ) -> list[dict[str, Any]]:
        """The described candidates; a model call the describer made is appended to `calls`. A panorama
        without its pixels is named by its frame, which perception fetches from the sim; if it cannot
        (the sim dropped the frame, an older perception), the panorama goes along as before."""
        fields: dict[str, Any] = {} if views else {"views": "none"}
        if describer:
            fields["describer"] = describer
        key = protocol.service_key(self.ns, "perception", "candidates")
        reply = None
        if not has_pixels(panorama):
            ref = {"worker": int(panorama["worker"]), "frame": int(panorama["frame"])}
            try:  # a perception on the sim's own host, if there is one: the frame then stays on it
                near = self.worker_host(ref["worker"])
                reply = self._shared("perception", key, near, frame=ref, **fields)
            except RemoteError as exc:
                if exc.code not in (protocol.NO_FRAME, protocol.BAD_REQUEST, protocol.MALFORMED):
                    raise
                if exc.code != protocol.NO_FRAME:  # it cannot fetch at all: carry every panorama from now
                    self._fetch_refused = True
                log.warning("perception did not fetch the panorama (%s); sending it along", exc.message)
                panorama = self.frame_again(ref["worker"])
        if reply is None:
            reply = self._shared("perception", key, panorama=panorama, **fields)
        if calls is not None and reply.get("caption_call"):
            calls.append(reply["caption_call"])
        return list(reply["candidates"])

    def pixels(self, panorama: dict[str, Any]) -> dict[str, Any]:
        """The panorama with its pixels: as it is, or fetched from its sim worker by frame number (a
        frame the sim no longer holds is rendered again where the agent stands)."""
        if has_pixels(panorama):
            return panorama
        worker = int(panorama["worker"])
        try:
            key = protocol.sim_key(self.ns, worker, "frame")
            return self._call("sim", key, frame=int(panorama["frame"]))["panorama"]
        except RemoteError as exc:
            if exc.code != protocol.NO_FRAME:
                raise
            return self.frame_again(worker)

    def frame_again(self, worker: int) -> dict[str, Any]:
        """The panorama where the agent stands, rendered again with its pixels (the world is still)."""
        msg = {**self._seeing(True), "pixels": True}
        return self._call("sim", protocol.sim_key(self.ns, worker, "observe"), **msg)["panorama"]

    def forward(self, instruction: str, candidates: list[dict[str, Any]] | None = None) -> dict[str, Any]:
        """The planner's plan: the instruction split into sub-instructions with their landmarks."""
        return self._shared(
            "planner",
            protocol.service_key(self.ns, "planner", "forward"),
            instruction=instruction,
            candidates=candidates or [],
        )

    def now(self, **request_fields: Any) -> dict[str, Any]:
        """The planner's look-now decision: the candidate to go to (or protocol.HERE), why, and whether
        the sub-goal is complete."""
        return self._shared("planner", protocol.service_key(self.ns, "planner", "now"), **request_fields)

    def backward(self, **request_fields: Any) -> dict[str, Any]:
        """The judge's verdict on the current sub-goal: continue, stay, backtrack or look_around."""
        return self._shared("judge", protocol.service_key(self.ns, "judge", "backward"), **request_fields)

    # ------------------------------------------------------------------ events
    def publish(self, episode_id: str, event: dict[str, Any]) -> None:
        """Publishes an event on the episode's events key, for taps and recordings."""
        self.session.put(protocol.events_key(self.ns, episode_id), protocol.encode(event))

    def announce(self, progress: dict[str, Any]) -> None:
        """Publishes an evaluation's progress on `eval/progress`, for the dashboard."""
        self.session.put(protocol.eval_key(self.ns), protocol.encode(progress))


__all__ = ["NoReply", "RemoteError", "ServiceGone", "SystemClient"]

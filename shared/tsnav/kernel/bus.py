"""Zenoh sessions from the configuration, and the small service base every tsnav process uses.

A service is a process with one Zenoh session: it declares its queryables and publishers, a liveliness
token (protocol.LiveInfo) so `tsnav status` and clients see it, and closes cleanly on SIGINT/SIGTERM.
Never fork after a session is open: start services as new processes (`python -m …`).
"""

from __future__ import annotations

import json
import logging
import math
import os
import queue
import re
import signal
import socket
import threading
import time
import traceback
from abc import ABC, abstractmethod
from collections.abc import Callable
from typing import Any

import zenoh

from tsnav import __version__
from tsnav.kernel import protocol, shm
from tsnav.kernel.config import BusConfig, ConfigError, TsnavConfig

log = logging.getLogger("tsnav.kernel.bus")

Handler = Callable[[dict[str, Any]], dict[str, Any]]
# a stateless service's handler: the request map and the monotonic time its answer is due by (or None)
DeadlineHandler = Callable[[dict[str, Any], float | None], dict[str, Any]]


WEDGED_EXIT = 70  # a service's exit code when a handler is stuck (EX_SOFTWARE)


class Expired(Exception):
    """The request's client has given up already: serving it would be wasted (or paid) work."""


def zenoh_config(bus: BusConfig, mode: str | None = None, listen=None, connect=None) -> zenoh.Config:
    """A Zenoh config: the optional JSON5 file first, then mode and explicit endpoints, no multicast."""
    if bus.zenoh_config:
        try:
            conf = zenoh.Config.from_file(bus.zenoh_config)
        except Exception as exc:  # zenoh reports a bad file as a generic error
            raise ConfigError(f"bus.zenoh_config {bus.zenoh_config!r} cannot be used: {exc}") from exc
    else:
        conf = zenoh.Config()
    mode = mode or bus.mode
    if mode not in ("peer", "client", "router"):
        raise ConfigError(f"bus.mode must be peer, client or router, not {mode!r}")
    conf.insert_json5("mode", json.dumps(mode))
    conf.insert_json5("scouting/multicast/enabled", "false")
    connect = list(bus.connect if connect is None else connect)
    listen = list(bus.listen if listen is None else listen)
    if connect:
        conf.insert_json5("connect/endpoints", json.dumps(connect))
    if mode != "client":  # always explicit: Zenoh's peer default listens on every interface
        conf.insert_json5("listen/endpoints", json.dumps(listen))
    conf.insert_json5("transport/shared_memory/enabled", json.dumps(bool(bus.shared_memory)))
    return conf


def open_session(bus: BusConfig, **kw: Any) -> zenoh.Session:
    """A Zenoh session opened with zenoh_config(bus, **kw)."""
    return zenoh.open(zenoh_config(bus, **kw))


def host_name() -> str:
    """This host as liveliness tokens and sim `info` spell it: the host name (protocol chunks allow no
    dots), and for a process in a named network namespace (a simulated host, `ip netns exec NAME`) that
    name too, so that clients tell such hosts apart when they look for what is near."""
    name = socket.gethostname()
    try:
        own = os.stat("/proc/self/ns/net").st_ino
        for entry in os.scandir("/run/netns"):  # where iproute2 keeps its named namespaces
            if entry.stat().st_ino == own:
                name = f"{name}-{entry.name}"
                break
    except OSError:  # no /proc or no named namespaces: the host's own network
        pass
    return re.sub(r"[^A-Za-z0-9_\-]", "-", name)


_logged_internal: set[tuple[str, str]] = set()
TRACEBACK_FRAMES = 6


def _log_internal(key: str, exc: BaseException) -> None:
    """A handler's bug, logged with the last few frames of its traceback the first time it happens at a
    key, and as one line after that: a client repeating a bad request cannot flood the log."""
    where = (key, type(exc).__name__)
    if where in _logged_internal:
        log.error("handler for %s failed again: %s: %s", key, type(exc).__name__, str(exc)[:200])
        return
    _logged_internal.add(where)
    tb = "".join(traceback.format_exception(exc, limit=-TRACEBACK_FRAMES))
    log.error("handler for %s failed (a bug; later ones are logged in one line):\n%s", key, tb.rstrip())


def handle_query(query: zenoh.Query, handler: Handler, shared: shm.SharedFrames | None = None) -> None:
    """Decodes a request, runs the handler, replies; any failure becomes a structured error reply.
    With `shared` (for requests that may be asked again), a reply whose arrays lie in that ring goes
    to a client on this host as a pointer to them (tsnav.kernel.shm).

    The caller must drop its last reference to `query` right after this returns: Zenoh finishes the
    request (and the client's get returns) only when the Query object is dropped; a query kept alive
    delays even a sent reply until the client's timeout (measured: 5 s instead of 3 ms).
    """
    payload = query.payload.to_bytes() if query.payload is not None else b""
    rid = None
    try:
        try:
            msg = protocol.decode(payload)
        except protocol.ProtocolError:
            rid = protocol.request_id_of(payload)  # the error reply still names the request if it can
            raise
        rid = msg.get("id") if isinstance(msg.get("id"), str) else None
        result = handler(msg)
        out = None
        if shared is not None:
            out = shared.encode(protocol.reply_message(rid, result), msg)
        if out is None:
            out = protocol.reply(rid, **result)
    except Expired as exc:
        log.info("dropped request %s to %s unserved: %s", rid, query.key_expr, exc)
        return
    except protocol.ProtocolError as exc:
        out = protocol.error_reply(rid, exc.code, exc.message)
    except Exception as exc:  # the service stays up and says what went wrong
        _log_internal(str(query.key_expr), exc)
        out = protocol.error_reply(rid, protocol.INTERNAL, f"{type(exc).__name__}: {exc}"[:500])
    query.reply(query.key_expr, out)


class RemoteError(Exception):
    """A service answered with a structured error."""

    def __init__(self, key: str, code: str, message: str):
        super().__init__(f"{key}: {code}: {message}")
        self.key, self.code, self.message = key, code, message


class NoReply(Exception):
    """Nobody answered: no service serves the key, or it did not reply in time."""


Meter = Callable[[int, int], None]  # meter(bytes sent, bytes received) after a round trip


def request(
    session: zenoh.Session, key: str, timeout: float, meter: Meter | None = None, /, **fields: Any
) -> dict[str, Any]:
    """One request/reply round trip (the first answer wins); raises RemoteError for an error reply,
    NoReply for silence. `meter`, if given, is told the payload bytes each way.

    The request carries `deadline_s` (the client's wait), so a service drops it unserved once the
    client has given up instead of doing the work for nobody. The first three are positional, so a
    request may carry a field named `key`, `timeout` or `session` (the fuzzer found `key`).

    It names this host too (`shm_host`), so that a sim on the same host may leave a frame's arrays in
    shared memory; a frame that can no longer be read there is asked for again, inline."""
    began = time.monotonic()
    try:
        return _ask(session, key, timeout, meter, {"shm_host": shm.client_host(), **fields}, shm.read_tail)
    except shm.SharedFrameLost as exc:
        log.info("%s: %s; asking again for the reply inline", key, exc)
        left = max(0.1, timeout - (time.monotonic() - began))
        # a pointer in the answer to this one is not followed: its arrays lie outside it, `malformed`
        return _ask(session, key, left, meter, {**fields, "shm_host": None}, None)


def _ask(
    session: zenoh.Session,
    key: str,
    timeout: float,
    meter: Meter | None,
    fields: dict[str, Any],
    shared: Callable[[Any], bytes] | None,
) -> dict[str, Any]:
    rid = protocol.new_request_id()
    payload = protocol.encode({"id": rid, "deadline_s": round(float(timeout), 3), **fields})
    # no consolidation: the first answer is delivered as it comes, so a second instance of a service
    # that hangs (it holds the query) cannot stall the reply of one that answers
    replies = session.get(key, payload=payload, timeout=timeout, consolidation=zenoh.ConsolidationMode.NONE)
    for rep in replies:
        if rep.ok is None:
            raise NoReply(f"{key}: transport error {rep.err.payload.to_bytes()!r}")
        answer = rep.ok.payload.to_bytes()
        if meter is not None:
            meter(len(payload), len(answer))
        msg = protocol.decode(answer, shared)
        if not msg.get("ok"):
            err = msg.get("error") or {}
            raise RemoteError(key, str(err.get("code")), str(err.get("message")))
        return msg
    raise NoReply(f"no reply from {key} within {timeout:.1f} s (is the service running?)")


LISTEN_S = 1.0  # how long a fresh session listens for sim workers at least (tokens and routes arrive)


def gather(session: zenoh.Session, key: str, timeout: float, /, **fields: Any) -> list[dict[str, Any]]:
    """Every answer to a request on `key` (a wildcard asks every matching queryable) within `timeout`:
    the ok replies decoded, error and undecodable replies left out. For discovery (`sim/*/info`)."""
    payload = protocol.encode(
        {"id": protocol.new_request_id(), "deadline_s": round(float(timeout), 3), **fields}
    )
    out = []
    for rep in session.get(key, payload=payload, timeout=timeout, consolidation=zenoh.ConsolidationMode.NONE):
        if rep.ok is None:
            continue
        try:
            msg = protocol.decode(rep.ok.payload.to_bytes())
        except protocol.ProtocolError:
            continue
        if msg.get("ok"):
            out.append(msg)
    return out


def sim_workers(session: zenoh.Session, ns: str, timeout: float = 3.0) -> dict[int, dict[str, Any]]:
    """Every sim worker of the namespace and who serves it ({worker: {worker, instance, since}}).

    A session just opened may not be linked to its router yet, and then knows neither the tokens nor the
    routes (a liveliness get returns nothing at once): it waits for the link, listens at least LISTEN_S
    after it, asking `sim/*/info` again and again, and then until every sim whose liveliness token it
    has seen has answered, or `timeout` has passed."""
    began = time.monotonic()
    while not (list(session.info.routers_zid()) or list(session.info.peers_zid())):
        if time.monotonic() - began >= timeout:  # linked to nothing: no worker can answer
            return {}
        time.sleep(0.05)  # a peer session may open before its link to the router is up
    linked = time.monotonic()
    found: dict[int, dict[str, Any]] = {}
    while True:
        sims = _live_instances(session, ns, "sim")
        for m in gather(session, protocol.every_worker(ns, "info"), min(timeout, 2.0)):
            if isinstance(m.get("worker"), int):
                found[m["worker"]] = m
        answered = {m.get("instance") for m in found.values()}
        if (
            time.monotonic() - linked >= LISTEN_S and sims <= answered
        ) or time.monotonic() - began >= timeout:
            return found
        time.sleep(0.2)


def _live_instances(session: zenoh.Session, ns: str, service: str) -> set[str]:
    names = set()
    for r in session.liveliness().get(protocol.live_selector(ns), timeout=1.0):
        if r.ok is None:
            continue
        try:
            info = protocol.LiveInfo.parse(str(r.ok.key_expr))
        except ValueError:
            continue
        if info.service == service:
            names.add(info.instance)
    return names


class Service(ABC):
    """One tsnav process: subclasses declare their Zenoh entities in start() and release them in stop()."""

    name: str = "service"

    def __init__(self, cfg: TsnavConfig, instance: str | None = None):
        self.cfg = cfg
        self.instance = instance or f"{socket.gethostname()}-{os.getpid()}"
        self.stopping = threading.Event()
        self._in_hand: dict[int, tuple[str, float]] = {}  # serving thread -> (key, when its client gave up)

    def track(self, key: str, msg: dict[str, Any], arrived: float) -> None:
        """Notes that this thread serves a request to `key` now (call untrack() when it is answered)."""
        wait = requested_wait(msg) or self.cfg.bus.timeout_s  # an older client: the default wait
        self._in_hand[threading.get_ident()] = (key, arrived + wait)

    def untrack(self) -> None:
        """Forgets this thread's request once it is answered (the end of track())."""
        self._in_hand.pop(threading.get_ident(), None)

    def wedged(self) -> str | None:
        """Why the service is wedged (a handler still running bus.wedged_after_s past its client's
        deadline: stuck, not slow), or None. Its liveliness token cannot tell: the session still runs."""
        limit = self.cfg.bus.wedged_after_s
        now = time.monotonic()
        for key, due in list(self._in_hand.values()):
            if limit > 0 and now > due + limit:
                return f"a handler of {key} is still running {now - due:.0f} s after its client gave up"
        return None

    @abstractmethod
    def start(self, session: zenoh.Session) -> None:
        """Declares the service's Zenoh entities (queryables, publishers) on `session`."""
        ...

    def stop(self) -> None:  # noqa: B027 - optional hook
        """Releases what start() declared (called before the session closes)."""

    def live_info(self) -> protocol.LiveInfo:
        """The liveliness token this instance announces itself with, started now."""
        return protocol.LiveInfo(
            self.cfg.bus.namespace,
            self.name,
            self.instance,
            host_name(),
            os.getpid(),
            __version__,
            int(time.time()),
        )

    def run(self) -> int:
        """Serves until SIGINT/SIGTERM; returns the process exit code."""
        for sig in (signal.SIGINT, signal.SIGTERM):
            signal.signal(sig, lambda *_: self.stopping.set())
        session = open_session(self.cfg.bus)
        try:
            self.start(session)
            token = session.liveliness().declare_token(self.live_info().key)
            log.info("%s %s serving in namespace %s", self.name, self.instance, self.cfg.bus.namespace)
            while not self.stopping.wait(1.0):
                why = self.wedged()
                if why is not None:  # a thread cannot be unstuck: leave, so a supervisor starts a new one
                    log.error("%s %s is wedged: %s; exiting (code %d) to be restarted", self.name,
                              self.instance, why, WEDGED_EXIT)  # fmt: skip
                    token.undeclare()
                    return WEDGED_EXIT
            token.undeclare()
            self.stop()
        finally:
            session.close()
        log.info("%s %s stopped", self.name, self.instance)
        return 0


def requested_wait(msg: dict[str, Any]) -> float | None:
    """The request's `deadline_s` (how long its client waits), None when absent or not a positive number."""
    wait = msg.get("deadline_s")
    if isinstance(wait, bool) or not isinstance(wait, int | float) or not math.isfinite(wait) or wait <= 0:
        return None
    return float(wait)


def deadline_of(msg: dict[str, Any], arrived: float) -> float | None:
    """When a request's answer is due (monotonic), from its `deadline_s` and when it arrived; Expired when
    that has passed. A request without one (an older client) has no deadline."""
    wait = requested_wait(msg)
    if wait is None:
        return None
    late = time.monotonic() - (arrived + wait)
    if late > 0:
        raise Expired(f"its client stopped waiting {late:.1f} s ago (deadline_s {wait:g})")
    return arrived + max(wait - protocol.REPLY_MARGIN_S, wait / 2)


class QueuedService(Service):
    """A stateless service whose requests wait in a bounded inbox for `concurrency()` worker threads.

    Subclasses return {key expression: handler(msg, deadline)} from routes(); the Zenoh callbacks only
    queue the queries, so a slow handler never blocks Zenoh's threads. A full inbox is answered `busy`
    at once (the client backs off and asks again); a request whose client has already given up is
    dropped unserved, so no paid model call is made for nobody.
    """

    @abstractmethod
    def routes(self, session: zenoh.Session) -> dict[str, DeadlineHandler]:
        """The service's handlers by key expression, each called with the request and its deadline."""
        ...

    def concurrency(self) -> int:
        """Requests served at once (worker threads)."""
        return 1

    def inbox_size(self) -> int:
        """Requests that may wait for a worker; one more is answered busy."""
        return 64

    def start(self, session: zenoh.Session) -> None:
        """Declares a queryable per route and starts the worker threads that serve the inbox."""
        shared = self.routes(session)
        # each route on its own key too, so that a client can send a request to this instance alone
        self._handlers = {**shared, **{protocol.instance_key(k, self.instance): h for k, h in shared.items()}}
        self._workers_n = max(1, self.concurrency())
        self._inbox_n = max(1, self.inbox_size())
        self._inbox: queue.Queue = queue.Queue()
        # requests admitted and not yet answered (in service or waiting): counted on admission, so a
        # burst is admitted up to workers + inbox however fast the workers wake to take them
        self._load = 0
        self._load_lock = threading.Lock()
        self._queryables = [
            session.declare_queryable(key, lambda q, k=key: self._admit(k, q)) for key in self._handlers
        ]
        self._workers = [
            threading.Thread(target=self._serve, name=f"{self.name}-worker-{i}", daemon=True)
            for i in range(self._workers_n)
        ]
        for w in self._workers:
            w.start()
        log.info(
            "%s serves %d request(s) at once, %d waiting at most",
            self.name,
            self._workers_n,
            self._inbox_n,
        )

    def _admit(self, key: str, query: zenoh.Query) -> None:
        with self._load_lock:
            admitted = self._load < self._workers_n + self._inbox_n
            self._load += admitted
        if admitted:
            self._inbox.put((key, query, time.monotonic()))
        else:
            payload = query.payload.to_bytes() if query.payload is not None else b""
            query.reply(
                query.key_expr,
                protocol.error_reply(
                    protocol.request_id_of(payload),
                    protocol.BUSY,
                    f"{self.name} {self.instance} is serving {self._workers_n} request(s) with "
                    f"{self._inbox_n} waiting; ask again shortly",
                ),
            )

    def _serve(self) -> None:
        while not self.stopping.is_set():
            try:
                key, query, arrived = self._inbox.get(timeout=0.2)
            except queue.Empty:
                continue
            handler = self._handlers[key]

            def serve(msg: dict[str, Any], h=handler, k=key, t=arrived) -> dict[str, Any]:
                self.track(k, msg, t)
                began = time.perf_counter()
                out = h(msg, deadline_of(msg, t))
                served_ms = round(1000 * (time.perf_counter() - began), 3)  # in the handler, not waiting
                return {**out, "served_by": self.instance, "served_ms": served_ms}

            try:
                handle_query(query, serve)
            finally:
                del query  # finishes the request: see handle_query
                self.untrack()
                with self._load_lock:
                    self._load -= 1

    def stop(self) -> None:
        """Undeclares the queryables and waits up to 5 s for each worker thread."""
        for q in self._queryables:
            q.undeclare()
        for w in self._workers:
            w.join(timeout=5)

"""The sim service: N independent worlds on Zenoh, each serving reset / act / observe for one episode.

Worker ids are unique in a namespace across hosts: a starting sim asks `sim/*/info` who serves which
worker and takes the lowest free ids (or `sim.first_worker`'s), so a second sim on another host adds
workers instead of serving worker 0 in lockstep with the first.

Each worker is a thread that owns its World (MuJoCo model, EGL context): requests for
`tsnav/<ns>/sim/<worker>/{reset,act,observe}` are queued by the Zenoh callback and served in order by
that thread, which also replies, so OpenGL is only ever used from the thread that created it. The
payloads are in docs/PROTOCOL.md.
"""

from __future__ import annotations

import logging
import queue
import threading
import time

import zenoh

from tsnav.kernel import protocol, shm
from tsnav.kernel.bus import Service, gather, handle_query, host_name, sim_workers
from tsnav.kernel.errors import UserError
from tsnav.services.sim.core import FRAMES_KEPT, SimWorker, pose_dict

log = logging.getLogger(__name__)


OPS = (
    "reset",
    "act",
    "observe",
    "trajectory",
    "geodesic",
    "frame",
)  # a worker's queryables; `info` is answered apart
# replies whose arrays may stay in shared memory, for they may be asked again (tsnav.kernel.shm): a
# `frame`, and an `observe`, which renders the same still world again; an `act` would move twice
SHARED_OPS = ("frame", "observe")
DISCOVER_S = 10.0  # how long a starting sim waits at most for the other sims' workers to say who they are (as soon as all have, it goes on)
SETTLE_S = 0.5  # how long it waits before it looks again for a sim that took the same ids at once
SETTLE_ROUNDS = 4


class SimService(Service):
    name = "sim"

    def start(self, session: zenoh.Session) -> None:
        """Claims worker ids no other sim in the namespace serves (or sim.first_worker's), then starts a
        thread per worker, each with its queryables and pose and panorama publishers."""
        ns = self.cfg.bus.namespace
        self.since = time.time()
        self._threads: list[threading.Thread] = []
        self._queryables = []
        self._claims: dict[int, object] = {}  # worker id -> its `info` queryable
        for w in self._claim(session, ns):
            self._start_worker(session, ns, w)
        log.info("sim %s serves worker(s) %s", self.instance, ", ".join(map(str, sorted(self._claims))))

    # -- worker ids, unique in the namespace across hosts (docs/PROTOCOL.md, sim/<worker>/info)
    def _claim(self, session: zenoh.Session, ns: str) -> list[int]:
        """The ids this sim's workers take: the lowest free ones, found by asking every worker of the
        namespace who it is; then asked again after SETTLE_S, in case another sim started at once and
        took some of the same (the one that started later, by time and then name, moves)."""
        n, first = self.cfg.sim.workers, self.cfg.sim.first_worker
        taken = sim_workers(session, ns, DISCOVER_S)
        if first >= 0:
            ids = list(range(first, first + n))
            clash = [w for w in ids if w in taken]
            if clash:
                who = taken[clash[0]].get("instance")
                raise UserError(
                    f"sim worker {clash[0]} is served already by sim {who}: choose another "
                    "sim.first_worker, or leave it at -1 to take free ids"
                )
        else:
            ids = _lowest_free(set(taken), n)
        for w in ids:
            self._claims[w] = self._declare_info(session, ns, w)
        if first >= 0:
            return ids
        me = (self.since, self.instance)
        others = set(taken)  # every id another sim is known to serve
        for _ in range(SETTLE_ROUNDS):  # three sims at once: the moves themselves may meet again
            time.sleep(SETTLE_S)
            moved = False
            for w in list(ids):
                rivals = gather(session, protocol.sim_key(ns, w, "info"), DISCOVER_S)
                if any((m["since"], m["instance"]) < me for m in rivals if m["instance"] != self.instance):
                    others.add(w)
                    self._claims.pop(w).undeclare()
                    fresh = _lowest_free(others | set(self._claims), 1)[0]
                    self._claims[fresh] = self._declare_info(session, ns, fresh)
                    ids[ids.index(w)], moved = fresh, True
            if not moved:
                break
        return ids

    def _declare_info(self, session: zenoh.Session, ns: str, w: int):
        """`sim/<w>/info`, answered at once from the Zenoh thread: who serves worker w."""
        key = protocol.sim_key(ns, w, "info")
        about = {"worker": w, "instance": self.instance, "since": self.since, "host": host_name()}

        def answer(query: zenoh.Query) -> None:
            rid = protocol.request_id_of(query.payload.to_bytes() if query.payload is not None else b"")
            query.reply(key, protocol.reply(rid, **about))

        return session.declare_queryable(key, answer)

    def _start_worker(self, session: zenoh.Session, ns: str, w: int) -> None:
        worker = SimWorker(w, self.cfg.sim)
        pose_pub = session.declare_publisher(protocol.sim_key(ns, w, "pose"))
        pano_pub = session.declare_publisher(
            protocol.sim_key(ns, w, "panorama"), congestion_control=zenoh.CongestionControl.BLOCK
        )
        worker.on_step = lambda pose, pub=pose_pub, wk=worker: pub.put(
            protocol.encode({"episode_id": wk.episode_id, "pose": pose_dict(pose)})
        )
        inbox: queue.Queue = queue.Queue()
        for op in OPS:
            self._queryables.append(session.declare_queryable(protocol.sim_key(ns, w, op), inbox.put))
        thread = threading.Thread(
            target=self._serve, args=(worker, inbox, pano_pub), name=f"sim-worker-{w}", daemon=True
        )
        thread.start()
        self._threads.append(thread)

    def _serve(self, worker: SimWorker, inbox: queue.Queue, pano_pub) -> None:
        """A worker thread's loop: answers its queued queries in order until the service stops, publishing
        each new panorama if configured, then closes the worker. With bus.shared_memory, panoramas are
        rendered into the thread's ring in /dev/shm, and a `frame` or `observe` reply to a client on
        this host points there."""
        ring = shm.SharedFrames(FRAMES_KEPT + 2) if self.cfg.bus.shared_memory and shm.HOST else None
        worker.ring = ring
        try:
            while not self.stopping.is_set():
                try:
                    query = inbox.get(timeout=0.2)
                except queue.Empty:
                    continue
                key = str(query.key_expr)
                op, arrived = key.rsplit("/", 1)[-1], time.monotonic()

                def serve(msg: dict, op=op, key=key, t=arrived) -> dict:
                    self.track(key, msg, t)
                    return worker.handle(op, msg)

                try:
                    handle_query(query, serve, ring if op in SHARED_OPS else None)
                finally:
                    del query  # finishes the request: see handle_query
                    self.untrack()
                if worker.last_panorama is not None and self.cfg.sim.publish_panorama:
                    if pano_pub.matching_status.matching:  # 4 MB encoded and sent for nobody, else
                        pano_pub.put(protocol.encode(worker.last_panorama))
                    worker.last_panorama = None
        finally:
            worker.close()
            if ring is not None:
                ring.close()

    def stop(self) -> None:
        """Undeclares the queryables and waits a few seconds for the worker threads."""
        for q in [*self._queryables, *self._claims.values()]:
            q.undeclare()
        for t in self._threads:
            t.join(timeout=5)


def _lowest_free(used: set[int], n: int) -> list[int]:
    """The n lowest non-negative ids not in `used`."""
    out, w = [], 0
    while len(out) < n:
        if w not in used:
            out.append(w)
        w += 1
    return out

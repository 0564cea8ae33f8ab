"""The sim service: N independent worlds on Zenoh, each serving reset / act / observe for one episode.

Each worker is a thread that owns its World (MuJoCo model, EGL context): requests for
`tsnav/<ns>/sim/<worker>/{reset,act,observe}` are queued by the Zenoh callback and served in order by
that thread, which also replies, so OpenGL is only ever used from the thread that created it. The
payloads are in docs/PROTOCOL.md.
"""

from __future__ import annotations

import queue
import threading
import time

import zenoh

from tsnav.kernel import protocol
from tsnav.kernel.bus import Service, handle_query
from tsnav.services.sim.core import SimWorker, pose_dict


class SimService(Service):
    name = "sim"

    def start(self, session: zenoh.Session) -> None:
        """Starts a thread per configured worker, each with a queryable and pose and panorama publishers."""
        ns = self.cfg.bus.namespace
        self._threads: list[threading.Thread] = []
        self._queryables = []
        for w in range(self.cfg.sim.workers):
            worker = SimWorker(w, self.cfg.sim)
            pose_pub = session.declare_publisher(protocol.sim_key(ns, w, "pose"))
            pano_pub = session.declare_publisher(
                protocol.sim_key(ns, w, "panorama"), congestion_control=zenoh.CongestionControl.BLOCK
            )
            worker.on_step = lambda pose, pub=pose_pub, wk=worker: pub.put(
                protocol.encode({"episode_id": wk.episode_id, "pose": pose_dict(pose)})
            )
            inbox: queue.Queue = queue.Queue()
            queryable = session.declare_queryable(f"{protocol.ROOT}/{ns}/sim/{w}/*", inbox.put)
            self._queryables.append(queryable)
            thread = threading.Thread(
                target=self._serve, args=(worker, inbox, pano_pub), name=f"sim-worker-{w}", daemon=True
            )
            thread.start()
            self._threads.append(thread)

    def _serve(self, worker: SimWorker, inbox: queue.Queue, pano_pub) -> None:
        """A worker thread's loop: answers its queued queries in order until the service stops, publishing
        each new panorama if configured, then closes the worker."""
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
                    handle_query(query, serve)
                finally:
                    del query  # finishes the request: see handle_query
                    self.untrack()
                if worker.last_panorama is not None and self.cfg.sim.publish_panorama:
                    pano_pub.put(protocol.encode(worker.last_panorama))
                    worker.last_panorama = None
        finally:
            worker.close()

    def stop(self) -> None:
        """Undeclares the queryables and waits a few seconds for the worker threads."""
        for q in self._queryables:
            q.undeclare()
        for t in self._threads:
            t.join(timeout=5)

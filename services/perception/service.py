"""The perception service: a stateless `tsnav/<ns>/perception/candidates` queryable.

Requests are served by one worker thread (the work is CPU-bound and the core keeps no state), queued
by the Zenoh callback; several instances, on one host or several, each declare the same queryable.
"""

from __future__ import annotations

import queue
import threading

import zenoh

from tsnav import protocol
from tsnav.bus import Service, handle_query
from tsnav.services.perception.core import Perception


class PerceptionService(Service):
    name = "perception"

    def start(self, session: zenoh.Session) -> None:
        self.core = Perception(self.cfg.perception)
        self._inbox: queue.Queue = queue.Queue()
        key = protocol.service_key(self.cfg.bus.namespace, "perception", "candidates")
        self._queryable = session.declare_queryable(key, self._inbox.put)
        self._thread = threading.Thread(target=self._serve, name="perception", daemon=True)
        self._thread.start()

    def _serve(self) -> None:
        while not self.stopping.is_set():
            try:
                query = self._inbox.get(timeout=0.2)
            except queue.Empty:
                continue
            handle_query(query, lambda msg: {**self.core.candidates(msg), "served_by": self.instance})
            del query  # finishes the request: see handle_query

    def stop(self) -> None:
        self._queryable.undeclare()
        self._thread.join(timeout=5)

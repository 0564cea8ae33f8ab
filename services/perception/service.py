"""The perception service: stateless `perception/candidates` and `perception/info` queryables.

Requests wait in a bounded inbox for `concurrency` worker threads: one by default, as the work is
CPU-bound, and `llm.concurrency` with the mllm describer, whose time goes into waiting for the model.
A request that names a sim frame instead of carrying the panorama has it fetched from that sim worker
(`sim/<worker>/frame`) over this service's own session: the panorama then never crosses the
navigator's link.
"""

from __future__ import annotations

import time
from typing import Any

import zenoh

from tsnav.kernel import protocol
from tsnav.kernel.bus import NoReply, QueuedService, RemoteError, request
from tsnav.services.perception.core import Perception

FETCH_WAIT_S = 10.0  # the longest a frame fetch waits for its sim (a worker answers in milliseconds)


class PerceptionService(QueuedService):
    name = "perception"

    def concurrency(self) -> int:
        """The core's concurrency: worker threads."""
        return self.core.concurrency()

    def inbox_size(self) -> int:
        """Requests that may wait for a worker (perception.inbox)."""
        return self.cfg.perception.inbox

    def routes(self, session: zenoh.Session) -> dict[str, object]:
        """The candidates and info keys, each with its core handler."""
        ns = self.cfg.bus.namespace
        return {
            protocol.service_key(ns, "perception", "candidates"): self.core.candidates,
            protocol.service_key(ns, "perception", "info"): self.core.info,
        }

    def start(self, session: zenoh.Session) -> None:
        """Builds the perception core, then starts the queued service."""
        self.session = session
        self.core = Perception(self.cfg.perception, self.cfg.llm, fetch=self.fetch)
        super().start(session)

    def fetch(self, worker: int, frame: int, deadline: float | None) -> dict[str, Any]:
        """Panorama `frame` of sim `worker`, within the request's deadline; a sim that does not give
        it is a `no_frame` error, on which the navigator sends the panorama itself."""
        left = FETCH_WAIT_S if deadline is None else min(FETCH_WAIT_S, deadline - time.monotonic())
        key = protocol.sim_key(self.cfg.bus.namespace, worker, "frame")
        try:
            return request(self.session, key, max(0.1, left), frame=frame)["panorama"]
        except NoReply as exc:
            raise protocol.ProtocolError(
                protocol.NO_FRAME, f"sim worker {worker} gave no frame {frame} within {left:.1f} s"
            ) from exc
        except RemoteError as exc:
            raise protocol.ProtocolError(protocol.NO_FRAME, exc.message) from exc

"""The perception service: stateless `perception/candidates` and `perception/info` queryables.

Requests wait in a bounded inbox for `concurrency` worker threads: one by default, as the work is
CPU-bound, and `llm.concurrency` with the mllm describer, whose time goes into waiting for the model.
"""

from __future__ import annotations

import zenoh

from tsnav.kernel import protocol
from tsnav.kernel.bus import QueuedService
from tsnav.services.perception.core import Perception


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
        self.core = Perception(self.cfg.perception, self.cfg.llm)
        super().start(session)

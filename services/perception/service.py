"""The perception service: a stateless `tsnav/<ns>/perception/candidates` queryable.

Requests are served in order by one worker thread (the work is CPU-bound and the core keeps no
state); several instances, on one host or several, each declare the same queryable and Zenoh spreads
the requests over them.
"""

from __future__ import annotations

import zenoh

from tsnav import protocol
from tsnav.bus import QueuedService
from tsnav.services.perception.core import Perception


class PerceptionService(QueuedService):
    name = "perception"

    def routes(self, session: zenoh.Session) -> dict[str, object]:
        core = Perception(self.cfg.perception, self.cfg.llm)
        return {protocol.service_key(self.cfg.bus.namespace, "perception", "candidates"): core.candidates}

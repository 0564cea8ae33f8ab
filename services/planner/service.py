"""The planner service: `planner/forward`, `planner/now` and `planner/info` queryables (stateless)."""

from __future__ import annotations

import zenoh

from tsnav.kernel import protocol
from tsnav.kernel.bus import QueuedService
from tsnav.services.planner.core import Planner


class PlannerService(QueuedService):
    name = "planner"

    def concurrency(self) -> int:
        """The planner core's concurrency."""
        return self.core.concurrency()

    def inbox_size(self) -> int:
        """planner.inbox: requests that may wait for a worker."""
        return self.cfg.planner.inbox

    def routes(self, session: zenoh.Session) -> dict[str, object]:
        """The `planner/forward`, `planner/now` and `planner/info` keys, each with its handler on the core."""
        ns = self.cfg.bus.namespace
        return {
            protocol.service_key(ns, "planner", "forward"): self.core.forward,
            protocol.service_key(ns, "planner", "now"): self.core.now,
            protocol.service_key(ns, "planner", "info"): self.core.info,
        }

    def start(self, session: zenoh.Session) -> None:
        """Builds the planner core (and its backends), then starts the queryables and workers."""
        self.core = Planner(self.cfg.planner, self.cfg.llm)
        super().start(session)

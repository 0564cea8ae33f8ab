"""The planner service: `planner/forward` and `planner/now` queryables (stateless)."""

from __future__ import annotations

import zenoh

from tsnav import protocol
from tsnav.bus import QueuedService
from tsnav.services.planner.core import Planner


class PlannerService(QueuedService):
    name = "planner"

    def routes(self, session: zenoh.Session) -> dict[str, object]:
        core = Planner(self.cfg.planner, self.cfg.llm)
        ns = self.cfg.bus.namespace
        return {
            protocol.service_key(ns, "planner", "forward"): core.forward,
            protocol.service_key(ns, "planner", "now"): core.now,
        }

"""The judge service: the `judge/backward` queryable (stateless). Its core is tsnav.services.planner.core.Judge,
which shares the planner's backends and schemas."""

from __future__ import annotations

import zenoh

from tsnav import protocol
from tsnav.bus import QueuedService
from tsnav.services.planner.core import Judge


class JudgeService(QueuedService):
    name = "judge"

    def routes(self, session: zenoh.Session) -> dict[str, object]:
        core = Judge(self.cfg.judge, self.cfg.llm)
        return {protocol.service_key(self.cfg.bus.namespace, "judge", "backward"): core.backward}

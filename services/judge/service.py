"""The judge service: the `judge/backward` and `judge/info` queryables (stateless)."""

from __future__ import annotations

import zenoh

from tsnav import protocol
from tsnav.bus import QueuedService
from tsnav.services.judge.core import Judge


class JudgeService(QueuedService):
    name = "judge"

    def concurrency(self) -> int:
        return self.core.concurrency()

    def inbox_size(self) -> int:
        return self.cfg.judge.inbox

    def routes(self, session: zenoh.Session) -> dict[str, object]:
        ns = self.cfg.bus.namespace
        return {
            protocol.service_key(ns, "judge", "backward"): self.core.backward,
            protocol.service_key(ns, "judge", "info"): self.core.info,
        }

    def start(self, session: zenoh.Session) -> None:
        self.core = Judge(self.cfg.judge, self.cfg.llm)
        super().start(session)

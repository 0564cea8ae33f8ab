"""The judge service: the `judge/backward` and `judge/info` queryables (stateless)."""

from __future__ import annotations

import zenoh

from tsnav.kernel import protocol
from tsnav.kernel.bus import QueuedService
from tsnav.services.judge.core import Judge


class JudgeService(QueuedService):
    name = "judge"

    def concurrency(self) -> int:
        """The judge core's concurrency."""
        return self.core.concurrency()

    def inbox_size(self) -> int:
        """judge.inbox: audits that may wait for a worker."""
        return self.cfg.judge.inbox

    def routes(self, session: zenoh.Session) -> dict[str, object]:
        """The `judge/backward` and `judge/info` keys, each with its handler on the judge core."""
        ns = self.cfg.bus.namespace
        return {
            protocol.service_key(ns, "judge", "backward"): self.core.backward,
            protocol.service_key(ns, "judge", "info"): self.core.info,
        }

    def start(self, session: zenoh.Session) -> None:
        """Builds the judge core (and its backend), then starts the queryables and workers."""
        self.core = Judge(self.cfg.judge, self.cfg.llm)
        super().start(session)

"""The `llm` service: llama.cpp engines (and the proxy in front of several) supervised by one process.

The engines start and load the model before this process opens its Zenoh session (new processes,
never a fork of a Python holding one), so the liveliness token means "the model answers". A watcher
checks them every second: when one dies the service exits non-zero, and `tsnav up` restarts it.
"""

from __future__ import annotations

import logging
import signal
import threading
from typing import TYPE_CHECKING

import zenoh

from tsnav.kernel.bus import Service
from tsnav.kernel.config import TsnavConfig
from tsnav.services.llm import core

if TYPE_CHECKING:
    from tsnav.services.llm.proxy import ProxyServer

log = logging.getLogger("tsnav.services.llm")


class LLMServerService(Service):
    name = "llm"

    def __init__(self, cfg: TsnavConfig, instance: str | None = None):
        super().__init__(cfg, instance)
        self.engines: list[core.Engine] = []
        self.proxy: ProxyServer | None = None  # in front of the engines when parallel > 1
        self.exit_code = 0
        self.watcher: threading.Thread | None = None

    def run(self) -> int:
        """Starts the engines and waits for the model, then serves as every service does (Service.run)."""
        for sig in (signal.SIGINT, signal.SIGTERM):  # a stop during the load still stops the engines
            signal.signal(sig, lambda *_: self.stopping.set())
        server = self.cfg.llm.server
        core.check_installed()
        plan = core.plan_server(server, self.cfg.llm.model)
        try:
            self._launch(plan)
            if not core.wait_ready(plan.health_urls, self.check_alive, server.ready_timeout_s, self.stopping):
                return 0
            log.info("%s answers at %s (%d engine(s))", plan.alias, plan.base_url, len(self.engines))
            code = super().run()
        except core.EngineFailed as exc:
            log.error("the model server did not come up: %s", exc)
            return 1
        finally:
            self.stop()
        return self.exit_code or code

    def _launch(self, plan: core.ServerPlan) -> None:
        many = plan.proxied
        for k, spec in enumerate(plan.engines):
            self.engines.append(core.Engine(spec, f"engine {k}" if many else "engine"))
        if many:
            from tsnav.services.llm.proxy import ProxyServer  # starlette, uvicorn, httpx2: only when needed

            self.proxy = ProxyServer([e.url for e in plan.engines], plan.host, plan.port)

    def check_alive(self) -> None:
        """EngineFailed naming the first engine (or the proxy) that is gone."""
        for engine in self.engines:
            engine.check()
        if self.proxy is not None:
            self.proxy.check()

    def start(self, session: zenoh.Session) -> None:
        """Starts the watcher that stops the service (exit code 1) when an engine or the proxy dies."""
        self.watcher = threading.Thread(target=self._watch, name="llm-watcher", daemon=True)
        self.watcher.start()

    def _watch(self) -> None:
        while not self.stopping.wait(1.0):
            try:
                self.check_alive()
            except core.EngineFailed as exc:
                if not self.stopping.is_set():  # not part of a requested stop
                    log.error("exiting so that tsnav up restarts the model server: %s", exc)
                    self.exit_code = 1
                    self.stopping.set()
                return

    def stop(self) -> None:
        """Terminates the engines (SIGKILL after 5 s) and the proxy; safe to call twice."""
        core.stop_engines(self.engines, grace_s=5.0)
        if self.proxy is not None:
            self.proxy.stop()

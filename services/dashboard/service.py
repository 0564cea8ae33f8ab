"""The dashboard service: subscribes to the bus as a monitor does and serves the page (tsnav.services.dashboard.app).

It never queries or publishes anything but its liveliness token: a page cannot drive a run, and with
`--secure` it holds the `dashboard` role, a monitor's rights.
"""

from __future__ import annotations

import logging
import socket
import threading

import uvicorn
import zenoh

from tsnav.kernel import protocol
from tsnav.kernel.bus import Service
from tsnav.kernel.errors import UserError
from tsnav.services.dashboard.app import make_app
from tsnav.services.dashboard.core import Board

log = logging.getLogger(__name__)
OTHERS_WAIT_S = 2.0  # how long start() waits for another service's token before saying it waits


class DashboardService(Service):
    name = "dashboard"

    def start(self, session: zenoh.Session) -> None:
        """Binds the page's port (a clear error when taken), subscribes, and starts the picture and web
        server threads."""
        cfg, ns = self.cfg.dashboard, self.cfg.bus.namespace
        sock = _listen(cfg.host, cfg.port)
        self.board = board = Board(ns, cfg.max_episodes)
        root = f"{protocol.ROOT}/{ns}"

        def raw(handler):
            return lambda sample: handler(str(sample.key_expr), sample.payload.to_bytes())

        self._subs = [
            session.declare_subscriber(f"{root}/episode/*/events", raw(board.on_event)),
            session.declare_subscriber(f"{root}/sim/*/pose", raw(board.on_pose)),
            session.declare_subscriber(f"{root}/sim/*/panorama", raw(board.on_panorama)),
            session.declare_subscriber(
                protocol.eval_key(ns), lambda s: board.on_progress(s.payload.to_bytes())
            ),
            session.liveliness().declare_subscriber(
                protocol.live_selector(ns),
                lambda s: board.on_live(str(s.key_expr), s.kind == zenoh.SampleKind.DELETE),
                history=True,
            ),
        ]
        self._pictures = threading.Thread(target=self._draw, name="dashboard-pictures", daemon=True)
        self._pictures.start()
        server_cfg = uvicorn.Config(
            make_app(board, cfg.push_hz, self.stopping),
            log_level="warning",
            lifespan="off",
            timeout_graceful_shutdown=2,
        )
        self._server = uvicorn.Server(server_cfg)
        self._web = threading.Thread(
            target=self._server.run, kwargs={"sockets": [sock]}, name="dashboard-web", daemon=True
        )
        self._web.start()
        host, port = sock.getsockname()[:2]
        log.info("dashboard on http://%s:%d/ (namespace %s)", host, port, ns)

    def _draw(self) -> None:
        """The picture thread: the newest panorama of each worker, and new houses' maps, at frame_hz;
        first it says so when no other service is live yet."""
        if not self.stopping.wait(OTHERS_WAIT_S) and not self.board.others_live():
            ns = self.cfg.bus.namespace
            log.info(
                "no tsnav service is live on namespace %s yet: waiting for one (the page says so too)", ns
            )
        period = 1.0 / self.cfg.dashboard.frame_hz
        while not self.stopping.wait(period):
            try:
                for payload in self.board.take_panoramas():
                    self.board.draw(payload)
                self.board.draw_maps()
            except Exception:  # a picture is never worth the dashboard: say so, go on
                log.exception("a picture could not be drawn")

    def stop(self) -> None:
        """Ends the page's streams and the web server, then the subscriptions."""
        self.stopping.set()
        self._server.should_exit = True
        self._web.join(5.0)
        for sub in self._subs:
            sub.undeclare()


def _listen(host: str, port: int) -> socket.socket:
    """The page's listening socket, bound here so that a taken port is a clear error, not a log line."""
    family = socket.AF_INET6 if ":" in host else socket.AF_INET
    sock = socket.socket(family, socket.SOCK_STREAM)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
    try:
        sock.bind((host, port))
    except OSError as exc:
        sock.close()
        raise UserError(f"the dashboard cannot listen on {host}:{port}: {exc.strerror or exc}") from exc
    sock.listen(64)
    return sock

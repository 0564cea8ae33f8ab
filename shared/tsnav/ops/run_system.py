"""The system a navigator run uses: the one already running, or one brought up for the run.

As `dora run` does: with no router answering at `bus.connect`, `tsnav nav` / `tsnav eval` start a
router and the four services on this machine (on a free port, in a namespace of their own), say so,
and stop them afterwards. With a system running (`tsnav up`, here or across hosts) they use it, and
say what is missing if it lacks a service or sim workers.
"""

from __future__ import annotations

import os
import tempfile
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import replace
from pathlib import Path

from tsnav.evaluation.evaluate import REQUIRED
from tsnav.kernel import protocol
from tsnav.kernel.bus import NoReply, RemoteError, open_session, request
from tsnav.kernel.config import TsnavConfig, to_toml
from tsnav.kernel.errors import UserError
from tsnav.navigator.client import SystemClient
from tsnav.ops import local

ARRIVAL_S = 10.0  # how long a running system's missing services are waited for (a fresh `tsnav up`)


def _open_client(cfg: TsnavConfig):
    """A client session to the configured router, or None when nothing answers there."""
    try:
        return open_session(cfg.bus, mode="client")
    except Exception:  # zenoh.ZError: no router at the endpoints
        return None


def _has_worker(session, ns: str, worker: int) -> bool:
    try:
        request(session, protocol.sim_key(ns, worker, "observe"), 2.0, panorama=False)
    except RemoteError:
        return True  # it answered (no_episode): the worker exists
    except NoReply:
        return False
    return True


@contextmanager
def system_for_run(
    cfg: TsnavConfig, workers: int, say: Callable[[str], None], log_dir: Path | None = None
) -> Iterator[SystemClient]:
    """A client of a system with every service and at least `workers` sim workers."""
    where = ", ".join(cfg.bus.connect)
    session = _open_client(cfg)
    if session is not None:
        client = SystemClient(session, cfg.bus.namespace, cfg.bus.timeout_s)
        try:
            missing = client.wait_for(list(REQUIRED), ARRIVAL_S)
            if missing:
                raise UserError(
                    f"the tsnav system at {where} (namespace {cfg.bus.namespace!r}) has no "
                    f"{', '.join(missing)} service: start it with `tsnav up`, or `tsnav serve "
                    f"{missing[0]} --connect {cfg.bus.connect[0]}` on another host"
                )
            absent = [w for w in range(workers) if not _has_worker(session, cfg.bus.namespace, w)]
            if absent:
                raise UserError(
                    f"--parallel {workers} needs sim workers 0-{workers - 1}, but worker {absent[0]} does "
                    f"not answer: restart the sim with `tsnav up --workers {workers}`"
                )
            say(f"using the running tsnav system at {where}")
            yield client
        finally:
            client.close()
            session.close()
        return

    say(
        f"no tsnav system answers at {where}: starting one on this machine for this run "
        f"(router, sim with {workers} worker{'s' if workers > 1 else ''}, perception, planner, judge)"
    )
    with tempfile.TemporaryDirectory(prefix="tsnav-run-") as tmp:
        conf = Path(tmp) / "run.toml"  # the run's effective configuration, for every service
        conf.write_text(to_toml(replace(cfg, sim=replace(cfg.sim, workers=workers))))
        t0 = time.monotonic()
        try:
            system = local.start(
                [(s, []) for s in REQUIRED],
                tag="run",
                timeout=cfg.up.ready_timeout_s,
                env={"TSNAV_CONFIG": str(conf), "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl")},
                log_dir=log_dir,
                restart_limit=cfg.up.restart_limit,  # a crashed sim comes back, as under `tsnav up`
                on_restart=say,
            )
        except RuntimeError as exc:
            logs = f"; the services' output is in {log_dir}" if log_dir else ""
            raise UserError(f"could not start a local system: {exc}{logs}") from exc
        try:  # from here on, whatever happens (Ctrl-C, SIGTERM, a fault), the system goes down
            say(f"system up in {time.monotonic() - t0:.1f} s")
            client = SystemClient(system.session, system.namespace, cfg.bus.timeout_s)
            client.wait_for(list(REQUIRED), ARRIVAL_S)
            try:
                yield client
            finally:
                client.close()
        finally:
            local.stop(system)
            say("stopped the system started for this run")

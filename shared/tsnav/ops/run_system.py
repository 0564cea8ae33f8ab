"""The system a navigator run uses: the one already running, or one brought up for the run.

As `dora run` does: with no router answering at `bus.connect`, `tsnav nav` / `tsnav eval` start a
router and the four services on this machine (on a free port, in a namespace of their own), say so,
and stop them afterwards; a router named with `--connect` must answer. With a system running (`tsnav up`, here or across hosts) they use it, and
say what is missing if it lacks a service or sim workers.
"""

from __future__ import annotations

import os
import tempfile
import time
from collections.abc import Callable, Iterable, Iterator
from contextlib import contextmanager
from dataclasses import replace
from pathlib import Path

from tsnav.evaluation.evaluate import REQUIRED
from tsnav.kernel.bus import open_session
from tsnav.kernel.config import TsnavConfig, to_toml
from tsnav.kernel.errors import UserError
from tsnav.navigator.client import SystemClient
from tsnav.ops import local

# what a client applies itself; any other key is a service's, applied where the service starts
CLIENT_SECTIONS = ("bus", "nav", "eval")
# service keys a client checks against the running system (preflight) or uses itself (budgets), and
# the local model server's, which change no answer (a shared command line of `up --llm local` has them)
CLIENT_CHECKED = (
    "planner.forward_backend",
    "planner.now_backend",
    "judge.backend",
    "llm.prices",
    "llm.server.",
)
ARRIVAL_S = 10.0  # how long a running system's missing services are waited for (a fresh `tsnav up`)


def _open_client(cfg: TsnavConfig):
    """A client session to the configured router, or None when nothing answers there."""
    try:
        return open_session(cfg.bus, mode="client")
    except Exception:  # zenoh.ZError: no router at the endpoints
        return None


def service_only(keys: Iterable[str]) -> list[str]:
    """The keys, of those given on a client's command line, that only a service can apply."""
    out = []
    for key in keys:
        name = key.strip()
        if name.split(".")[0] not in CLIENT_SECTIONS and not name.startswith(CLIENT_CHECKED):
            out.append(name)
    return out


LOOPBACK = ("127.", "localhost", "[::1]", "::1")


def named_router(cfg: TsnavConfig, connect: list[str] | None = None) -> bool:
    """Whether the run names a router that must answer (system_for_run's `required`): one given with
    `--connect`, or a `bus.connect` endpoint on another host, from a config file, `--set` or the
    environment (the operator's file of deploy/). A loopback endpoint there only says where to look
    first: with nobody there, a system for the run starts on this machine."""
    if connect:
        return True
    hosts = [e.split("/", 1)[-1] for e in cfg.bus.connect]
    return any(not h.startswith(LOOPBACK) for h in hosts)


@contextmanager
def system_for_run(
    cfg: TsnavConfig,
    workers: int | None,
    say: Callable[[str], None],
    log_dir: Path | None = None,
    required: bool = False,
    service_keys: Iterable[str] = (),
) -> Iterator[SystemClient]:
    """A client of a system with every service and at least `workers` sim workers (None: a running
    system's every worker, on every host, or one for a system started for the run); the ids the run
    uses are the client's `worker_ids`. With `required` (the router was named: `--connect`, or a
    `bus.connect` of its own in a config file, `--set` or the environment) a router that does not answer
    is an error, never a reason to start a system here instead. `service_keys` (`service_only` of the command line's settings) go
    to the services of a system started for the run; a running one cannot take them: refused."""
    where = ", ".join(cfg.bus.connect)
    session = _open_client(cfg)
    if session is None and required:
        raise UserError(
            f"no tsnav router answers at {where} (bus.connect, --connect): start the system there "
            "(`tsnav up`), check the address, or name no router to run a system on this machine for the run"
        )
    keys = list(service_keys)
    if session is not None and keys:
        session.close()
        first = keys[0].split(".")[0]
        raise UserError(
            f"{', '.join(keys)}: a setting of the {first} service, which runs already at {where}; a "
            f"client cannot change it. Start the system with it (`tsnav up --set {keys[0]}=…`), or stop "
            "the system so that this run starts its own"
            + (" (the describer of a run is nav.describer)" if first == "perception" else "")
        )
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
            found = client.workers()
            if workers is not None and len(found) < workers:
                raise UserError(
                    f"--parallel {workers} needs {workers} sim workers, but the system at {where} has "
                    f"{len(found)} ({', '.join(map(str, found)) or 'none'}): restart the sim with "
                    f"`tsnav up --workers {workers}`, or add a sim on another host (`tsnav serve sim`)"
                )
            client.worker_ids = found[:workers] if workers is not None else found
            say(f"using the running tsnav system at {where} (sim workers {', '.join(map(str, found))})")
            yield client
        finally:
            client.close()
            session.close()
        return

    workers = workers or 1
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
            client.worker_ids = list(range(workers))
            try:
                yield client
            finally:
                client.close()
        finally:
            local.stop(system)
            say("stopped the system started for this run")

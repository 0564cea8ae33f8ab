"""Running one service as this process: `python -m tsnav.services.<name>` and `tsnav serve NAME`.

Services are found through the `tsnav.services` entry-point group (pyproject.toml), so a later
service joins `tsnav up` and `tsnav serve` by declaring itself there, with no change to either.
"""

from __future__ import annotations

import argparse
import logging
import sys
from importlib.metadata import entry_points

from tsnav.kernel.bus import Service
from tsnav.kernel.config import load
from tsnav.kernel.errors import UserError


def service_class(name: str) -> type[Service]:
    """An installed service's class, importing no other (a service that fails to import stops only itself)."""
    found = {ep.name: ep for ep in entry_points(group="tsnav.services")}
    if name not in found:
        raise UserError(f"unknown service {name!r}; installed services: {', '.join(sorted(found))}")
    return found[name].load()


def run_service(
    name: str,
    config: str | None = None,
    overrides: list[str] | None = None,
    connect: list[str] | None = None,
    instance: str | None = None,
    flags: dict | None = None,
) -> int:
    """Runs the named service in this process with its configuration, until it is stopped; the exit code."""
    service = service_class(name)
    all_flags = dict(flags or {})
    if connect:
        all_flags["bus.connect"] = tuple(connect)
    cfg = load(config, overrides or [], flags=all_flags)
    logging.basicConfig(
        level=logging.INFO, stream=sys.stderr, format=f"%(asctime)s {name} %(levelname)s %(message)s"
    )
    return service(cfg, instance).run()


def main(name: str, argv: list[str] | None = None) -> int:
    """The `__main__` of every service package: the same options as `tsnav serve`."""
    parser = argparse.ArgumentParser(
        prog=f"python -m tsnav.services.{name}", description=f"Run the {name} service."
    )
    parser.add_argument("--config", help="TOML configuration file")
    parser.add_argument(
        "--connect", action="append", help="router endpoint, e.g. tcp/10.0.0.2:7447 (repeatable)"
    )
    parser.add_argument("--set", dest="overrides", action="append", default=[], help="section.key=value")
    parser.add_argument("--instance", help="instance name in liveliness tokens (default host-pid)")
    parser.add_argument("--workers", type=int, help="sim worlds to run (sim only)")
    args = parser.parse_args(argv)
    flags = {"sim.workers": args.workers} if args.workers is not None else {}
    try:
        return run_service(name, args.config, args.overrides, args.connect, args.instance, flags)
    except UserError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2

"""`python -m tsnav.kernel.router`: a Zenoh router, the meeting point of a tsnav system.

A zenoh-python session in router mode is a real Zenoh router; running it from Python keeps the
install to PyPI packages. It listens on `bus.router_listen` (or --listen) until SIGINT/SIGTERM.
"""

from __future__ import annotations

import argparse
import signal
import sys
import threading

from tsnav.kernel.bus import open_session
from tsnav.kernel.config import load
from tsnav.kernel.errors import UserError


def main(argv: list[str] | None = None) -> int:
    """`python -m tsnav.kernel.router`: a router on --listen (default bus.router_listen) until SIGINT/SIGTERM."""
    parser = argparse.ArgumentParser(
        prog="python -m tsnav.kernel.router", description="Run a Zenoh router for tsnav."
    )
    parser.add_argument("--config", help="TOML configuration file")
    parser.add_argument("--listen", action="append", help="endpoint to listen on (repeatable)")
    parser.add_argument("--set", dest="overrides", action="append", default=[])
    args = parser.parse_args(argv)
    try:
        cfg = load(args.config, args.overrides)
        listen = args.listen or list(cfg.bus.router_listen)
        stop = threading.Event()
        for sig in (signal.SIGINT, signal.SIGTERM):
            signal.signal(sig, lambda *_: stop.set())
        session = open_session(cfg.bus, mode="router", listen=listen, connect=[])
    except UserError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except Exception as exc:  # zenoh cannot bind: the port is taken or the address is wrong
        print(f"error: the router cannot listen on {', '.join(listen)}: {exc}", file=sys.stderr)
        return 1
    print(f"router listening on {', '.join(listen)}", file=sys.stderr, flush=True)
    stop.wait()
    session.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())

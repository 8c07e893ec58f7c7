"""The loopback Zenoh router every service meets through.

    python -m services.router [--listen tcp/127.0.0.1:7447 ...] [--config FILE]

Runs until SIGINT/SIGTERM. With the default peer config, services discover
each other through it and then talk directly; tools in client mode (and the
secure configuration, where this router enforces access control) go through it.
"""

from __future__ import annotations

import argparse
import signal
import sys
import threading

from shared.transport import ROUTER_CONFIG, TransportError, open_router


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument(
        "--listen", action="append", default=None, help="endpoint to listen on (repeat; default from the config)"
    )
    ap.add_argument("--config", default=str(ROUTER_CONFIG), help="router JSON5 config")
    args = ap.parse_args(argv)
    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    try:
        session = open_router(args.listen, args.config)
    except TransportError as exc:
        print(f"TransportError: {exc}", file=sys.stderr)
        return 2
    print(f"[router] zid {session.zid()} listening", flush=True)
    while not stop.wait(0.2):
        pass
    session.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())

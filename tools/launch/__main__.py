"""Launch a stack from a TOML launch file.

    python -m tools.launch tools/demo/stack.toml [--duration S] [--log-dir DIR]

Each service runs in its own process with its log under the run's log folder;
Ctrl-C (or SIGTERM) stops them in reverse order.
"""

from __future__ import annotations

import argparse
import signal
import sys
import time
from pathlib import Path

from shared.config import ConfigError
from tools.launch.launcher import Launcher
from tools.launch.spec import load_launch


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("launch_file", type=Path)
    ap.add_argument("--duration", type=float, default=None, help="stop after this many seconds")
    ap.add_argument("--log-dir", type=Path, default=None, help="default logs/<name>-<timestamp>")
    ap.add_argument("--namespace", default=None)
    args = ap.parse_args(argv)
    try:
        spec = load_launch(args.launch_file)
    except ConfigError as exc:
        print(f"ConfigError: {exc}", file=sys.stderr)
        return 2
    log_dir = args.log_dir or Path("logs") / f"{spec.launch.name}-{time.strftime('%Y%m%d-%H%M%S')}"
    launcher = Launcher(spec, log_dir, namespace=args.namespace)
    stop = {"flag": False}

    def on_signal(*_: object) -> None:
        stop["flag"] = True

    signal.signal(signal.SIGINT, on_signal)
    signal.signal(signal.SIGTERM, on_signal)
    try:
        launcher.start()
        launcher.run(args.duration, until=lambda: stop["flag"])
    except RuntimeError as exc:
        print(f"[launch] {exc}", file=sys.stderr)
        launcher.stop()
        return 1
    codes = launcher.stop()
    launcher.say("stopped: " + ", ".join(f"{k}={v}" for k, v in codes.items()))
    return 0


if __name__ == "__main__":
    sys.exit(main())

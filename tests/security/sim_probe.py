"""A stand-in for the sim: subscribes '<ns>/cmd/joint' with a given identity and counts.

    python -m tests.security.sim_probe --config FILE [--namespace digit]

Prints ``READY`` once subscribed; on a line ``count`` on stdin prints one JSON object with
the tags seen in ``for_tick`` so far and goes on (what a test polls instead of sleeping until
the commands have landed); on a line ``report`` prints one JSON object (commands delivered by
``header.source``, the tags seen in ``for_tick``, drop counters, its own listening TCP ports
and the peers it has) and exits.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections import Counter
from typing import Any

import psutil

from shared import msgs, topics
from shared.transport import Bus

TAG = 1_000_000  # for_tick // TAG identifies the sender in the tests (0: the real WBC)


def listening_ports() -> list[int]:
    conns = psutil.Process().net_connections(kind="tcp")
    return sorted({c.laddr.port for c in conns if c.status == psutil.CONN_LISTEN})


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--config", required=True)
    ap.add_argument("--namespace", default="digit")
    args = ap.parse_args(argv)
    by_source: Counter[str] = Counter()
    by_tag: Counter[int] = Counter()

    def on_command(cmd: msgs.JointCommand) -> None:
        by_source[cmd.header.source] += 1
        by_tag[cmd.for_tick // TAG] += 1

    with Bus("sim", namespace=args.namespace, config=args.config) as bus:
        bus.subscribe(topics.JOINT_COMMAND, on_command)
        print("READY", flush=True)
        for line in sys.stdin:
            if line.strip() == "count":
                print(json.dumps({"by_tag": {str(k): v for k, v in dict(by_tag).items()}}), flush=True)
            elif line.strip() == "report":
                break
        report: dict[str, Any] = {
            "by_source": dict(by_source),
            "by_tag": {str(k): v for k, v in by_tag.items()},
            "counters": bus.counters.as_dict(),
            "listening": listening_ports(),
            "peers": [str(z) for z in bus.session.info.peers_zid()],
            "routers": [str(z) for z in bus.session.info.routers_zid()],
        }
        print(json.dumps(report), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""The two-host demo: ci_short with the robot's part and the offboard part in two network
namespaces, through the delaying relay (docs/ARCHITECTURE.md "Two hosts"); prints its figures.

    sudo .venv/bin/python -m tests.multihost.demo [--mode realtime|lockstep] [--link-down] [--out DIR]

The same runs, with the same checks, as ``test_robot_walks_to_its_goal_across_two_hosts`` and
(``--link-down``: the link drops for 2 s mid-walk) ``test_offboard_link_down_for_2_s_robot_holds_
then_planning_rejoins`` (the walk in lockstep, the link-down run in real time). Needs root for the namespaces.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
from pathlib import Path

from tests.multihost import netns
from tests.multihost.test_two_hosts import link_down_across_two_hosts, walk_across_two_hosts


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--mode", choices=("realtime", "lockstep"), default="realtime")
    ap.add_argument("--link-down", action="store_true", help="the link drops for 2 s mid-walk")
    ap.add_argument("--out", type=Path, default=None, help="where the logs and recording go (default: a temp dir)")
    args = ap.parse_args(argv)
    out = args.out or Path(tempfile.mkdtemp(prefix="two_hosts_"))
    try:
        hosts = netns.create()
    except netns.UnavailableError as exc:
        print(f"cannot make network namespaces here: {exc}", file=sys.stderr)
        return 2
    try:
        run = link_down_across_two_hosts if args.link_down else walk_across_two_hosts
        report = run(hosts, out, args.mode)
    finally:
        netns.remove(hosts)
    print(json.dumps(report, indent=1))
    print(f"logs and recording: {out / 'two'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

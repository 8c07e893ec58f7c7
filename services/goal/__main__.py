"""The navigation goal: a long-lived latched publisher, and a CLI to send a new goal.

    python -m services.goal serve --x 8 --y 0 [--tolerance 0.3]   # re-publish the goal at 1 Hz
    python -m services.goal send 4.0 -2.0                          # set a new goal, any time

Zenoh has no latched topics, so the ``serve`` process re-publishes the newest goal
every second (late joiners, restarted services). It adopts any goal with a higher
``goal_id`` seen on ``plan/goal``, so ``send`` from anywhere changes the mission;
planner and MPC re-plan on a change of (goal_id, x, y).
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from collections.abc import Sequence

from services.goal.ids import new_goal_id
from shared import msgs, topics
from shared.lockstep import Schedule
from shared.service import Inputs, Output, Ports, Service, base_argparser
from shared.transport import Bus, TransportError


class GoalService(Service):
    name = "goal"
    ports = Ports(
        inputs=(topics.GOAL,),
        outputs=(topics.GOAL,),
        rate="1 Hz",
        lockstep=Schedule(period_ticks=1000, latency_ticks=1),  # 1 Hz of simulation time, from tick 0
    )

    def __init__(self, bus: Bus | None, goal: msgs.Goal) -> None:
        super().__init__(bus, 1.0)
        self.goal = goal

    def configure(self) -> None:
        self.output(topics.GOAL)
        # adopted on receive, not in update(): a newer goal between two ticks is never missed
        self.input(topics.GOAL, validate=self.adopt)

    def adopt(self, g: msgs.Goal) -> bool:
        """Take a goal with a higher id than ours (ours coming back is ignored)."""
        if g.goal_id > self.goal.goal_id:
            self.goal = msgs.Goal(x_m=g.x_m, y_m=g.y_m, tolerance_m=g.tolerance_m, goal_id=g.goal_id)
            self.counters.inc("goals_adopted")
        return True

    def update(self, inputs: Inputs, t_s: float) -> Sequence[Output]:
        return (Output(topics.GOAL, self.goal),)  # latched by repetition


def main(argv: list[str] | None = None) -> int:
    top = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = top.add_subparsers(dest="cmd", required=True)
    serve = sub.add_parser("serve", parents=[base_argparser("", None)], add_help=False)
    serve.add_argument("--x", type=float, required=True)
    serve.add_argument("--y", type=float, required=True)
    serve.add_argument("--tolerance", type=float, default=0.3)
    serve.add_argument(
        "--goal-id",
        type=int,
        default=None,
        help="the goal's id (default: from the wall clock; lockstep episodes fix it)",
    )
    send = sub.add_parser("send", parents=[base_argparser("", None)], add_help=False)
    send.add_argument("x", type=float)
    send.add_argument("y", type=float)
    send.add_argument("--tolerance", type=float, default=0.3)
    args = top.parse_args(argv)
    if not all(math.isfinite(v) for v in (args.x, args.y, args.tolerance)) or args.tolerance <= 0:
        print("error: goal x, y must be finite and tolerance > 0", file=sys.stderr)
        return 2
    goal_id = getattr(args, "goal_id", None)
    if goal_id is not None and not 0 < goal_id < 2**32:
        print("error: --goal-id must be in 1..2^32-1", file=sys.stderr)
        return 2
    goal = msgs.Goal(x_m=args.x, y_m=args.y, tolerance_m=args.tolerance, goal_id=goal_id or new_goal_id())
    try:
        bus = Bus(
            "goal" if args.cmd == "serve" else "goal_cli",
            namespace=args.namespace,
            config=args.zenoh_config,
            router=args.router,
        )
    except TransportError as exc:
        print(f"TransportError: {exc}", file=sys.stderr)
        return 2
    try:
        if args.cmd == "serve":
            svc = GoalService(bus, goal)
            if args.lockstep:
                svc.use_lockstep(args.lockstep_latency)
            svc.run()
        else:
            pub = bus.publisher(topics.GOAL)
            time.sleep(0.5)  # let the peers link up
            for _ in range(3):
                pub.publish(goal)
                time.sleep(0.3)
            print(f"goal {goal.goal_id}: ({goal.x_m:.2f}, {goal.y_m:.2f}) +/- {goal.tolerance_m:.2f} m")
    finally:
        bus.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())

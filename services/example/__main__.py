"""The smallest complete service, to copy: it reports the robot's progress towards its goal.

    python -m services.example [--set every_m=1.0]

Ports (declared below, checked at start-up): reads ``state/pose`` and ``plan/goal``, runs at
2 Hz, and publishes an Event on ``example/progress`` each time the robot has come ``every_m``
closer to the goal. Its decisions are one pure ``update(inputs, t_s)``, tested without Zenoh.
Like every service it also gets a liveliness token, heartbeats, 1 Hz diagnostics, clean
SIGINT/SIGTERM handling and the common CLI (``--config``, ``--set``, ``--namespace``, ...).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from pathlib import Path

from shared import msgs, topics
from shared.config import POSITIVE
from shared.service import NO_OUTPUT, Inputs, Output, Ports, Service, run_service
from shared.topics import Topic
from shared.transport import Bus
from shared.transport_qos import QoS


@dataclasses.dataclass(frozen=True)
class ExampleConfig:
    RANGES = {"every_m": POSITIVE}  # checked by the loader (shared/config.py), like every numeric setting
    every_m: float = 1.0  # report each time the distance to the goal shrank by this much


#: this service's own output (a service may define topics nobody else uses next to itself)
PROGRESS = Topic("example/progress", msgs.Event, QoS.EVENTS)


class ProgressService(Service):
    name = "example"
    ports = Ports(inputs=(topics.BASE_POSE, topics.GOAL), outputs=(PROGRESS,), rate="2 Hz")

    def __init__(self, bus: Bus | None, config: ExampleConfig) -> None:
        super().__init__(bus, 2.0)  # a fixed-rate loop: gather, update, publish twice a second
        self.config = config
        self.reported_m = math.inf  # the distance of the last report

    def configure(self) -> None:  # wire the declared ports; no work here
        self.input(topics.BASE_POSE, max_age_s=1.0)  # an older pose is no news
        self.input(topics.GOAL)
        self.output(PROGRESS)

    def update(self, inputs: Inputs, t_s: float) -> Sequence[Output]:
        pose, goal = inputs.get(topics.BASE_POSE), inputs.get(topics.GOAL)
        if pose is None or goal is None:
            return NO_OUTPUT  # nothing fresh to report on: skip this tick
        d = math.hypot(goal.x_m - pose.x_m, goal.y_m - pose.y_m)
        if not (d <= self.reported_m - self.config.every_m or d < self.config.every_m <= self.reported_m):
            return NO_OUTPUT
        self.reported_m = d
        ev = msgs.Event(type=msgs.EventType.EVENT_INFO, text=f"{d:.1f} m to the goal", value=d)
        return (Output(PROGRESS, ev, cause=pose.header, sim_time_s=pose.header.sim_time_s),)


def main(argv: list[str] | None = None) -> int:
    config = Path(__file__).with_name("config.toml")
    make = lambda bus, cfg, args: ProgressService(bus, cfg)  # noqa: E731 - the factory run_service calls
    return run_service("example", __doc__.splitlines()[0], ExampleConfig, config, make, argv)


if __name__ == "__main__":
    raise SystemExit(main())

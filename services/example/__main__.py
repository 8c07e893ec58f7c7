"""The smallest complete service, to copy: it reports the robot's progress towards its goal.

    python -m services.example [--set every_m=1.0]

Ports (declared below, checked at start-up): reads ``state/pose`` and ``plan/goal``, runs at
2 Hz, and emits an ``events/example`` line each time the robot has come ``every_m`` closer to the
goal. Like every service it also gets a liveliness token, heartbeats, 1 Hz diagnostics, clean
SIGINT/SIGTERM handling and the common CLI (``--config``, ``--set``, ``--namespace``, ...).
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

from shared import msgs, topics
from shared.service import Ports, Service, run_service
from shared.transport import Bus


@dataclasses.dataclass(frozen=True)
class ExampleConfig:
    every_m: float = 1.0  # report each time the distance to the goal shrank by this much

    def validate(self) -> None:
        if not (math.isfinite(self.every_m) and self.every_m > 0.0):
            raise ValueError(f"every_m: expected a finite number > 0, got {self.every_m}")


class ProgressService(Service):
    name = "example"
    ports = Ports(inputs=(topics.BASE_POSE, topics.GOAL), outputs=(), rate="2 Hz")

    def __init__(self, bus: Bus, config: ExampleConfig) -> None:
        super().__init__(bus, 2.0)  # a fixed-rate loop: step() twice a second
        self.config = config
        self.reported_m = math.inf  # the distance of the last report

    def configure(self) -> None:  # wire the ports and allocate; no work here
        self.pose = self.bus.latest(topics.BASE_POSE)
        self.goal = self.bus.latest(topics.GOAL)

    def step(self, tick: int, t_s: float) -> None:
        pose, goal = self.pose.fresh(1.0), self.goal.msg
        if pose is None or goal is None:
            return  # nothing fresh to report on: skip this tick
        d = math.hypot(goal.x_m - pose.x_m, goal.y_m - pose.y_m)
        if d <= self.reported_m - self.config.every_m or (d < self.config.every_m <= self.reported_m):
            self.reported_m = d
            self.emit_event(msgs.EventType.EVENT_INFO, f"{d:.1f} m to the goal", d, sim_time_s=pose.header.sim_time_s)

    def extra_counters(self) -> dict[str, int]:
        return {"reported_cm": 0 if math.isinf(self.reported_m) else int(self.reported_m * 100)}


def main(argv: list[str] | None = None) -> int:
    config = Path(__file__).with_name("config.toml")
    make = lambda bus, cfg, args: ProgressService(bus, cfg)  # noqa: E731 - the factory run_service calls
    return run_service("example", __doc__.splitlines()[0], ExampleConfig, config, make, argv)


if __name__ == "__main__":
    raise SystemExit(main())

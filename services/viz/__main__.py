"""Plan visualisation for Foxglove: the planner's path and samples, the MPC horizon, footsteps.

    python -m services.viz

Ports: in ``plan/path``, ``plan/step``, ``gait/status``; out ``viz/plan`` (foxglove.SceneUpdate,
frame ``world``, 5 Hz). Entities: ``path`` (selected path, thick green), ``samples`` (the K
candidates, thin grey), ``horizon`` (the MPC's planned touchdowns, blue line + spheres),
``footsteps`` (the last 40 stance-foot positions, small cubes). The sim publishes the crowd,
robot and goal on ``viz/scene``; ``foxglove/layout.json`` shows both in one 3D panel.
Kept out of the planning processes so a viewer never costs a control loop anything.
"""

from __future__ import annotations

import collections
import sys
from collections.abc import Sequence

from foxglove_schemas_protobuf.SceneUpdate_pb2 import SceneUpdate

from shared import msgs, topics
from shared.lockstep import Schedule
from shared.service import NO_OUTPUT, Inputs, Output, Ports, Service, run_service
from shared.transport import Bus

FOOTSTEPS_KEPT = 40


def _line(entity, xs, ys, z: float, thickness: float, rgba) -> None:
    line = entity.lines.add(type=0, thickness=thickness, scale_invariant=False)  # 0 = LINE_STRIP
    line.pose.orientation.w = 1.0
    line.color.r, line.color.g, line.color.b, line.color.a = rgba
    for x, y in zip(xs, ys):
        p = line.points.add()
        p.x, p.y, p.z = x, y, z


class VizService(Service):
    name = "viz"
    ports = Ports(
        inputs=(topics.PATH, topics.STEP_COMMAND, topics.GAIT),
        outputs=(topics.PLAN_SCENE,),
        rate="5 Hz",
        lockstep=Schedule(period_ticks=200, latency_ticks=1),  # 5 Hz of simulation time
    )

    def __init__(self, bus: Bus | None) -> None:
        super().__init__(bus, 5.0)
        # (sim time, x, y) of every step's foothold; twice what is drawn, because in lockstep the
        # next steps' statuses may already be here: only those up to the tick are drawn
        self.footsteps: collections.deque = collections.deque(maxlen=2 * FOOTSTEPS_KEPT)
        self._last_step_index = -1

    def configure(self) -> None:
        self.input(topics.PATH)
        self.input(topics.STEP_COMMAND)
        # every step's foothold, on receive: a 5 Hz update would miss steps
        self.input(topics.GAIT, validate=self.note_footstep)
        self.output(topics.PLAN_SCENE)

    def note_footstep(self, g: msgs.GaitStatus) -> bool:
        if g.step_index != self._last_step_index and len(g.stance_foot_position_m) == 3:
            self._last_step_index = g.step_index
            self.footsteps.append((g.header.sim_time_s, g.stance_foot_position_m[0], g.stance_foot_position_m[1]))
        return True

    def build(self, inputs: Inputs, t_s: float = float("inf")) -> SceneUpdate:
        m = SceneUpdate()
        path = inputs.get(topics.PATH)
        if path is not None:
            e = m.entities.add(id="path", frame_id="world")
            _line(e, path.x_m, path.y_m, 0.02, 0.05, (0.1, 0.8, 0.2, 1.0))
            s = m.entities.add(id="samples", frame_id="world")
            for sample in path.samples:
                _line(s, sample.x_m, sample.y_m, 0.01, 0.01, (0.6, 0.6, 0.6, 0.5))
        step = inputs.get(topics.STEP_COMMAND)
        if step is not None and len(step.horizon_x_m):
            e = m.entities.add(id="horizon", frame_id="world")
            _line(e, step.horizon_x_m, step.horizon_y_m, 0.9, 0.03, (0.2, 0.4, 1.0, 1.0))
            for x, y in zip(step.horizon_x_m, step.horizon_y_m):
                sph = e.spheres.add()
                sph.pose.position.x, sph.pose.position.y, sph.pose.position.z = x, y, 0.9
                sph.pose.orientation.w = 1.0
                sph.size.x = sph.size.y = sph.size.z = 0.06
                sph.color.r, sph.color.g, sph.color.b, sph.color.a = 0.2, 0.4, 1.0, 1.0
        # a snapshot (the gait callback appends on Zenoh's thread) of the footholds before now: in
        # lockstep the statuses of earlier ticks are all here (the newest is the marked one), the
        # status of this very tick may or may not be, so it is left out
        steps = [(x, y) for t, x, y in tuple(self.footsteps) if t < t_s - 1e-6][-FOOTSTEPS_KEPT:]
        if steps:
            e = m.entities.add(id="footsteps", frame_id="world")
            for x, y in steps:
                c = e.cubes.add()
                c.pose.position.x, c.pose.position.y, c.pose.position.z = x, y, 0.01
                c.pose.orientation.w = 1.0
                c.size.x, c.size.y, c.size.z = 0.235, 0.08, 0.02
                c.color.r, c.color.g, c.color.b, c.color.a = 0.1, 0.1, 0.5, 0.8
        return m

    def update(self, inputs: Inputs, t_s: float) -> Sequence[Output]:
        scene = self.build(inputs, t_s if self.lockstep is not None else float("inf"))
        return (Output(topics.PLAN_SCENE, scene),) if scene.entities else NO_OUTPUT


def main(argv: list[str] | None = None) -> int:
    return run_service("viz", __doc__.splitlines()[0], None, None, lambda bus, cfg, args: VizService(bus), argv)


if __name__ == "__main__":
    sys.exit(main())

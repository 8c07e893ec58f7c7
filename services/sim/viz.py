"""Foxglove SceneUpdate of the sim's world (pedestrian cylinders, the robot's footprint, the goal).

Entity ``crowd`` holds a cylinder per pedestrian in the scene (the whole entity is replaced on
every update, so pedestrians that left a replay vanish without explicit deletions), ``robot`` a
translucent cylinder of the robot radius, ``goal`` a flat disc.
"""

from __future__ import annotations

import numpy as np
from foxglove_schemas_protobuf.SceneEntity_pb2 import SceneEntity
from foxglove_schemas_protobuf.SceneUpdate_pb2 import SceneUpdate

from services.sim.scene import PED_RGBA, PEDESTRIAN_HEIGHT_M

FRAME_ID = "world"
ROBOT_HEIGHT_M = 1.5


def _set_cylinder(cyl, x: float, y: float, z: float, diameter: float, height: float, rgba) -> None:
    cyl.pose.position.x, cyl.pose.position.y, cyl.pose.position.z = x, y, z
    cyl.pose.orientation.w = 1.0
    cyl.size.x = cyl.size.y = diameter
    cyl.size.z = height
    cyl.bottom_scale = cyl.top_scale = 1.0
    cyl.color.r, cyl.color.g, cyl.color.b, cyl.color.a = rgba


class SceneBuilder:
    """One SceneUpdate per call from the sim's crowd and robot pose (10 Hz).

    A fresh message each time: upb frees a message's sub-messages only with the message, so a
    reused one whose crowd entity shrinks and grows (a replay) would grow without bound.
    """

    def __init__(self, robot_radius_m: float, goal_xy: tuple[float, float] | None) -> None:
        self.robot_radius_m = robot_radius_m
        self._robot = SceneEntity(id="robot", frame_id=FRAME_ID)
        _set_cylinder(
            self._robot.cylinders.add(),
            0.0,
            0.0,
            0.5 * ROBOT_HEIGHT_M,
            2 * robot_radius_m,
            ROBOT_HEIGHT_M,
            (0.2, 0.4, 0.9, 0.35),
        )
        self._goal: SceneEntity | None = None
        if goal_xy is not None:
            self._goal = SceneEntity(id="goal", frame_id=FRAME_ID)
            _set_cylinder(
                self._goal.cylinders.add(), float(goal_xy[0]), float(goal_xy[1]), 0.005, 0.6, 0.01, (0.2, 0.8, 0.3, 0.8)
            )
        self.msg = SceneUpdate()  # the last update built

    def update(
        self, sim_time_s: float, robot_xy: np.ndarray, pos: np.ndarray, radius: np.ndarray, active: np.ndarray
    ) -> SceneUpdate:
        msg = SceneUpdate()
        crowd = msg.entities.add(id="crowd", frame_id=FRAME_ID)
        robot = msg.entities.add()
        robot.CopyFrom(self._robot)
        if self._goal is not None:
            msg.entities.add().CopyFrom(self._goal)
        sec = int(sim_time_s)
        nanos = int(round((sim_time_s - sec) * 1e9))
        for entity in msg.entities:
            entity.timestamp.seconds, entity.timestamp.nanos = sec, nanos
        p = robot.cylinders[0].pose.position
        p.x, p.y = float(robot_xy[0]), float(robot_xy[1])
        half = 0.5 * PEDESTRIAN_HEIGHT_M
        for slot in np.flatnonzero(active):
            _set_cylinder(
                crowd.cylinders.add(),
                float(pos[slot, 0]),
                float(pos[slot, 1]),
                half,
                2.0 * float(radius[slot]),
                PEDESTRIAN_HEIGHT_M,
                PED_RGBA,
            )
        self.msg = msg
        return msg

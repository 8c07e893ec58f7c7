"""In-process lockstep MuJoCo harness for controller tests, benchmarks and the walking report.

The live stack runs physics in services/sim and talks over messages; this harness gives the
controller exactly the fields a robot-state message carries (joint q/dq, base pose, base linear
velocity in the world frame, angular velocity in the body frame, foot normal forces) and applies
its torques through the actuators, so a test exercises the same ``step()`` the service will call.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

import robot_model as rm
from robot_model.contacts import ContactReader, FallStatus


@dataclass
class RobotState:
    """Views into MjData (no copies): valid until the next physics step."""

    q_joint: np.ndarray
    dq_joint: np.ndarray
    base_pos: np.ndarray
    base_quat_wxyz: np.ndarray
    base_linvel_world: np.ndarray
    base_angvel_body: np.ndarray
    foot_forces: np.ndarray


class LockstepSim:
    """MuJoCo at the model's timestep, the controller called every ``substeps`` physics steps
    (default: as many as make 1 ms, the controller's 1 kHz)."""

    def __init__(self, substeps: int | None = None) -> None:
        self.model, self.data = rm.load_mujoco()
        self.substeps = substeps or max(1, round(0.001 / float(self.model.opt.timestep)))
        self.contacts = ContactReader(self.model)
        self.pelvis_id = self.contacts.pelvis_id
        self._forces = np.zeros(2)
        d = self.data
        self.state = RobotState(
            q_joint=d.qpos[7:],
            dq_joint=d.qvel[6:],
            base_pos=d.qpos[0:3],
            base_quat_wxyz=d.qpos[3:7],
            base_linvel_world=d.qvel[0:3],
            base_angvel_body=d.qvel[3:6],
            foot_forces=self._forces,
        )
        self.contacts.foot_forces(d, self._forces)

    @property
    def time(self) -> float:
        return float(self.data.time)

    @property
    def control_dt(self) -> float:
        return self.substeps * float(self.model.opt.timestep)

    def step(self, torques: np.ndarray) -> RobotState:
        """Apply ``torques`` (Nm, actuator order) for one control period; return the new state."""
        self.data.ctrl[:] = torques
        for _ in range(self.substeps):
            mujoco.mj_step(self.model, self.data)
        self.contacts.foot_forces(self.data, self._forces)
        return self.state

    def push(self, force_world: np.ndarray) -> None:
        """External force on the pelvis (a test disturbance only); zero it to release."""
        self.data.xfrc_applied[self.pelvis_id, 0:3] = force_world

    def fall_status(self) -> FallStatus:
        return self.contacts.fall_status(self.data)

    def com(self) -> np.ndarray:
        return self.data.subtree_com[self.pelvis_id].copy()

    def com_velocity(self) -> np.ndarray:
        """Whole-body CoM velocity (world), from MuJoCo's subtree linear momentum."""
        mujoco.mj_subtreeVel(self.model, self.data)
        return self.data.subtree_linvel[self.pelvis_id].copy()


def walking_tick(ctrl, sim: LockstepSim) -> np.ndarray:
    """One WalkingController tick from the simulator's current state (returns the reused torque array)."""
    s = sim.state
    return ctrl.step(
        sim.time, s.q_joint, s.dq_joint, s.base_pos, s.base_quat_wxyz, s.base_linvel_world, s.base_angvel_body,
        s.foot_forces,
    )  # fmt: skip

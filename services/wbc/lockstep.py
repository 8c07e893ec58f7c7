"""In-process lockstep MuJoCo harness for controller tests, benchmarks and the walking report.

The live stack runs physics in services/sim and talks over messages; this harness gives the
controller exactly the fields a robot-state message carries (joint q/dq, base pose, base linear
velocity in the world frame, angular velocity in the body frame, foot normal forces) and applies
its torques through the actuators, so a test exercises the same ``step()`` the service will call.

``hardware``: the sim's hardware model (robot_model/hardware.py: joint friction, torque-speed
limit, command latency, sensor noise), the same code as services/sim. None = all off, the ideal
sim; ``LockstepSim(hardware=HardwareConfig())`` = the live sim's defaults.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

import robot_model as rm
from robot_model import terrain as rm_terrain
from robot_model.contacts import ContactReader, FallStatus
from robot_model.hardware import HardwareConfig, HardwareModel, apply_to_model


@dataclass
class RobotState:
    """Views into MjData or into the noise model's buffers (no copies): valid until the next step.

    Measured (noisy when the hardware model's noise is on, like the live sim's message):
    ``q_joint``, ``dq_joint`` and the ``imu_*`` fields. Ground truth, always exact (the live
    message's ``gt_base_*``): ``base_pos``, ``base_quat_wxyz``, ``base_linvel_world``,
    ``base_angvel_body``; ``foot_forces`` is exact too.
    """

    q_joint: np.ndarray
    dq_joint: np.ndarray
    base_pos: np.ndarray
    base_quat_wxyz: np.ndarray
    base_linvel_world: np.ndarray
    base_angvel_body: np.ndarray
    foot_forces: np.ndarray
    # IMU (the model's imu_quat / imu_gyro / imu_acc sensors at the pelvis site, body frame): what
    # a state estimator reads. Like the live sim, they come from the forward pass at the start of
    # the last physics step (MuJoCo computes sensors before it integrates): one timestep old.
    imu_quat_wxyz: np.ndarray
    imu_gyro_radps: np.ndarray
    imu_acc_mps2: np.ndarray


def _sensor_slice(model: mujoco.MjModel, name: str) -> slice:
    sid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SENSOR, name)
    adr = int(model.sensor_adr[sid])
    return slice(adr, adr + int(model.sensor_dim[sid]))


class LockstepSim:
    """MuJoCo at the model's timestep, the controller called every ``substeps`` physics steps
    (default: as many as make 1 ms, the controller's 1 kHz)."""

    def __init__(
        self,
        substeps: int | None = None,
        terrain: rm_terrain.Terrain | None = None,
        hardware: HardwareConfig | None = None,
    ) -> None:
        self.model, self.data = rm.load_mujoco() if terrain is None else rm_terrain.load_mujoco(terrain)
        self.substeps = substeps or max(1, round(0.001 / float(self.model.opt.timestep)))
        self.hardware_config = hardware if hardware is not None else HardwareConfig.off()
        self._setup_hardware()
        self.contacts = ContactReader(self.model)
        self.pelvis_id = self.contacts.pelvis_id
        self._sole_sites = [mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_SITE, n) for n in rm.FOOT_FRAMES]
        self._vel6 = np.zeros(6)
        self._forces = np.zeros(2)
        d = self.data
        self._true = (  # what the noise model reads: joint q/dq and the IMU sensors
            d.qpos[7:],
            d.qvel[6:],
            d.sensordata[_sensor_slice(self.model, "imu_quat")],
            d.sensordata[_sensor_slice(self.model, "imu_gyro")],
            d.sensordata[_sensor_slice(self.model, "imu_acc")],
        )
        noise = self.hardware.noise
        q, dq, quat, gyro, acc = self._true if noise is None else (noise.q, noise.dq, noise.quat, noise.gyro, noise.acc)
        self.state = RobotState(
            q_joint=q,
            dq_joint=dq,
            base_pos=d.qpos[0:3],
            base_quat_wxyz=d.qpos[3:7],
            base_linvel_world=d.qvel[0:3],
            base_angvel_body=d.qvel[3:6],
            foot_forces=self._forces,
            imu_quat_wxyz=quat,
            imu_gyro_radps=gyro,
            imu_acc_mps2=acc,
        )
        self.contacts.foot_forces(d, self._forces)
        if noise is not None:
            noise.apply(*self._true)

    def _setup_hardware(self) -> None:
        """Friction on the model, then the per-tick parts (delay, torque-speed limit, noise)."""
        if self.hardware_config.friction.enabled:
            apply_to_model(self.model, self.hardware_config)
            mujoco.mj_forward(self.model, self.data)  # the initial accelerations/sensors with friction
        self.hardware = HardwareModel(self.hardware_config, self.control_dt)
        self._hw_torque = self.hardware.delay is not None or self.hardware.actuator is not None
        self._tau = np.zeros(self.model.nu)
        self.emf_limited_ticks = 0  # control periods in which the torque-speed envelope cut a torque

    @property
    def time(self) -> float:
        return float(self.data.time)

    @property
    def control_dt(self) -> float:
        return self.substeps * float(self.model.opt.timestep)

    def step(self, torques: np.ndarray) -> RobotState:
        """Apply ``torques`` (Nm, actuator order) for one control period; return the new state.

        With the hardware model: the torque reaching the actuators is the one given ``latency_ms``
        earlier, cut to the torque-speed envelope at the current joint speeds.
        """
        if self._hw_torque:
            tau = self._tau
            tau[:] = torques
            if self.hardware.torque(tau, self._true[1]):
                self.emf_limited_ticks += 1
            self.data.ctrl[:] = tau
        else:
            self.data.ctrl[:] = torques
        for _ in range(self.substeps):
            mujoco.mj_step(self.model, self.data)
        self.contacts.foot_forces(self.data, self._forces)
        if self.hardware.noise is not None:
            self.hardware.noise.apply(*self._true)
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

    def sole_speed_xy(self, foot: int) -> float:
        """True horizontal speed of a sole (m/s; 0 = LEFT, 1 = RIGHT): the slip metric's input,
        independent of what the controller estimates."""
        mujoco.mj_objectVelocity(self.model, self.data, mujoco.mjtObj.mjOBJ_SITE, self._sole_sites[foot], self._vel6, 0)
        return float(np.hypot(self._vel6[3], self._vel6[4]))

    def pelvis_yaw(self) -> float:
        r = self.data.xmat[self.pelvis_id]
        return float(np.arctan2(r[3], r[0]))


def walking_tick(ctrl, sim: LockstepSim) -> np.ndarray:
    """One WalkingController tick from the simulator's current state (returns the reused torque array).

    With ``ctrl.config.estimator.enabled`` the controller reads the IMU and the encoders only
    (``step_sensors``); ground truth then gives nothing but the start position (x, y).
    """
    s = sim.state
    if ctrl.config.estimator.enabled:
        return ctrl.step_sensors(
            sim.time, s.q_joint, s.dq_joint, s.imu_quat_wxyz, s.imu_gyro_radps, s.imu_acc_mps2, s.foot_forces,
            s.base_pos,
        )  # fmt: skip
    return ctrl.step(
        sim.time, s.q_joint, s.dq_joint, s.base_pos, s.base_quat_wxyz, s.base_linvel_world, s.base_angvel_body,
        s.foot_forces,
    )  # fmt: skip

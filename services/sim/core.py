"""SimCore: the MuJoCo hardware stand-in, without any transport or clock (Drake-style).

One control tick = apply the torque in force, ``substeps`` mj_step calls (1 x 1 ms),
then the crowd (at its own rate) and the fall / collision / goal checks (at theirs). The service
decides *when* a tick runs (wall clock or lockstep) and what the command is; everything here is
callable from a test directly and allocates nothing per tick beyond numpy scalars: every array
the tick touches is a preallocated buffer or a view into MjData made once.

Torque in force for a tick:
* a fresh command (``apply_command`` since the last tick): its torques clamped to the actuator
  limits (clamps counted);
* none: the last command is held and the tick counts as a missed command;
* none for ``command.timeout_s`` worth of ticks (or never any): joint damping ``-kd * dq``,
  flagged ``damping_active`` in the state, like a real robot's fallback mode.
Invalid commands (wrong length, NaN/inf) are counted and never applied.

Hardware model (``config.hardware``, robot_model/hardware.py, docs/ROBOT.md "Hardware model in
the sim"): joint dry friction is set on the model at build; the torque in force then passes the
command latency and the torque-speed (back-EMF) envelope before it reaches ``ctrl``
(``tau_applied`` is what the motors deliver; ticks the envelope cut one are counted); the joint
and IMU fields of the state carry seeded noise, drawn once per tick, while the ``gt_*`` fields
stay exact.

State timing: positions/velocities are those after the tick. Sensor values (IMU quaternion, gyro,
accelerometer), the free joint's angular acceleration and the foot contact forces come from
MuJoCo's forward pass at the start of the last substep (MuJoCo computes accelerations and
forces before it integrates), i.e. one timestep (1 ms) older - like a real IMU's filter delay. An extra
mj_forward per tick would remove that lag at ~40 us.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path
from typing import NamedTuple

import mujoco
import numpy as np

import robot_model as rm
from robot_model.contacts import ContactReader
from robot_model.hardware import HardwareModel, apply_to_model
from services.sim.config import RobotConfig, SimConfig
from services.sim.crowd import Crowd, SocialForceCrowd
from services.sim.crowd_replay import ReplayCrowd
from services.sim.scenario import Scenario, load_scenario, robot_radius_m
from services.sim.scene import HIDDEN_Z_M, build_model, pedestrian_mocap_ids
from shared.msgs import BasePose, CrowdState, EventType, RobotState
from shared.msgs.bounds import BOUNDS

# Foot contact hysteresis (N, vertical force): docs/WALKING.md sec. 4's touchdown rule is "swing Fz > 40 N".
TOUCHDOWN_N = 40.0
LIFTOFF_N = 10.0
FOOT_NAMES = ("left foot", "right foot")  # EVENT_CONTACT subject_id 0 / 1


def crowd_label(scenario_name: str, dataset: str) -> str:
    """CrowdState.scenario: the scenario's name, or ``replay:<file stem>``, within the field's bound.
    The full dataset path overran the 64-byte bound on one machine's zara paths, and every
    subscriber dropped every crowd message as oversize: the planner and the MPC saw nobody."""
    text = f"replay:{Path(dataset).stem}" if dataset else scenario_name
    limit = BOUNDS["digitnav.CrowdState"]["scenario"][1]
    return text.encode()[:limit].decode(errors="ignore")


class SimEvent(NamedTuple):
    kind: int  # shared.msgs.EventType
    text: str
    value: float
    subject_id: int
    sim_time_s: float


def make_crowd(config: SimConfig, scenario: Scenario) -> Crowd:
    """ETH/UCY replay when a dataset is configured, else the scenario's social-force crowd."""
    cc = config.crowd
    if cc.dataset:
        return ReplayCrowd.from_file(
            cc.dataset, start_s=cc.dataset_start_s, offset_m=cc.dataset_offset_m, exclude_ids=cc.dataset_exclude_ids
        )
    if scenario.pedestrians:
        return SocialForceCrowd(
            scenario.pedestrians,
            scenario.crowd,
            scenario.seed + cc.seed_offset,
            1.0 / cc.update_rate_hz,
            robot_radius_m(),
        )
    return Crowd(0)


def with_robot_override(scenario: Scenario, robot: RobotConfig) -> Scenario:
    """The scenario with the config's ``[robot]`` start pose / goal (keys left out: the scenario's)."""
    changes = {
        name: value
        for name, value in (
            ("start_m", robot.start_m),
            ("start_yaw_rad", robot.start_yaw_rad),
            ("goal_m", robot.goal_m),
            ("goal_tolerance_m", robot.goal_tolerance_m),
        )
        if value is not None
    }
    if not changes:
        return scenario
    return dataclasses.replace(scenario, robot=dataclasses.replace(scenario.robot, **changes))


def _every(rate_hz: float, control_rate_hz: float) -> int:
    return max(1, round(control_rate_hz / rate_hz))


class SimCore:
    """MuJoCo model + crowd + the tick. See the module docstring for the semantics."""

    def __init__(self, config: SimConfig | None = None, scenario: Scenario | None = None, crowd: Crowd | None = None):
        cfg = config or SimConfig()
        self.config = cfg
        self.scenario = with_robot_override(
            scenario if scenario is not None else load_scenario(cfg.crowd.scenario), cfg.robot
        )
        self.crowd = crowd if crowd is not None else make_crowd(cfg, self.scenario)
        self._crowd_label = crowd_label(self.scenario.name, cfg.crowd.dataset)
        self.model = build_model(self.crowd.radius, cfg.crowd.pedestrians_collide, self.scenario.robot.goal_m)
        apply_to_model(self.model, cfg.hardware)
        self.data = mujoco.MjData(self.model)
        m, d = self.model, self.data
        self.nu = rm.NUM_JOINTS
        if m.nu != self.nu:
            raise ValueError(f"model has {m.nu} actuators, robot_model.JOINT_NAMES has {self.nu}")
        rate = cfg.physics.control_rate_hz
        self.substeps = cfg.physics.substeps
        self.control_dt_s = 1.0 / rate
        if abs(self.substeps * m.opt.timestep - self.control_dt_s) > 1e-9:
            raise ValueError(
                f"physics.substeps ({self.substeps}) x timestep ({m.opt.timestep} s) must equal the control "
                f"period ({self.control_dt_s} s)"
            )
        self._timeout_ticks = max(1, round(cfg.command.timeout_s * rate))
        self._crowd_every = _every(cfg.crowd.update_rate_hz, rate)
        self._fall_every = _every(cfg.fall_check_rate_hz, rate)
        # Spread the periodic work over different ticks (the service publishes BasePose at half
        # its period). The crowd runs at phase 0, so its update instants include every 0.4 s
        # ETH/UCY sample instant: a replay is exact there.
        self._crowd_phase = 0
        self._fall_phase = self._fall_every // 3
        self.robot_radius_m = robot_radius_m()

        # Limits and buffers.
        self.torque_limit = np.asarray(rm.TORQUE_LIMITS_NM, dtype=float)
        self._neg_torque_limit = -self.torque_limit
        self._kd = cfg.command.damping_nms_per_rad
        self._raw = np.zeros(self.nu)
        self._cmd = np.zeros(self.nu)
        self.tau_applied = np.zeros(self.nu)
        self._diff = np.zeros(self.nu, dtype=bool)
        # Views into MjData, made once (MjData's arrays never move).
        self._qpos, self._qvel, self._qacc = d.qpos, d.qvel, d.qacc
        self._ctrl = d.ctrl
        self._q_joint, self._dq_joint = d.qpos[7:], d.qvel[6:]
        self._base_pos, self._base_quat = d.qpos[0:3], d.qpos[3:7]
        self.base_position = self._base_pos  # read-only view for the service (scene markers)
        self._base_linvel, self._base_angvel = d.qvel[0:3], d.qvel[3:6]
        self._base_angacc = d.qacc[3:6]  # free joint: body frame, same as the IMU site (identity quat)
        sd = d.sensordata
        self._imu_quat = sd[self._sensor_slice("imu_quat")]
        self._imu_gyro = sd[self._sensor_slice("imu_gyro")]
        self._imu_acc = sd[self._sensor_slice("imu_acc")]
        # What the state message reports for the joints and the IMU: the MjData views themselves,
        # or the noise model's buffers (refreshed once per tick in step_physics, so a resent
        # state repeats its noise).
        self.hardware = HardwareModel(cfg.hardware, self.control_dt_s, self.nu)
        # Bound methods or None: the tick calls the parts directly (no dispatch through HardwareModel).
        hw = self.hardware
        self._delay = hw.delay.apply if hw.delay is not None else None
        self._emf_limit = hw.actuator.limit if hw.actuator is not None else None
        noise = self.hardware.noise
        self._noise = noise
        if noise is None:
            self._q_meas, self._dq_meas = self._q_joint, self._dq_joint
            self._quat_meas, self._gyro_meas, self._acc_meas = self._imu_quat, self._imu_gyro, self._imu_acc
        else:
            self._q_meas, self._dq_meas = noise.q, noise.dq
            self._quat_meas, self._gyro_meas, self._acc_meas = noise.quat, noise.gyro, noise.acc
        self._noise_in = (self._q_joint, self._dq_joint, self._imu_quat, self._imu_gyro, self._imu_acc)
        # Contact force on each foot body, world frame: cfrc_ext's force part (computed by
        # mj_rnePostConstraint, which the accelerometer already requires).
        foot_bodies = [m.geom_bodyid[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, g)] for g in rm.FOOT_GEOMS]
        self._foot_force = (d.cfrc_ext[foot_bodies[0], 3:6], d.cfrc_ext[foot_bodies[1], 3:6])
        self._contacts = ContactReader(m)
        self._pelvis = self._contacts.pelvis_id
        self._xfrc_pelvis = d.xfrc_applied[self._pelvis, 0:3]
        # Pushes as tick windows.
        self._pushes = [
            (round(p.start_s * rate), round((p.start_s + p.duration_s) * rate), np.asarray(p.force_n, dtype=float))
            for p in cfg.pushes
        ]
        # Crowd slots -> mocap rows.
        n = self.crowd.num_slots
        rows = pedestrian_mocap_ids(m, n)
        if not np.array_equal(rows, np.arange(n)):
            raise ValueError("pedestrian mocap bodies must be the model's first mocap bodies, in slot order")
        self._mocap_xy = d.mocap_pos[:n, 0:2]
        self._mocap_z = d.mocap_pos[:n, 2]
        self._colliding = np.zeros(n, dtype=bool)
        self._ped_dist = np.zeros(n)
        self.goal = np.asarray(self.scenario.robot.goal_m, dtype=float)
        self.goal_enabled = tuple(self.scenario.robot.goal_m) != tuple(self.scenario.robot.start_m)
        self.events: list[SimEvent] = []
        self.reset()

    def _sensor_slice(self, name: str) -> slice:
        s = self.model.sensor(name)
        return slice(int(s.adr[0]), int(s.adr[0] + s.dim[0]))

    # ------------------------------------------------------------------ lifecycle
    def reset(self) -> None:
        """Keyframe ``stand`` at the scenario's start pose, crowd at time 0, counters zeroed."""
        m, d = self.model, self.data
        mujoco.mj_resetDataKeyframe(m, d, mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_KEY, rm.STAND_KEYFRAME))
        r = self.scenario.robot
        d.qpos[0:2] = r.start_m
        half = 0.5 * r.start_yaw_rad
        d.qpos[3:7] = (math.cos(half), 0.0, 0.0, math.sin(half))  # the keyframe's base is upright
        self.tick = 0
        self.has_command = False
        self.damping_active = True  # nothing commanded yet: the fallback is in force
        self._fresh = False
        self._ticks_since_command = 0
        self._cmd[:] = 0.0
        self.tau_applied[:] = 0.0
        self.commands_applied = 0
        self.rejected_length = 0
        self.rejected_non_finite = 0
        self.clamped_commands = 0
        self.clamped_values = 0
        self.missed_commands = 0
        self.damping_ticks = 0
        self.emf_limited_ticks = 0
        self.fallen = False
        self.goal_reached = False
        self.scenario_ended = False
        self.collisions = 0
        self._colliding[:] = False
        self._foot_down = [True, True]  # the stand keyframe has both soles on the floor
        self.events.clear()
        self.crowd.reset()
        self.crowd_time_s = 0.0  # sim time the crowd slots describe (CrowdState is stamped with it)
        self._write_crowd()
        mujoco.mj_forward(m, d)  # sensors and contact forces of the initial state
        self.hardware.reset()
        self._measure()

    @property
    def time_s(self) -> float:
        return self.tick * self.control_dt_s

    # ------------------------------------------------------------------ command in
    def apply_command(self, torque_nm) -> bool:
        """Validate and clamp a torque vector (JOINT_NAMES order) for the next tick.

        False (counted, nothing changes) for a wrong length or a non-finite value.
        """
        if len(torque_nm) != self.nu:
            self.rejected_length += 1
            return False
        raw = self._raw
        raw[:] = torque_nm[:]  # a protobuf repeated field slices to a list: 3x faster than element access
        # One C reduction: NaN/inf anywhere makes the sum non-finite (so would an overflow of
        # finite values near 1e308, which is garbage too).
        if not math.isfinite(float(np.add.reduce(raw))):
            self.rejected_non_finite += 1
            return False
        # minimum/maximum: ~half the cost of np.clip on 20 values
        np.minimum(raw, self.torque_limit, out=self._cmd)
        np.maximum(self._cmd, self._neg_torque_limit, out=self._cmd)
        np.not_equal(raw, self._cmd, out=self._diff)
        clamped = int(np.count_nonzero(self._diff))
        if clamped:
            self.clamped_commands += 1
            self.clamped_values += clamped
        self._fresh = True
        self.has_command = True
        self.commands_applied += 1
        return True

    # ------------------------------------------------------------------ the tick
    def step_tick(self) -> None:
        """Advance one control period (see the module docstring for the torque in force)."""
        self.step_physics()
        self.update_world()

    def step_physics(self) -> None:
        """The robot part of a tick: torque in force, ``substeps`` mj_step calls, tick + 1.

        The service publishes the state right after this and calls ``update_world`` after the
        publish, so the crowd model and the checks never delay the state message.
        """
        if self._fresh:
            self._fresh = False
            self._ticks_since_command = 0
        elif self.has_command:
            self.missed_commands += 1
            self._ticks_since_command += 1
        damping = not self.has_command or self._ticks_since_command >= self._timeout_ticks
        if damping != self.damping_active:
            self._set_damping(damping)
        tau = self.tau_applied
        if damping:
            np.multiply(self._dq_joint, -self._kd, out=tau)
            np.clip(tau, -self.torque_limit, self.torque_limit, out=tau)
            self.damping_ticks += 1
        else:
            tau[:] = self._cmd
        if self._delay is not None:
            self._delay(tau)
        if self._emf_limit is not None and self._emf_limit(tau, self._dq_joint):
            self.emf_limited_ticks += 1
        self._ctrl[:] = tau
        if self._pushes:
            self._apply_pushes()
        mujoco.mj_step(self.model, self.data, self.substeps)  # one Python -> C call for all substeps
        self.tick += 1
        if self._noise is not None:
            self._noise.apply(*self._noise_in)  # the measurements of this tick (see _measure)

    def _measure(self) -> None:
        """Noisy joint/IMU measurements of the current MjData (no-op with noise off)."""
        if self._noise is not None:
            self._noise.apply(*self._noise_in)

    def update_world(self) -> None:
        """The rest of a tick, at their own rates: crowd (mocap for the next physics step), checks."""
        tick = self.tick
        if self.crowd.num_slots and tick % self._crowd_every == self._crowd_phase:
            self.crowd_time_s = self.time_s
            self.crowd.step(self.crowd_time_s, self._base_pos[0:2], self._base_linvel[0:2])
            self._write_crowd()
            self._check_collisions()
        if tick % self._fall_every == self._fall_phase:
            self._check_feet()
            self._check_fall_and_goal()
        if self._noise is not None:
            self._noise.refill_if_due()  # here, after the publish, rather than inside the next tick

    def _set_damping(self, on: bool) -> None:
        self.damping_active = on
        if on:
            text = f"damping on: no command for {self._ticks_since_command} ticks"
        else:
            text = "damping off: commands resumed"
        self.events.append(SimEvent(EventType.EVENT_MODE_CHANGE, text, float(on), 0, self.time_s))

    def _apply_pushes(self) -> None:
        force = self._xfrc_pelvis
        force[:] = 0.0
        for start, end, f in self._pushes:
            if start <= self.tick < end:
                force += f

    def _write_crowd(self) -> None:
        c = self.crowd
        if not c.num_slots:
            return
        self._mocap_xy[:] = c.pos
        np.copyto(self._mocap_z, np.where(c.active, 0.0, HIDDEN_Z_M))

    def _check_collisions(self) -> None:
        """Robot-pedestrian collision = planar centre distance < sum of radii (events on entry)."""
        c = self.crowd
        bx, by = float(self._base_pos[0]), float(self._base_pos[1])
        np.hypot(c.pos[:, 0] - bx, c.pos[:, 1] - by, out=self._ped_dist)
        now = (self._ped_dist < c.radius + self.robot_radius_m) & c.active
        new = now & ~self._colliding
        if new.any():
            for slot in np.flatnonzero(new):
                self.collisions += 1
                self.events.append(
                    SimEvent(
                        EventType.EVENT_COLLISION,
                        f"robot-pedestrian collision, pedestrian {int(c.ids[slot])}",
                        float(self._ped_dist[slot]),
                        int(c.ids[slot]),
                        self.time_s,
                    )
                )
        self._colliding[:] = now

    def _check_feet(self) -> None:
        """Touchdown / liftoff events per foot, with hysteresis on the vertical contact force."""
        for side in (0, 1):
            fz = float(self._foot_force[side][2])
            if self._foot_down[side] and fz < LIFTOFF_N:
                self._foot_down[side] = False
                self.events.append(
                    SimEvent(EventType.EVENT_CONTACT, f"{FOOT_NAMES[side]} liftoff", fz, side, self.time_s)
                )
            elif not self._foot_down[side] and fz > TOUCHDOWN_N:
                self._foot_down[side] = True
                self.events.append(
                    SimEvent(EventType.EVENT_CONTACT, f"{FOOT_NAMES[side]} touchdown", fz, side, self.time_s)
                )

    def _check_fall_and_goal(self) -> None:
        if not self.fallen:
            status = self._contacts.fall_status(self.data)
            if status.fallen:
                self.fallen = True
                height = float(self.data.xpos[self._pelvis][2])
                self.events.append(
                    SimEvent(EventType.EVENT_FALL, f"robot fell: {status.reason}", height, 0, self.time_s)
                )
        if not self.goal_reached:
            dist = math.hypot(float(self._base_pos[0] - self.goal[0]), float(self._base_pos[1] - self.goal[1]))
            if dist < self.scenario.robot.goal_tolerance_m and self.goal_enabled:
                self.goal_reached = True
                self.events.append(SimEvent(EventType.EVENT_GOAL_REACHED, "goal reached", dist, 0, self.time_s))
        if not self.scenario_ended and self.time_s >= self.scenario.duration_s:
            self.scenario_ended = True
            self.events.append(
                SimEvent(
                    EventType.EVENT_INFO,
                    f"scenario '{self.scenario.name}' duration reached",
                    self.time_s,
                    0,
                    self.time_s,
                )
            )

    # ------------------------------------------------------------------ state out
    def fill_state(self, msg: RobotState) -> None:
        """Write the current state into a (reused) RobotState; the header is the publisher's."""
        # .tolist() then slice assignment: 4 us for all fields vs 12 us assigning ndarrays (upb
        # converts element by element); the temporary lists die at once, so no GC pressure.
        msg.joint_position_rad[:] = self._q_meas.tolist()
        msg.joint_velocity_radps[:] = self._dq_meas.tolist()
        msg.joint_torque_nm[:] = self.tau_applied.tolist()
        msg.imu_quat_wxyz[:] = self._quat_meas.tolist()
        msg.imu_gyro_radps[:] = self._gyro_meas.tolist()
        msg.imu_angular_accel_radps2[:] = self._base_angacc.tolist()
        msg.imu_linear_accel_mps2[:] = self._acc_meas.tolist()
        msg.gt_base_position_m[:] = self._base_pos.tolist()
        msg.gt_base_quat_wxyz[:] = self._base_quat.tolist()
        msg.gt_base_linvel_world_mps[:] = self._base_linvel.tolist()
        msg.gt_base_angvel_body_radps[:] = self._base_angvel.tolist()
        msg.left_foot_force_n[:] = self._foot_force[0].tolist()
        msg.right_foot_force_n[:] = self._foot_force[1].tolist()
        msg.tick = self.tick
        msg.missed_commands = self.missed_commands
        msg.damping_active = self.damping_active

    def fill_pose(self, msg: BasePose) -> None:
        """Planar ground-truth pose (50 Hz topic)."""
        w, x, y, z = (float(v) for v in self._base_quat)
        msg.x_m, msg.y_m, msg.z_m = (float(v) for v in self._base_pos)
        msg.yaw_rad = math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
        msg.vx_mps, msg.vy_mps = float(self._base_linvel[0]), float(self._base_linvel[1])
        # World yaw rate = z row of R(q) times the body angular velocity.
        wx, wy, wz = (float(v) for v in self._base_angvel)
        msg.yaw_rate_radps = (
            2.0 * (x * z - w * y) * wx + 2.0 * (y * z + w * x) * wy + (1.0 - 2.0 * (x * x + y * y)) * wz
        )
        msg.ground_truth = True

    def fill_crowd(self, msg: CrowdState) -> None:
        """Active pedestrians (10 Hz topic)."""
        c = self.crowd
        a = c.active
        msg.id[:] = c.ids[a]
        msg.x_m[:] = c.pos[a, 0]
        msg.y_m[:] = c.pos[a, 1]
        msg.vx_mps[:] = c.vel[a, 0]
        msg.vy_mps[:] = c.vel[a, 1]
        msg.radius_m[:] = c.radius[a]
        if msg.scenario != self._crowd_label:  # (a reused message keeps every assigned string: assign once)
            msg.scenario = self._crowd_label

    def pop_events(self) -> list[SimEvent]:
        """Events since the last call (oldest first)."""
        if not self.events:
            return []
        out = self.events[:]
        self.events.clear()
        return out

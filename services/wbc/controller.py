"""Walking controller: ALIP foot placement + a whole-body law, one ``step()`` per 1 kHz tick.

The whole-body law is configuration (``WalkingConfig.controller``): ``"passivity"`` (default,
passivity.py, docs/PASSIVITY.md) or ``"qp"`` (the TSID-style QP, wbc_qp.py). This class owns
what both share: gait, ALIP, swing, commands, torque blending; it hands the law a ``TaskTargets``
(targets.py) per tick.

Per tick (docs/WALKING.md sec. 5):
  1. state -> Pinocchio q, v (robot_model conversion) -> RobotDynamics (M, h, Jacobians, drifts, CoM, L).
  2. gait: phase s = (t - t0)/T; touchdown when s >= 0.5 and swing Fz > 40 N, or at s >= 1.
     At each touchdown the per-step speed integrator is updated and the next step command consumed.
  3. ALIP (alip.py): L about the stance sole from the centroidal momentum, in the stance-heading frame;
     one-step-ahead placement recomputed every tick, frozen in the last 0.05 s.
  4. targets: pelvis orientation (roll, pitch = 0; yaw = mean foot yaw), CoM height, CoM horizontal
     LIP acceleration (g/H)(c - p_stance) (+ the ankle's velocity feedback), swing foot (swing.py),
     posture about the stand pose; each law adds its own feedback.
  5. the law -> torques, blended after a contact switch (gait.py).
  6. Step-time adaptation only while an ALIP placement clamp is active (_adapt_step_time); this is
     what recovers from 150 N lateral pushes towards the stance side.

Commands: ``set_step_command(v, dtheta)`` applies to the next step that starts (the heading change
once); the half step that starts a walk from a stand is always in place. A step that starts with
no new command walks in place; after ``stand_timeout_s`` without a command the robot stops at the
next touchdown and stands on both feet (double support).
Only actuator torques within limits leave this class: the stall limits, and the motors' torque-speed
envelope with braking past the rated speeds (joint_limits.py).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

import robot_model as rm
from services.wbc.alip import AlipPlanner, StepSpeedIntegrator
from services.wbc.config import WalkingConfig
from services.wbc.dynamics import RobotDynamics, yaw_of
from services.wbc.estimator import BaseStateEstimator
from services.wbc.gait import LEFT, RIGHT, GaitMode, GaitScheduler
from services.wbc.joint_limits import JointSpeedGuard
from services.wbc.passivity import PassivityWBC
from services.wbc.swing import SwingTrajectory
from services.wbc.targets import TaskTargets
from services.wbc.wbc_qp import QpLaw
from shared.limits import turn_ratio

_BOTH_FEET = (LEFT, RIGHT)


@dataclass
class StepRecord:
    """One completed step, recorded at its touchdown (for logs and tests)."""

    index: int = 0
    t_touchdown: float = 0.0
    foot: int = LEFT  # the foot that landed
    landed_xy: tuple[float, float] = (0.0, 0.0)
    target_xy: tuple[float, float] = (0.0, 0.0)  # ALIP target (world) frozen before touchdown
    duration_s: float = 0.0
    commanded_speed_mps: float = 0.0
    measured_speed_mps: float = 0.0
    speed_correction_mps: float = 0.0
    heading_rad: float = 0.0  # stance-heading frame yaw of that step


@dataclass
class GaitStatus:
    mode: int = int(GaitMode.STAND)
    phase: float = 0.0
    stance_foot: int = -1  # LEFT, RIGHT, or -1 in double support
    step_count: int = 0
    swing_target_x: float = 0.0
    swing_target_y: float = 0.0
    heading_des_rad: float = 0.0
    qp_failures: int = 0
    saturated_joints: int = 0
    step_retimes: int = 0  # ticks on which the step time was adapted (lateral clamps, pushes)
    law_fallbacks: int = 0  # ticks the QP re-solved because the passivity law saturated (config)
    turn_clamps: int = 0  # step commands cut by the turn envelope (AlipConfig.turn_*)
    speed_clamps: int = 0  # step commands whose speed change was cut (AlipConfig.max_speed_change_mps)
    steps_without_command: int = 0  # walking steps taken in place: no step command for them


class WalkingController:
    def __init__(self, config: WalkingConfig | None = None) -> None:
        self.config = config or WalkingConfig()
        self._configured = False

    # ------------------------------------------------------------------ lifecycle
    def configure(self) -> None:
        """Load the model and allocate every buffer; ``step()`` allocates nothing large after this."""
        cfg = self.config
        passivity = cfg.controller == "passivity"
        self.dyn = RobotDynamics(coriolis=passivity)
        self.law: QpLaw | PassivityWBC = PassivityWBC(cfg.passivity, self.dyn) if passivity else QpLaw(cfg.qp, self.dyn)
        #: the QP itself (controller = "qp" only): tests and benchmarks look inside it
        self.qp = self.law.qp if isinstance(self.law, QpLaw) else None
        #: passivity: the QP re-solves a tick whose closed-form torques saturate many joints
        n_fb = cfg.passivity.qp_fallback_saturated_joints if passivity else 0
        self._fallback = QpLaw(cfg.qp, self.dyn) if n_fb > 0 else None
        self._fallback_at = n_fb
        self.fallback_ticks = 0
        self.turn_clamps = 0  # step commands whose heading change the turn envelope cut
        self.speed_clamps = 0  # step commands whose speed change AlipConfig.max_speed_change_mps cut
        self.steps_without_command = 0  # steps walked in place: no step command arrived for them
        self._applied_law: QpLaw | PassivityWBC = self.law
        self.joint_guard = JointSpeedGuard(cfg.joint_limits)
        #: the base state from the IMU and the encoders (step_sensors; estimator.py)
        self.estimator = BaseStateEstimator(cfg.estimator, self.dyn)
        self._no_forces = np.zeros(2)
        self.alip = AlipPlanner(cfg.alip, self.dyn.mass, cfg.gait.step_time_s, cfg.gait.step_width_m)
        # periodic LIP orbit: v(tau) = v_avg * (lT/2) / sinh(lT/2) * cosh(l (tau - T/2))
        self._step_time = cfg.gait.step_time_s
        self._ground_grad = np.zeros(2)  # estimated ground slope dz/dx, dz/dy (world)
        self._height_rate = cfg.alip.height_change_mps
        self._ground_latched = False
        self._slope_deadband = math.tan(cfg.swing.slope_deadband_rad)
        self._lam = math.sqrt(cfg.alip.gravity_mps2 / cfg.alip.com_height_m)
        half = 0.5 * self._lam * self._step_time
        self._orbit_speed_scale = half / math.sinh(half)
        nj = rm.NUM_JOINTS
        self.q_nominal = np.asarray(rm.STAND_JOINT_Q, dtype=float)
        self.q = np.zeros(self.dyn.model.nq)
        self.v = np.zeros(self.dyn.nv)
        self.torques = np.zeros(nj)
        self._tau_at_switch = np.zeros(nj)
        self.targets = TaskTargets(q_nominal=self.q_nominal)
        self._target_xy = np.zeros(2)
        self._com_at_step_start = np.zeros(3)
        self.reset()
        self._configured = True

    def reset(self) -> None:
        """Forget the gait: the next ``step()`` starts standing from whatever state it is given
        (a restarted simulation). The model and the buffers are kept; only small gait objects are new."""
        cfg = self.config
        self.gait = GaitScheduler(cfg.gait)
        self.speed_loop = StepSpeedIntegrator(cfg.speed_loop.gain, cfg.speed_loop.clamp_mps, cfg.speed_loop.enabled)
        swing_cfg = cfg.swing
        if cfg.controller == "passivity":
            swing_cfg = dataclasses.replace(swing_cfg, end_height_m=cfg.passivity.swing_end_height_m)
        self.swing = SwingTrajectory(swing_cfg)
        self.targets.swing_ref = self.swing
        self.status = GaitStatus()
        self.last_step = StepRecord()
        self.torques[:] = 0.0
        self._tau_at_switch[:] = 0.0
        self._t_step_start = 0.0
        self._ground_grad[:] = 0.0
        self._ground_latched = False
        self._heading_frame = 0.0
        self._swing_yaw_target = 0.0
        self.heading_des = 0.0
        self._v_cmd_step = 0.0  # command applied to the current step
        self._v_cmd_prev_step = 0.0  # ... and to the step before it (the speed loop's reference)
        self._v_walked = 0.0  # average speed of the last completed step (0 from a stand)
        self._height_ref = cfg.alip.com_height_m  # CoM height target above the feet (set on the first tick)
        self._t_height = 0.0
        self._pending: tuple[float, float] | None = None
        self._stand_at: float | None = None  # request_stand: stand at the first touchdown after this time
        self._t_last_command = -math.inf
        self._t = 0.0
        self._started = False
        self.step_retimes = 0

    # ------------------------------------------------------------------ commands
    def turn_limit(self, v_sagittal_mps: float) -> float:
        """The heading change allowed for one step at this commanded speed (the turn envelope)."""
        a = self.config.alip
        ratio = turn_ratio(v_sagittal_mps, a.turn_full_below_mps, a.turn_max_speed_mps, a.turn_ratio_at_max_speed)
        return a.max_heading_change_rad * float(ratio)

    def limit_speed_change(self, v_from_mps: float, v_to_mps: float) -> float:
        """The speed commanded for the next step after the step-to-step limits (AlipConfig)."""
        a = self.config.alip
        up = abs(v_to_mps) > abs(v_from_mps) and v_to_mps * v_from_mps >= 0.0
        if not up:
            return min(max(v_to_mps, v_from_mps - a.max_speed_drop_mps), v_from_mps + a.max_speed_drop_mps)
        dv = a.max_speed_change_mps
        if abs(v_to_mps) > a.fast_from_mps:
            # the part of the change below fast_from may still go at the full rate
            dv = max(a.fast_speed_change_mps, min(dv, a.fast_from_mps - abs(v_from_mps)))
        return min(max(v_to_mps, v_from_mps - dv), v_from_mps + dv)

    def set_step_command(self, v_sagittal_mps: float, heading_change_rad: float) -> None:
        """One command per step (0.4 s): sagittal speed and heading change for the next step.

        The latest command wins; it is stored as one tuple (a single atomic assignment), so a
        transport callback on another thread may call this while ``step()`` runs.
        """
        self._pending = (float(v_sagittal_mps), float(heading_change_rad))
        self._t_last_command = self._t

    def request_stand(self, after_s: float) -> None:
        """Stop and stand soon (the service's real-time guard): the next step walks in place and
        the robot stands at the first touchdown ``after_s`` after this, whatever commands say
        meanwhile, until ``resume()``. Two steps in place take a 0.7 m/s walk to rest."""
        self._stand_at = self._t + after_s
        self._pending = None

    def resume(self) -> None:
        """Commands rule again."""
        self._stand_at = None

    # ------------------------------------------------------------------ main tick
    def step(
        self,
        t: float,
        q_joint: np.ndarray,
        dq_joint: np.ndarray,
        base_pos: np.ndarray,
        base_quat_wxyz: np.ndarray,
        base_linvel_world: np.ndarray,
        base_angvel_body: np.ndarray,
        foot_forces: np.ndarray,
    ) -> np.ndarray:
        """Joint torques (Nm, JOINT_NAMES order, within limits). The returned array is reused."""
        if not self._configured:
            raise RuntimeError("WalkingController.configure() must be called before step()")
        self._t = t
        rm.state_to_pin(
            base_pos, base_quat_wxyz, base_linvel_world, base_angvel_body, q_joint, dq_joint, self.q, self.v
        )
        dyn = self.dyn
        dyn.update(self.q, self.v)
        gait = self.gait
        if not self._started:
            self._started = True
            self.heading_des = 0.5 * (yaw_of(dyn.foot_rot[LEFT]) + yaw_of(dyn.foot_rot[RIGHT]))
            gait.stop(t)
            gait.last_switch_t = -math.inf  # nothing to blend from on the first tick
            # the height target starts where the CoM is and moves to H at a bounded rate: a step
            # change (the stand keyframe's 0.913 m to H = 0.85 m) asks for more than gravity's
            # downward acceleration on the first ticks, i.e. soles that pull on the ground
            self._height_ref = float(dyn.com[2] - 0.5 * (dyn.foot_pos[LEFT, 2] + dyn.foot_pos[RIGHT, 2]))
        h_goal = self.config.alip.com_height_m
        if self._height_ref != h_goal:
            dh = self._height_rate * max(t - self._t_height, 0.0)
            self._height_ref = min(max(h_goal, self._height_ref - dh), self._height_ref + dh)
        self._t_height = t

        # ---- mode and step transitions ----
        if gait.mode == GaitMode.STAND:
            if self._pending is not None and self._stand_at is None:
                self._start_walking(t)
        else:
            gait.update_phase(t)
            if gait.touchdown(foot_forces, dyn, self.swing):
                self._on_touchdown(t)
        if gait.mode == GaitMode.WALK:
            gait.update_phase(t)

        # ---- targets and the whole-body law ----
        if gait.mode == GaitMode.WALK:
            self._walking_targets(t)
            feet, swing = (gait.stance,), gait.swing
        else:
            self._standing_targets()
            feet, swing = _BOTH_FEET, LEFT
        law = self.law
        tau = law.solve(feet, swing, self.targets, q_joint, dq_joint)
        if self._fallback is not None and law.saturated_body_joints >= self._fallback_at:
            law = self._fallback
            tau = law.solve(feet, swing, self.targets, q_joint, dq_joint)
            self.fallback_ticks += 1
        self._applied_law = law
        beta = gait.blend_weight(t)
        if beta < 1.0:
            # torque blending after a contact switch (impacts); both ends are
            # within the limits (the laws clip), so their convex combination is too
            np.multiply(tau, beta, out=self.torques)
            self.torques += (1.0 - beta) * self._tau_at_switch
        else:
            self.torques[:] = tau
        self.joint_guard.apply(self.torques, dq_joint)
        self._update_status()
        return self.torques

    def step_sensors(
        self,
        t: float,
        q_joint: np.ndarray,
        dq_joint: np.ndarray,
        imu_quat_wxyz: np.ndarray,
        imu_gyro_radps: np.ndarray,
        imu_acc_mps2: np.ndarray,
        foot_forces: np.ndarray | None = None,
        start_xy: tuple[float, float] | np.ndarray = (0.0, 0.0),
    ) -> np.ndarray:
        """``step()`` from the robot's own sensors: the base state is estimated (``self.estimator``,
        estimator.py, docs/WALKING.md sec. 7) from the IMU, the encoders and the gait's stance.

        ``foot_forces`` is read by the "force" touchdown mode only (None: no force sensing).
        ``start_xy``: where the estimate puts the base when the controller (re)starts standing (a
        localisation's fix; leg odometry only knows where it started); ignored otherwise.
        """
        if not self._configured:
            raise RuntimeError("WalkingController.configure() must be called before step_sensors()")
        est = self.estimator
        if not self._started:  # a (re)start: the gait starts standing, and so does the estimate
            est.reset(start_xy)
        gait = self.gait
        stance = gait.stance if gait.mode == GaitMode.WALK else -1
        est.update(t, q_joint, dq_joint, imu_quat_wxyz, imu_gyro_radps, imu_acc_mps2, stance)
        forces = self._no_forces if foot_forces is None else foot_forces
        return self.step(
            t, q_joint, dq_joint, est.base_pos, est.base_quat_wxyz, est.base_linvel_world, est.base_angvel_body, forces
        )

    # ------------------------------------------------------------------ transitions
    def _start_walking(self, t: float) -> None:
        self._tau_at_switch[:] = self.torques
        # first stance: the foot on the side the CoM is nearer to (right when centred)
        dyn = self.dyn
        d_left = np.linalg.norm(dyn.com[:2] - dyn.foot_pos[LEFT, :2])
        d_right = np.linalg.norm(dyn.com[:2] - dyn.foot_pos[RIGHT, :2])
        first = LEFT if d_left < d_right - 1e-3 else RIGHT
        self.gait.start_walking(t, first)
        self._v_walked = 0.0
        self.speed_loop.reset()
        # the half step out of the stand is a start-up step in place; the command that started
        # the walk stays pending for the first full step
        self._begin_step(t, consume_command=False)

    def _on_touchdown(self, t: float) -> None:
        gait, dyn = self.gait, self.dyn
        landed = gait.swing
        duration = t - self._t_step_start
        # per-step speed measurement along the heading of the step that just ended
        dx = dyn.com[0] - self._com_at_step_start[0]
        dy = dyn.com[1] - self._com_at_step_start[1]
        measured = (math.cos(self._heading_frame) * dx + math.sin(self._heading_frame) * dy) / max(duration, 1e-3)
        # The speed of the step that just ended was set by the foot placed at the end of the step
        # before it, i.e. with that step's command: compare with it, or a speed change winds the
        # integrator up on a one-step lag.
        correction = self.speed_loop.update(self._v_cmd_prev_step, measured)
        rec = self.last_step
        rec.index = gait.step_count
        rec.t_touchdown = t
        rec.foot = landed
        rec.landed_xy = (float(dyn.foot_pos[landed, 0]), float(dyn.foot_pos[landed, 1]))
        rec.target_xy = (float(self._target_xy[0]), float(self._target_xy[1]))
        rec.duration_s = duration
        rec.commanded_speed_mps = self._v_cmd_step
        rec.measured_speed_mps = measured
        self._v_walked = measured
        rec.speed_correction_mps = correction
        rec.heading_rad = self._heading_frame
        self._tau_at_switch[:] = self.torques
        stale = t - self._t_last_command > self.config.gait.stand_timeout_s
        if self._stand_at is not None and t >= self._stand_at:
            self._pending = None  # stand requested: whatever commands say
            stale = True
        if stale and self._pending is None:
            gait.stop(t)
            gait.step_count += 1
            self.speed_loop.reset()
            return
        gait.switch(t)
        self._begin_step(t)

    def _begin_step(self, t: float, consume_command: bool = True) -> None:
        """A new single-support step starts: consume the command, reset the swing start."""
        gait, dyn, cfg = self.gait, self.dyn, self.config
        if consume_command and self._pending is not None and self._stand_at is None:
            v_cmd, dtheta = self._pending
            self._pending = None
            limited = self.limit_speed_change(self._v_cmd_step, v_cmd)
            if limited != v_cmd:
                v_cmd = limited
                self.speed_clamps += 1
            # the turn envelope at the speed the robot has, not only the one it is asked for: a
            # command to slow down arrives a step before the body has slowed. The speed it has is
            # the last step's average (the CoM's speed at touchdown is ~1.15x that, sec. 1)
            lim = self.turn_limit(max(abs(v_cmd), abs(self._v_walked)))
            if abs(dtheta) > lim:
                self.turn_clamps += 1
            self.heading_des += max(-lim, min(lim, dtheta))
        else:
            v_cmd = 0.0  # no command for this step: walk in place
            self.steps_without_command += 1
        self._v_cmd_prev_step = self._v_cmd_step
        self._v_cmd_step = v_cmd
        stance = gait.stance
        self._heading_frame = yaw_of(dyn.foot_rot[stance])
        # anti-windup: the swing foot turns at most ``lim`` from the stance foot per step, so a
        # desired heading further ahead is unreachable and would only run away from the feet
        lim_h = cfg.alip.max_heading_change_rad
        ahead = math.remainder(self.heading_des - self._heading_frame, 2.0 * math.pi)
        if abs(ahead) > lim_h:
            self.heading_des = self._heading_frame + math.copysign(lim_h, ahead)
        # swing foot yaw: towards the desired heading, at most max_heading_change from the stance foot
        lim = cfg.alip.max_heading_change_rad
        err = math.remainder(self.heading_des - self._heading_frame, 2.0 * math.pi)
        self._swing_yaw_target = self._heading_frame + max(-lim, min(lim, err))
        self._com_at_step_start[:] = dyn.com
        self._ground_latched = False
        self._t_step_start = t
        sw = gait.swing
        self.swing.reset(dyn.foot_pos[sw], yaw_of(dyn.foot_rot[sw]))

    # ------------------------------------------------------------------ targets
    def _walking_targets(self, t: float) -> None:
        cfg, dyn, gait, tg = self.config, self.dyn, self.gait, self.targets
        stance, swing = gait.stance, gait.swing
        s = gait.phase
        p_st = dyn.foot_pos[stance]
        H = cfg.alip.com_height_m
        g = cfg.alip.gravity_mps2
        # ---- ALIP state about the stance sole, stance-heading frame (docs/WALKING.md sec. 1) ----
        psi = self._heading_frame
        c, sn = math.cos(psi), math.sin(psi)
        com = dyn.com
        rel0, rel1 = com[0] - p_st[0], com[1] - p_st[1]
        L = dyn.angular_momentum_about(p_st)
        xc = c * rel0 + sn * rel1
        yc = -sn * rel0 + c * rel1
        lx = c * L[0] + sn * L[1]
        ly = -sn * L[0] + c * L[1]
        remaining = gait.remaining_s
        v_des = self._v_cmd_step + self.speed_loop.correction_mps
        if remaining > cfg.alip.freeze_before_touchdown_s:
            pred = self.alip.plan(xc, yc, lx, ly, remaining, v_des, 0.0, stance == LEFT)
            self._target_xy[0] = p_st[0] + c * pred.step_x - sn * pred.step_y
            self._target_xy[1] = p_st[1] + sn * pred.step_x + c * pred.step_y
            margin = cfg.gait.clamp_active_margin_m
            if abs(pred.raw_step_y - pred.step_y) > margin or (
                cfg.gait.adapt_on_sagittal_clamp and abs(pred.raw_step_x - pred.step_x) > margin
            ):
                self._adapt_step_time(t, xc, yc, lx, ly, stance == LEFT, pred.ly_des, swing)
                s = gait.phase
        # ---- swing foot ----
        sw_ref = self.swing
        if s >= self.config.swing.ground_estimate_phase and not self._ground_latched:
            self._latch_ground_slope(stance)
        sw_ref.evaluate(s, self._target_xy, self._ground_height_at(p_st, self._target_xy), self._swing_yaw_target,
                        gait.phase_rate)  # fmt: skip
        # ---- CoM: LIP horizontally, height H ----
        tg.walking = True
        tg.stance, tg.swing = stance, swing
        # terrain-relative: H above the stance sole, not above z = 0 (on a slope or a step a world
        # height crouches the robot uphill and straightens the stance knee into its stop downhill)
        tg.com_height_m = p_st[2] + self._height_ref
        tg.com_lip_acc[0] = (g / H) * rel0
        tg.com_lip_acc[1] = (g / H) * rel1
        v_now = c * dyn.com_vel[0] + sn * dyn.com_vel[1]
        # The ankle's reference is the periodic LIP orbit's speed at this moment of the step, not
        # the step's average: over a step the CoM speed swings from 0.93 to 1.15 x the average
        # (lam T = 1.36), and feeding back against the average spent ~20 N m of the 40 N m ankle
        # on that swing at 1.4 m/s, which left the pelvis pitch to run away (docs/WALKING.md sec. 1).
        tau = min(max(t - gait.step_start_t, 0.0), self._step_time)
        v_ref = v_des * self._orbit_speed_scale * math.cosh(self._lam * (tau - 0.5 * self._step_time))
        fb = (g / H) * cfg.passivity.ankle_velocity_gain * (v_ref - v_now)
        tg.ankle_acc[0] = c * fb
        tg.ankle_acc[1] = sn * fb
        # ---- pelvis yaw = mean of the stance yaw and the swing yaw reference ----
        yaw_st = yaw_of(dyn.foot_rot[stance])
        tg.pelvis_yaw_rad = yaw_st + 0.5 * math.remainder(sw_ref.yaw - yaw_st, 2.0 * math.pi)

    def _latch_ground_slope(self, stance: int) -> None:
        """The ground's slope, read once per step from the stance sole once it has settled flat on
        it (no perception: a flat-footed robot feels the slope it stands on). Averaged over steps;
        below ``SwingConfig.slope_deadband_rad`` it is flat, so a sole rocking on flat ground does
        not tilt the next foothold."""
        self._ground_latched = True
        n = self.dyn.foot_rot[stance][:, 2]  # the sole's normal, world axes
        nz = max(n[2], 0.5)
        gx, gy = -n[0] / nz, -n[1] / nz  # dz/dx, dz/dy of the plane under the sole
        k = self.config.swing.slope_filter
        self._ground_grad[0] += k * (gx - self._ground_grad[0])
        self._ground_grad[1] += k * (gy - self._ground_grad[1])

    def _ground_height_at(self, p_st: np.ndarray, xy: np.ndarray) -> float:
        """Expected ground height at ``xy``: the stance sole's height plus the estimated slope."""
        gx, gy = self._ground_grad
        if math.hypot(gx, gy) < self._slope_deadband:
            return float(p_st[2])
        dz = gx * (xy[0] - p_st[0]) + gy * (xy[1] - p_st[1])
        lim = self.config.swing.max_ground_step_m
        return float(p_st[2]) + min(max(dz, -lim), lim)

    def _adapt_step_time(
        self, t: float, xc: float, yc: float, lx: float, ly: float, stance_is_left: bool, ly_des: float, swing: int
    ) -> None:
        """Re-time the step when a lateral placement clamp is active (e.g. after a lateral push).

        A push towards the stance side asks the swing foot to cross the stance leg, and a hard
        push outwards asks for more than the reach; the one-step ALIP placement (docs/WALKING.md sec. 1)
        then cannot reach L_des. Changing when the step ends changes both where the CoM is at
        touchdown and how soon the next, unclamped foot can act, so pick the remaining time that
        minimises the two-step L error (alip.two_step_error), among the times in which the swing
        foot can still cover its remaining distance (GaitConfig.max_swing_speed_mps).
        """
        gcfg, gait = self.config.gait, self.gait
        lo, hi = gcfg.adapt_phase_window
        if not lo <= gait.phase <= hi:
            return
        elapsed = t - gait.step_start_t
        current = gait.remaining_s
        dyn = self.dyn
        to_go = math.hypot(self._target_xy[0] - dyn.foot_pos[swing, 0], self._target_xy[1] - dyn.foot_pos[swing, 1])
        min_remaining = to_go / gcfg.max_swing_speed_mps
        best, best_cost = current, math.inf
        for offset in gcfg.step_time_offsets_s:
            remaining = current + offset
            total = elapsed + remaining
            if offset != 0.0 and (
                remaining < max(0.05, min_remaining) or total < gcfg.min_step_time_s or total > gcfg.max_step_time_s
            ):
                continue
            cost = self.alip.two_step_error(xc, yc, lx, ly, remaining, stance_is_left, ly_des)
            cost += gcfg.step_time_change_weight * offset * offset
            if cost < best_cost:
                best, best_cost = remaining, cost
        if gait.retime_step(t, best):
            gait.update_phase(t)
            self.step_retimes += 1

    def _standing_targets(self) -> None:
        dyn, tg = self.dyn, self.targets
        tg.walking = False
        tg.com_xy_m[0] = 0.5 * (dyn.foot_pos[LEFT, 0] + dyn.foot_pos[RIGHT, 0])
        tg.com_xy_m[1] = 0.5 * (dyn.foot_pos[LEFT, 1] + dyn.foot_pos[RIGHT, 1])
        tg.com_height_m = 0.5 * (dyn.foot_pos[LEFT, 2] + dyn.foot_pos[RIGHT, 2]) + self._height_ref
        yl, yr = yaw_of(dyn.foot_rot[LEFT]), yaw_of(dyn.foot_rot[RIGHT])
        tg.pelvis_yaw_rad = yr + 0.5 * math.remainder(yl - yr, 2.0 * math.pi)

    def _update_status(self) -> None:
        st, gait = self.status, self.gait
        st.mode = int(gait.mode)
        st.phase = gait.phase
        st.stance_foot = gait.stance if gait.mode == GaitMode.WALK else -1
        st.step_count = gait.step_count
        st.swing_target_x = float(self._target_xy[0])
        st.swing_target_y = float(self._target_xy[1])
        st.heading_des_rad = self.heading_des
        st.qp_failures = self.law.failures
        st.saturated_joints = self._applied_law.saturated_joints
        st.law_fallbacks = self.fallback_ticks
        st.step_retimes = self.step_retimes
        st.turn_clamps = self.turn_clamps
        st.speed_clamps = self.speed_clamps
        st.steps_without_command = self.steps_without_command


__all__ = ["WalkingController", "GaitStatus", "StepRecord", "LEFT", "RIGHT"]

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
Only actuator torques within limits leave this class.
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
from services.wbc.gait import LEFT, RIGHT, GaitMode, GaitScheduler
from services.wbc.passivity import PassivityWBC
from services.wbc.swing import SwingTrajectory
from services.wbc.targets import TaskTargets
from services.wbc.wbc_qp import QpLaw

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
        self._applied_law: QpLaw | PassivityWBC = self.law
        self.alip = AlipPlanner(cfg.alip, self.dyn.mass, cfg.gait.step_time_s, cfg.gait.step_width_m)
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
        self._heading_frame = 0.0
        self._swing_yaw_target = 0.0
        self.heading_des = 0.0
        self._v_cmd_step = 0.0  # command applied to the current step
        self._v_cmd_prev_step = 0.0  # ... and to the step before it (the speed loop's reference)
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
        full, vmax = a.turn_full_below_mps, a.turn_max_speed_mps
        x = min(max((abs(v_sagittal_mps) - full) / max(vmax - full, 1e-9), 0.0), 1.0)
        return a.max_heading_change_rad * (1.0 - x * (1.0 - a.turn_ratio_at_max_speed))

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

        # ---- mode and step transitions ----
        if gait.mode == GaitMode.STAND:
            if self._pending is not None and self._stand_at is None:
                self._start_walking(t)
        else:
            gait.update_phase(t)
            if gait.touchdown(foot_forces):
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
        self._update_status()
        return self.torques

    # ------------------------------------------------------------------ transitions
    def _start_walking(self, t: float) -> None:
        self._tau_at_switch[:] = self.torques
        # first stance: the foot on the side the CoM is nearer to (right when centred)
        dyn = self.dyn
        d_left = np.linalg.norm(dyn.com[:2] - dyn.foot_pos[LEFT, :2])
        d_right = np.linalg.norm(dyn.com[:2] - dyn.foot_pos[RIGHT, :2])
        first = LEFT if d_left < d_right - 1e-3 else RIGHT
        self.gait.start_walking(t, first)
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
            lim = self.turn_limit(v_cmd)
            if abs(dtheta) > lim:
                self.turn_clamps += 1
            self.heading_des += max(-lim, min(lim, dtheta))
        else:
            v_cmd = 0.0  # no command for this step: walk in place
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
            if abs(pred.raw_step_y - pred.step_y) > cfg.gait.clamp_active_margin_m:
                self._adapt_step_time(t, xc, yc, lx, ly, stance == LEFT, pred.ly_des, swing)
                s = gait.phase
        # ---- swing foot ----
        sw_ref = self.swing
        sw_ref.evaluate(s, self._target_xy, p_st[2], self._swing_yaw_target, gait.phase_rate)
        # ---- CoM: LIP horizontally, height H ----
        tg.walking = True
        tg.stance, tg.swing = stance, swing
        tg.com_height_m = H
        tg.com_lip_acc[0] = (g / H) * rel0
        tg.com_lip_acc[1] = (g / H) * rel1
        v_now = c * dyn.com_vel[0] + sn * dyn.com_vel[1]
        fb = (g / H) * cfg.passivity.ankle_velocity_gain * (v_des - v_now)
        tg.ankle_acc[0] = c * fb
        tg.ankle_acc[1] = sn * fb
        # ---- pelvis yaw = mean of the stance yaw and the swing yaw reference ----
        yaw_st = yaw_of(dyn.foot_rot[stance])
        tg.pelvis_yaw_rad = yaw_st + 0.5 * math.remainder(sw_ref.yaw - yaw_st, 2.0 * math.pi)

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
        tg.com_height_m = self.config.alip.com_height_m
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


__all__ = ["WalkingController", "GaitStatus", "StepRecord", "LEFT", "RIGHT"]

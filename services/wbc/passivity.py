"""Passivity-based whole-body law (Slotine-Li form) with ankle actuation: closed form, one small
dense factorisation per tick. Equations and the reason for each term: docs/PASSIVITY.md.

Rigid-body dynamics (Pinocchio coordinates, nv = 26): M(q) qdd + C(q, v) v + g(q) = S' tau + Jc' lam.
Outputs, stacked with the stance-sole constraint rows into one square matrix A (26 x 26):
  single support: stance sole (6, LOCAL) | pelvis angular velocity (3, body) | CoM (3) |
                  swing sole (6, world axes) | arm joints (8)
  double support: left sole (6) | right sole (6) | pelvis (3) | CoM (3) | arm joints (8)
For output k with error e_k, desired rate yd_k and acceleration ydd_k:
  reference rate   yd_r  = yd_d - Lambda e           (contact rows: 0)
  reference accel  ydd_r = ydd_d - Lambda (yd - yd_d) (contact rows: -k Jc v, the drift-free contact)
  A v_r = yd_r,  A vd_r = ydd_r - Adot v             (one LU, both right-hand sides)
  s = v - v_r (sliding variable); damping K_D = A' W A (task-space, W = kd * the output's inertia)
  Q = M vd_r + C v_r + g - K_D s
  S' tau + Jc' lam = Q:   single support  lam = Jb'^-1 Q_b,  tau = Q_j - Jj' lam (unique);
                          double support  lam = weighted least-norm split of Q_b over the feet.
With the contact eliminated this is tau = Mbar qdd_r + Cbar qd_r + gbar - K_D s on the constraint
manifold, and Mbar_dot - 2 Cbar is skew-symmetric (tests/wbc/test_passivity.py checks both the
full model's Mdot - 2C and this reduced form).

Ankle actuation (single support): the CoM's horizontal rows have no Lambda and take the LIP
acceleration (g/H)(c - p_stance + kv (v_des - v)), so the stance ankle torques follow the ALIP with
velocity feedback. If the resulting sole moment leaves the CoP box (|m_y| <= dx f_z, |m_x| <= dy f_z)
or the yaw-moment limit (|m_z| <= r f_z), the three "soft" outputs (CoM x, CoM y, pelvis yaw) give
up exactly enough of their acceleration to put the violated moments on their limits (least-norm, from
the same LU's extra columns): the moment is clamped and every other output is still tracked.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

import robot_model as rm
from services.wbc import passivity_kernel as kernel
from services.wbc.config import OutputGains, PassivityConfig, SwingConfig
from services.wbc.dynamics import RobotDynamics
from services.wbc.gait import LEFT, RIGHT
from services.wbc.swing import SwingTrajectory
from services.wbc.targets import TaskTargets

_N_ARM = 8


class _Layout:
    """Row layout, fixed selection rows and gains for one contact count."""

    def __init__(self, n_contacts: int, nv: int) -> None:
        self.nc = n_contacts
        self.c_end = 6 * n_contacts
        self.pelvis = self.c_end
        self.com = self.pelvis + 3
        self.swing = self.com + 3 if n_contacts == 1 else -1
        self.arms = nv - _N_ARM
        self.rows = np.array([self.pelvis, self.com, self.swing, self.arms], dtype=np.int64)
        assert (self.swing + 6 if n_contacts == 1 else self.com + 3) == self.arms
        self.A = np.zeros((nv, nv))
        self.A[self.pelvis : self.pelvis + 3, 3:6] = np.eye(3)  # pelvis angular velocity (body) = v[3:6]
        self.A[self.arms :, nv - _N_ARM :] = np.eye(_N_ARM)  # arm joints
        self.lam = np.zeros(nv)
        self.kd = np.zeros(nv)
        self.W = np.zeros(nv)  # task-space damping, kd * the output's inertia (set at configure)
        # per-row errors, desired rates / accelerations and drift (Adot v); one set per layout so a
        # row keeps its meaning (rows this law never writes stay zero)
        self.E = np.zeros(nv)
        self.YD = np.zeros(nv)
        self.YDD = np.zeros(nv)
        self.DRIFT = np.zeros(nv)

    def set_gains(self, rows: slice, g: OutputGains) -> None:
        self.lam[rows] = g.lam
        self.kd[rows] = g.kd


class PassivityWBC:
    """The law above; ``solve()`` returns joint torques (Nm, preallocated), clipped to the limits."""

    def __init__(self, config: PassivityConfig, dynamics: RobotDynamics) -> None:
        if not dynamics.with_coriolis:
            raise ValueError("PassivityWBC needs RobotDynamics(coriolis=True)")
        self.config = config
        self.dyn = dynamics
        nv = dynamics.nv
        self.nv = nv
        self.n_joints = nv - 6
        self.tau_max = np.asarray(rm.TORQUE_LIMITS_NM, dtype=float)
        # the ankles carry the sole-limited LIP actuation: clipping them is the CoP limit at work,
        # not a task the law cannot meet, so they do not count towards the QP fallback
        self._body_joint = np.array(["ankle" not in n for n in rm.JOINT_NAMES])
        c = config
        walk, stand = _Layout(1, nv), _Layout(2, nv)
        walk.set_gains(slice(walk.pelvis, walk.pelvis + 3), c.pelvis_orientation)
        walk.set_gains(slice(walk.com + 2, walk.com + 3), c.com_height)  # CoM x, y: LIP, no feedback
        walk.set_gains(slice(walk.swing, walk.swing + 3), c.swing_position)
        walk.set_gains(slice(walk.swing + 3, walk.swing + 6), c.swing_orientation)
        walk.set_gains(slice(walk.arms, nv), c.arm_posture)
        stand.set_gains(slice(stand.pelvis, stand.pelvis + 3), c.pelvis_orientation)
        stand.set_gains(slice(stand.com, stand.com + 2), c.com_stand)
        stand.set_gains(slice(stand.com + 2, stand.com + 3), c.com_height)
        stand.set_gains(slice(stand.arms, nv), c.arm_posture)
        self.layouts = {1: walk, 2: stand}
        # per-tick work arrays (the kernel writes into them)
        self.Q = np.zeros(nv)  # generalised force commanded (after any contact-bound correction)
        self.v_r = np.zeros(nv)
        self.vd_r = np.zeros(nv)
        self._com_acc = np.zeros(2)
        self._ref_yaw = np.zeros(3)
        self._zero3 = np.zeros(3)
        self._eye3 = np.eye(3)
        wrench_w = np.array([1.0, 1.0, 1.0, c.moment_weight, c.moment_weight, c.moment_weight])
        self._w_inv12 = 1.0 / np.concatenate((wrench_w, wrench_w))
        self.torques = np.zeros(self.n_joints)
        self._tau_out = np.zeros(self.n_joints)
        self.wrenches = np.zeros((2, 6))  # per foot [left, right], sole frame; zero when not in contact
        self._wrench_out = np.zeros((2, 6))  # per stance block, in stance_feet order
        self.failures = 0  # singular output matrix (the tick keeps the previous torques)
        self._counts = np.zeros(6, dtype=np.int64)  # contact_clamps, per bound kind; joints, body joints saturated now
        # bounds on the stance wrench [f; m] (sole frame): component, ratio to f_z, counter kind
        # m_x (CoP y), m_y (CoP x): CoP box; m_z: yaw moment; f_x, f_y: friction box
        self._bound_comps = np.array([3, 4, 5, 0, 1], dtype=np.int64)
        mu = c.friction_coefficient
        self._bound_ratios = np.array([c.cop_half_width_m, c.cop_half_length_m, c.yaw_moment_ratio, mu, mu])
        self._bound_kinds = np.array([1, 1, 2, 3, 3], dtype=np.int64)
        # soft outputs: CoM x, y cheap; pelvis roll, pitch, yaw dear (their acceleration change's cost)
        self._soft_rows = np.array([walk.com, walk.com + 1, walk.pelvis, walk.pelvis + 1, walk.pelvis + 2])
        pw = c.pelvis_soft_weight
        self._soft_w_inv = 1.0 / np.array([1.0, 1.0, pw, pw, pw])
        self._init_damping()

    # ------------------------------------------------------------------ set-up
    def _init_damping(self) -> None:
        """W = kd * m_k, m_k = the inertia of output k with the others held (diag of A^-T M A^-1)
        at the stand pose: gains in 1/s, like the QP's, whatever an output's mass."""
        dyn = self.dyn
        q = np.zeros(dyn.model.nq)
        rm.mj_to_pin_q(rm.stand_qpos(), q)
        dyn.update(q, np.zeros(self.nv))
        for n, lay in self.layouts.items():
            feet = (LEFT, RIGHT) if n == 2 else (RIGHT,)
            self._fill_rows(lay, feet, LEFT)
            Ainv = np.linalg.inv(lay.A)
            inertia = np.einsum("ij,ik,kj->j", Ainv, dyn.M, Ainv)  # diag(A^-T M A^-1)
            lay.W[:] = lay.kd * inertia
            lay.W[: lay.c_end] = 0.0
        # Compile (or load from numba's cache) every kernel path now, with this tick's real array
        # types, so the first control tick does not: a cold compile takes seconds.
        warm = TaskTargets(q_nominal=np.asarray(rm.STAND_JOINT_Q, dtype=float))
        q_joint = np.asarray(rm.STAND_JOINT_Q, dtype=float)
        for n in (2, 1):
            warm.walking = n == 1
            if warm.walking:
                warm.swing_ref = SwingTrajectory(SwingConfig())
            self.solve((LEFT, RIGHT) if n == 2 else (RIGHT,), LEFT, warm, q_joint, np.zeros_like(q_joint))
        self.failures = 0
        self._counts[:] = 0

    def _fill_rows(self, lay: _Layout, stance_feet: tuple[int, ...], swing: int) -> None:
        """The rows of A that move (sole Jacobians, CoM Jacobian) and their drifts, straight from
        Pinocchio's data (RobotDynamics.update ran this tick) into the layout's arrays."""
        dyn, A, D = self.dyn, lay.A, lay.DRIFT
        model, data, fids = dyn.model, dyn.data, dyn.foot_frame_ids
        for k, foot in enumerate(stance_feet):
            A[6 * k : 6 * k + 6] = pin.getFrameJacobian(model, data, fids[foot], pin.LOCAL)
            D[6 * k : 6 * k + 6] = pin.getFrameClassicalAcceleration(model, data, fids[foot], pin.LOCAL).vector
        A[lay.com : lay.com + 3] = dyn.J_com
        D[lay.com : lay.com + 3] = dyn.com_drift
        if lay.swing >= 0:
            sw, fid = lay.swing, fids[swing]
            A[sw : sw + 6] = pin.getFrameJacobian(model, data, fid, pin.LOCAL_WORLD_ALIGNED)
            D[sw : sw + 6] = pin.getFrameClassicalAcceleration(model, data, fid, pin.LOCAL_WORLD_ALIGNED).vector

    # ------------------------------------------------------------------ per tick
    def solve(
        self, stance_feet: tuple[int, ...], swing: int, t: TaskTargets, q_joint: np.ndarray, dq_joint: np.ndarray
    ) -> np.ndarray:
        cfg, dyn = self.config, self.dyn
        lay = self.layouts[len(stance_feet)]
        self._fill_rows(lay, stance_feet, swing)
        A = lay.A
        E, YD, YDD, DRIFT = lay.E, lay.YD, lay.YDD, lay.DRIFT
        # contact rows: E = YD = 0; YDD = -k Jc v (the kernel, from A v)
        if t.walking:
            com_target = self._com_acc
            com_target[0] = t.com_lip_acc[0] + t.ankle_acc[0]
            com_target[1] = t.com_lip_acc[1] + t.ankle_acc[1]
            ref = t.swing_ref
            self._ref_yaw[:] = (ref.yaw, ref.yaw_rate, ref.yaw_acc)
            kernel.fill_errors(
                E, YD, YDD, lay.rows, dyn.pelvis_rotation, t.pelvis_yaw_rad, dyn.com, dyn.com_vel, t.com_height_m,
                True, com_target, dyn.foot_pos[swing], dyn.foot_rot[swing], ref.pos, ref.vel, ref.acc,
                self._ref_yaw, q_joint[lay.arms - 6 :], t.q_nominal[lay.arms - 6 :],
            )  # fmt: skip
        else:
            kernel.fill_errors(
                E, YD, YDD, lay.rows, dyn.pelvis_rotation, t.pelvis_yaw_rad, dyn.com, dyn.com_vel, t.com_height_m,
                False, t.com_xy_m, self._zero3, self._eye3, self._zero3, self._zero3, self._zero3, self._ref_yaw,
                q_joint[lay.arms - 6 :], t.q_nominal[lay.arms - 6 :],
            )  # fmt: skip
        # ---- the rest is one compiled call (passivity_kernel.solve) ----
        try:
            kernel.solve(
                A, dyn.M, dyn.C, dyn.h, dyn.v, E, YD, YDD, DRIFT, lay.lam, lay.W, lay.nc,
                cfg.contact_velocity_damping, self._soft_rows, self._soft_w_inv, self._bound_comps,
                self._bound_ratios, self._bound_kinds, self._w_inv12, self.tau_max, self._body_joint, self._tau_out,
                self._wrench_out, self.Q, self.v_r, self.vd_r, self._counts,
            )  # fmt: skip
        except np.linalg.LinAlgError:
            self.failures += 1  # singular outputs (a straight stance knee): keep the previous torques
            return self.torques
        self.torques[:] = self._tau_out
        self.wrenches[:] = 0.0
        for k, foot in enumerate(stance_feet):
            self.wrenches[foot] = self._wrench_out[k]
        return self.torques

    @property
    def contact_clamps(self) -> int:
        """Ticks on which a stance-sole bound (CoP, yaw moment, friction) was active."""
        return int(self._counts[0])

    @property
    def clamps_by_kind(self) -> list[int]:
        """Bound activations per kind: CoP box, yaw moment, friction."""
        return [int(x) for x in self._counts[1:4]]

    @property
    def saturated_joints(self) -> int:
        """Joints whose torque this tick was clipped to its limit."""
        return int(self._counts[4])

    @property
    def saturated_body_joints(self) -> int:
        """Joints other than the ankles clipped to their limit this tick (the QP fallback's test)."""
        return int(self._counts[5])

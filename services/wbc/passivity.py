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

import math

import numpy as np
import pinocchio as pin
from scipy.linalg import lapack

import robot_model as rm
from services.wbc.config import OutputGains, PassivityConfig
from services.wbc.dynamics import RobotDynamics
from services.wbc.gait import LEFT, RIGHT
from services.wbc.targets import TaskTargets

_N_ARM = 8
_N_SOFT = 5  # CoM x, CoM y, pelvis roll, pitch, yaw


def _rot_z(yaw: float, out: np.ndarray) -> np.ndarray:
    c, s = math.cos(yaw), math.sin(yaw)
    out[0, 0], out[0, 1], out[1, 0], out[1, 1] = c, -s, s, c
    return out


class _Layout:
    """Row layout, fixed selection rows and gains for one contact count."""

    def __init__(self, n_contacts: int, nv: int) -> None:
        self.nc = n_contacts
        self.c_end = 6 * n_contacts
        self.pelvis = self.c_end
        self.com = self.pelvis + 3
        self.swing = self.com + 3 if n_contacts == 1 else -1
        self.arms = nv - _N_ARM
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
        self.rhs = np.zeros((nv, 2 + _N_SOFT), order="F")
        if n_contacts == 1:  # unit columns: the response of vd_r to the soft outputs' accelerations
            self.rhs[self.com, 2] = 1.0
            self.rhs[self.com + 1, 3] = 1.0
            self.rhs[self.pelvis, 4] = 1.0
            self.rhs[self.pelvis + 1, 5] = 1.0
            self.rhs[self.pelvis + 2, 6] = 1.0
        self.n_rhs = 2 + _N_SOFT if n_contacts == 1 else 2

    def set_gains(self, rows: slice, g: OutputGains) -> None:
        self.lam[rows] = g.lam
        self.kd[rows] = g.kd


class PassivityWBC:
    """The law above; ``solve()`` returns joint torques (Nm, preallocated), clipped to the limits."""

    def __init__(self, config: PassivityConfig, dynamics: RobotDynamics, gravity_mps2: float) -> None:
        if not dynamics.with_coriolis:
            raise ValueError("PassivityWBC needs RobotDynamics(coriolis=True)")
        self.config = config
        self.dyn = dynamics
        self.g = gravity_mps2
        nv = dynamics.nv
        self.nv = nv
        self.n_joints = nv - 6
        self.tau_max = np.asarray(rm.TORQUE_LIMITS_NM, dtype=float)
        self._neg_tau_max = -self.tau_max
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
        # per-tick work arrays
        self.ydot = np.zeros(nv)
        self.sres = np.zeros(nv)
        self.Q = np.zeros(nv)
        self.v_r = np.zeros(nv)
        self.vd_r = np.zeros(nv)
        self._work_A = np.zeros((nv, nv), order="F")
        self._dv = np.zeros(nv)
        self._R_des = np.eye(3)
        self._Rt = np.zeros((3, 3))
        self._wrench_w = np.array([1.0, 1.0, 1.0, c.moment_weight, c.moment_weight, c.moment_weight])
        self._w_inv12 = 1.0 / np.concatenate((self._wrench_w, self._wrench_w))
        self.torques = np.zeros(self.n_joints)
        self.wrenches = np.zeros((2, 6))  # per foot [left, right], sole frame; zero when not in contact
        self.failures = 0  # singular output matrix (the tick keeps the previous torques)
        self.contact_clamps = 0  # ticks on which a stance-sole bound was active (CoP, yaw moment, friction)
        self.clamps_by_kind = [0, 0, 0]  # ... per bound: CoP box, yaw moment, friction
        self._G = np.zeros((5, 6))  # wrench constraint rows, see _ankle
        self._b = np.zeros(5)
        #: cost of each soft output's acceleration change: CoM x, y cheap; pelvis roll, pitch, yaw dear
        self._soft_w_inv = 1.0 / np.array([1.0, 1.0, c.pelvis_soft_weight, c.pelvis_soft_weight, c.pelvis_soft_weight])
        self.cop_violations = 0  # double support: a sole's CoP outside the box (not corrected)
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
            dyn.prepare_feet(feet, LEFT if n == 1 else None)
            self._fill_rows(lay, feet, LEFT)
            Ainv = np.linalg.inv(lay.A)
            inertia = np.einsum("ij,ik,kj->j", Ainv, dyn.M, Ainv)  # diag(A^-T M A^-1)
            lay.W[:] = lay.kd * inertia
            lay.W[: lay.c_end] = 0.0

    def _fill_rows(self, lay: _Layout, stance_feet: tuple[int, ...], swing: int) -> None:
        dyn, A = self.dyn, lay.A
        for k, foot in enumerate(stance_feet):
            A[6 * k : 6 * k + 6] = dyn.J_foot_local[foot]
        A[lay.com : lay.com + 3] = dyn.J_com
        if lay.swing >= 0:
            A[lay.swing : lay.swing + 6] = dyn.J_foot_world[swing]

    # ------------------------------------------------------------------ per tick
    def solve(
        self, stance_feet: tuple[int, ...], swing: int, t: TaskTargets, q_joint: np.ndarray, dq_joint: np.ndarray
    ) -> np.ndarray:
        cfg, dyn = self.config, self.dyn
        lay = self.layouts[len(stance_feet)]
        self._fill_rows(lay, stance_feet, swing)
        A = lay.A
        E, YD, YDD, DRIFT = lay.E, lay.YD, lay.YDD, lay.DRIFT
        v = dyn.v
        np.matmul(A, v, out=self.ydot)
        ydot = self.ydot
        # ---- contact rows: yd_r = 0, ydd_r = -k Jc v - Jdot v ----
        c_end = lay.c_end
        for k, foot in enumerate(stance_feet):
            DRIFT[6 * k : 6 * k + 6] = dyn.drift_foot_local[foot]
        np.multiply(ydot[:c_end], -cfg.contact_velocity_damping, out=YDD[:c_end])
        # ---- pelvis orientation: roll = pitch = 0, yaw = target; body-frame rows ----
        R = dyn.pelvis_rotation
        _rot_z(t.pelvis_yaw_rad, self._R_des)
        p = lay.pelvis
        np.matmul(R.T, pin.log3(R @ self._R_des.T), out=E[p : p + 3])  # world error -> body
        # ---- CoM ----
        cm = lay.com
        com, vcom = dyn.com, dyn.com_vel
        E[cm + 2] = com[2] - t.com_height_m
        DRIFT[cm : cm + 3] = dyn.com_drift
        if t.walking:
            # ankle actuation: no position target; the LIP acceleration plus the velocity feedback
            # (g/H) kv (v_des - v) along the heading, which the stance ankle torques then produce
            YD[cm] = vcom[0]
            YD[cm + 1] = vcom[1]
            YDD[cm] = t.com_lip_acc[0] + t.ankle_acc[0]
            YDD[cm + 1] = t.com_lip_acc[1] + t.ankle_acc[1]
            # ---- swing sole (world axes) ----
            sw = lay.swing
            ref = t.swing_ref
            np.subtract(dyn.foot_pos[swing], ref.pos, out=E[sw : sw + 3])
            YD[sw : sw + 3] = ref.vel
            YDD[sw : sw + 3] = ref.acc
            _rot_z(ref.yaw, self._R_des)
            E[sw + 3 : sw + 6] = pin.log3(dyn.foot_rot[swing] @ self._R_des.T)
            YD[sw + 5] = ref.yaw_rate
            YDD[sw + 5] = ref.yaw_acc
            DRIFT[sw : sw + 6] = dyn.drift_foot_world[swing]
        else:
            E[cm] = com[0] - t.com_xy_m[0]
            E[cm + 1] = com[1] - t.com_xy_m[1]
        # ---- arms ----
        a0 = lay.arms
        np.subtract(q_joint[a0 - 6 :], t.q_nominal[a0 - 6 :], out=E[a0:])
        # ---- reference rates and accelerations (Lambda = 0 on contact rows and the LIP rows) ----
        rhs = lay.rhs
        lam = lay.lam
        np.multiply(lam, E, out=rhs[:, 0])
        np.subtract(YD, rhs[:, 0], out=rhs[:, 0])  # yd_r
        np.subtract(ydot, YD, out=self.sres)
        self.sres *= lam
        np.subtract(YDD, self.sres, out=rhs[:, 1])
        rhs[:, 1] -= DRIFT  # ydd_r - Adot v
        self._work_A[:] = A
        lu_rhs = rhs[:, : lay.n_rhs].copy(order="F")
        _, _, X, info = lapack.dgesv(self._work_A, lu_rhs, overwrite_a=1, overwrite_b=1)
        if info != 0:
            self.failures += 1
            return self.torques
        v_r, vd_r = X[:, 0], X[:, 1]
        self.v_r[:] = v_r
        self.vd_r[:] = vd_r
        # ---- Q = M vd_r + C v_r + g - K_D s,  with g = h - C v and K_D s = A' (W * (A v - yd_r)) ----
        np.subtract(ydot, rhs[:, 0], out=self.sres)  # A s
        self.sres *= lay.W
        Q = self.Q
        np.matmul(dyn.M, vd_r, out=Q)
        np.subtract(v_r, v, out=self._dv)
        Q += dyn.C @ self._dv
        Q += dyn.h
        Q -= A.T @ self.sres
        # ---- eliminate the contact ----
        tau = self.torques
        self.wrenches[:] = 0.0
        if lay.nc == 1:
            st = stance_feet[0]
            Jb_t = A[0:6, 0:6].T
            _, _, lam_c, info = lapack.dgesv(Jb_t, Q[0:6])
            if info != 0:
                self.failures += 1
                return tau
            np.subtract(Q[6:], A[0:6, 6:].T @ lam_c, out=tau)
            self._ankle(t, A, X[:, 2:], Jb_t, lam_c, tau)
            self.wrenches[st] = lam_c
        else:
            G = np.hstack((A[0:6, 0:6].T, A[6:12, 0:6].T))  # base rows of [J_L' J_R']
            GW = G * self._w_inv12
            _, _, y, info = lapack.dgesv(GW @ G.T, Q[0:6])
            if info != 0:
                self.failures += 1
                return tau
            lam_c = GW.T @ y
            np.subtract(Q[6:], A[0:12, 6:].T @ lam_c, out=tau)
            for k, foot in enumerate(stance_feet):
                w = lam_c[6 * k : 6 * k + 6]
                self.wrenches[foot] = w
                if abs(w[3]) > cfg.cop_half_width_stand_m * w[2] or abs(w[4]) > cfg.cop_half_length_stand_m * w[2]:
                    self.cop_violations += 1
        np.minimum(tau, self.tau_max, out=tau)
        np.maximum(tau, self._neg_tau_max, out=tau)
        return tau

    def _ankle(
        self, t: TaskTargets, A: np.ndarray, N: np.ndarray, Jb_t: np.ndarray, lam_c: np.ndarray, tau: np.ndarray
    ) -> None:
        """Contact limits of the stance sole (module docstring). The CoM already took the LIP
        acceleration with the ankle's velocity feedback; the wrench that needs is checked against the
        CoP box, the yaw-moment limit and the friction box, and each violated bound becomes a linear
        constraint G lam = 0 with the bound's value. They are met by changing the soft outputs'
        accelerations alpha (CoM x, y; pelvis roll, pitch, yaw) at the least weighted cost alpha' W
        alpha: the CoM gives way first, the pelvis only when the CoM alone cannot."""
        fz = float(lam_c[2])
        if fz <= 0.0:
            return  # unloaded stance sole (early in a step): no bound to hold it to
        G = self._G
        n = self._violations(lam_c, fz, G, 0)
        if n == 0:
            return
        S = self.dyn.M @ N  # response of Q to the soft accelerations (26 x 5)
        _, _, dlam, info = lapack.dgesv(Jb_t, S[0:6])
        if info != 0:
            self.failures += 1
            return
        alpha = self._solve_soft(G[:n], dlam, lam_c)
        if alpha is None:
            return
        # one more pass: a bound the first correction broke joins the set
        new = lam_c + dlam @ alpha
        n2 = self._violations(new, max(float(new[2]), 1e-6), G, n)
        if n2 > n:
            alpha = self._solve_soft(G[:n2], dlam, lam_c)
            if alpha is None:
                return
        self.contact_clamps += 1
        lam_c += dlam @ alpha
        tau += (S[6:] - A[0:6, 6:].T @ dlam) @ alpha
        self.Q += S @ alpha  # the generalised force and acceleration actually commanded
        self.vd_r += N @ alpha

    def _violations(self, w: np.ndarray, fz: float, G: np.ndarray, n: int) -> int:
        """Append a row to G (from row n) for each bound ``w`` breaks (rows already there are kept);
        a row reads component - bound * f_z = 0. Returns the row count."""
        cfg = self.config
        bounds = (
            (3, cfg.cop_half_width_m, 0),  # m_x = cop_y f_z
            (4, cfg.cop_half_length_m, 0),  # m_y = -cop_x f_z
            (5, cfg.yaw_moment_ratio, 1),
            (0, cfg.friction_coefficient, 2),
            (1, cfg.friction_coefficient, 2),
        )
        have = {int(np.flatnonzero(G[i, [0, 1, 3, 4, 5]])[0]) for i in range(n)} if n else set()
        for comp, ratio, kind in bounds:
            value = float(w[comp])
            key = (0, 1, 3, 4, 5).index(comp)
            if key in have or abs(value) <= ratio * fz:
                continue
            G[n] = 0.0
            G[n, comp] = 1.0
            G[n, 2] = -math.copysign(ratio, value)
            self.clamps_by_kind[kind] += 1
            n += 1
        return n

    def _solve_soft(self, G: np.ndarray, dlam: np.ndarray, lam_c: np.ndarray) -> np.ndarray | None:
        """alpha = argmin alpha' W alpha s.t. G (lam_c + dlam alpha) = 0."""
        L = G @ dlam  # (n x 5)
        LW = L * self._soft_w_inv
        _, _, y, info = lapack.dgesv(LW @ L.T, -(G @ lam_c))
        if info != 0:
            self.failures += 1
            return None
        return LW.T @ y

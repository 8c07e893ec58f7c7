"""TSID-style whole-body QP (docs/WALKING.md sec. 3).

One of the two whole-body laws (``walking.controller = "qp"``; the default is the passivity law,
passivity.py, docs/PASSIVITY.md). It enforces torque limits, friction, the CoP box and the yaw-moment
limit as QP constraints where the passivity law meets them in closed form; it costs ~2.5x the CPU
per tick (robot_model/STATUS.md, ``./stack bench-wbc``). ``QpLaw`` turns the shared targets into the
task accelerations below with PD gains (QpConfig).

Decision variables x = [qdd (nv), w_1 (6), ..., w_nc (6)], w = sole wrench [f; m] in the sole frame.
Joint torques are eliminated: tau = M_j qdd + h_j - sum J_c,j^T w.
  equalities:   M_b qdd + h_b = sum J_c,b^T w            (floating-base rows of the dynamics)
                J_c qdd + Jdot_c v = -k J_c v            (stance soles do not accelerate; k = 20)
  inequalities: -tau_max <= tau <= tau_max; |f_x|,|f_y| <= mu f_z; CoP box |m_x| <= dy f_z, |m_y| <= dx f_z;
                |m_z| <= 0.02 f_z; f_z >= 10 N
  cost:         sum_i w_i ||A_i qdd - (a_i* - drift_i)||^2 + small regularisation of tau, w, qdd
One dense PIQP solver per contact count (1 = single support, 2 = double support); the matrices are
assembled into preallocated arrays by slicing and passed to ``update()`` each tick.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pinocchio as pin
import piqp

import robot_model as rm
from services.wbc.config import QpConfig
from services.wbc.dynamics import RobotDynamics
from services.wbc.targets import TaskTargets

_INF = np.inf  # PIQP takes +/-inf as "no bound" (a large finite value stalls the solver)


@dataclass
class TaskReferences:
    """Desired task-space accelerations for this tick (PD + feedforward already applied)."""

    pelvis_angacc_body: np.ndarray  # (3,) rad/s^2, pelvis frame
    com_acc: np.ndarray  # (3,) m/s^2, world
    com_weights: np.ndarray  # (3,) per-axis weight of the CoM task
    swing_acc: np.ndarray  # (6,) [linear; angular] world axes, used in single support only
    posture_qdd: np.ndarray  # (n_joints,) rad/s^2


class _ContactProblem:
    """Preallocated QP data for a fixed number of stance contacts."""

    def __init__(self, nv: int, n_joints: int, n_contacts: int, cfg: QpConfig) -> None:
        self.nc = n_contacts
        self.nv = nv
        self.nx = nv + 6 * n_contacts
        self.n_swing_rows = 6 if n_contacts == 1 else 0
        n_task = 3 + 3 + self.n_swing_rows + n_joints + n_joints
        self.A_task = np.zeros((n_task, self.nx))
        self.b_task = np.zeros(n_task)
        self.sqrt_w = np.zeros(n_task)
        # fixed parts: pelvis angular acceleration == qdd[3:6]; posture == qdd[6:]
        self.A_task[0:3, 3:6] = np.eye(3)
        self.row_com = 3
        self.row_swing = 6
        self.row_posture = 6 + self.n_swing_rows
        self.row_tau = self.row_posture + n_joints
        self.A_task[self.row_posture : self.row_tau, 6:nv] = np.eye(n_joints)
        self.sqrt_w[0:3] = np.sqrt(cfg.pelvis_orientation.weight)
        self.sqrt_w[self.row_swing : self.row_swing + 3] = np.sqrt(cfg.swing_position.weight)
        self.sqrt_w[self.row_swing + 3 : self.row_posture] = np.sqrt(cfg.swing_orientation.weight)
        self.sqrt_w[self.row_posture : self.row_tau] = np.sqrt(cfg.posture.weight)
        self.sqrt_w[self.row_tau :] = np.sqrt(cfg.torque_regularization)
        self.Aw = np.zeros_like(self.A_task)
        self.bw = np.zeros(n_task)
        self.P = np.zeros((self.nx, self.nx))  # C order; symmetric, so P.T is the F-order view PIQP wants
        self.c = np.zeros(self.nx)
        self.reg = np.full(self.nx, cfg.qdd_regularization)
        self.reg[nv:] = cfg.force_regularization
        # double support: w ||f_L,t - f_R,t||^2 over f_x, f_y, m_z (sole frames; the feet are near
        # parallel when standing), added to P as fixed entries
        rows: list[int] = []
        cols: list[int] = []
        vals: list[float] = []
        if n_contacts == 2:
            w = cfg.internal_force_weight
            for i in (0, 1, 5):
                a, b = nv + i, nv + 6 + i
                rows += [a, b, a, b]
                cols += [a, b, b, a]
                vals += [w, w, -w, -w]
        self.internal_rows = np.array(rows, dtype=int)
        self.internal_cols = np.array(cols, dtype=int)
        self.internal_vals = np.array(vals)
        # equalities: 6 base rows + 6 per contact
        self.n_eq = 6 + 6 * n_contacts
        self.A_eq = np.zeros((self.n_eq, self.nx), order="F")
        self.b_eq = np.zeros(self.n_eq)
        # inequalities: torque rows, then 10 rows per contact
        self.n_ineq = n_joints + 10 * n_contacts
        self.G = np.zeros((self.n_ineq, self.nx), order="F")
        self.h_l = np.full(self.n_ineq, -_INF)
        self.h_u = np.zeros(self.n_ineq)
        self.x_l = np.full(self.nx, -_INF)
        self.x_u = np.full(self.nx, _INF)
        for k in range(n_contacts):
            self.x_l[nv + 6 * k + 2] = cfg.min_normal_force_n
        self.G_tau = self.G[0:n_joints]
        self.x = np.zeros(self.nx)
        self.solver = piqp.DenseSolver()
        self.solver.settings.eps_abs = cfg.eps_abs
        self.solver.settings.eps_rel = 1e-9
        self.solver.settings.max_iter = cfg.max_iter
        self.solver.settings.preconditioner_iter = cfg.preconditioner_iter
        self._is_setup = False

    def set_contact_rows(self, mu: float, cop_x: float, cop_y: float, yaw_ratio: float, n_joints: int) -> None:
        """Friction pyramid, CoP box and yaw-moment rows (constant for a flat sole)."""
        for k in range(self.nc):
            r = n_joints + 10 * k
            c = self.nv + 6 * k
            fx, fy, fz, mx, my, mz = (c + i for i in range(6))
            rows = (
                ((fx, 1.0), (fz, -mu)),
                ((fx, -1.0), (fz, -mu)),
                ((fy, 1.0), (fz, -mu)),
                ((fy, -1.0), (fz, -mu)),
                ((mx, 1.0), (fz, -cop_y)),  # CoP y = m_x / f_z
                ((mx, -1.0), (fz, -cop_y)),
                ((my, 1.0), (fz, -cop_x)),  # CoP x = -m_y / f_z
                ((my, -1.0), (fz, -cop_x)),
                ((mz, 1.0), (fz, -yaw_ratio)),
                ((mz, -1.0), (fz, -yaw_ratio)),
            )
            for i, entries in enumerate(rows):
                self.G[r + i, :] = 0.0
                for col, val in entries:
                    self.G[r + i, col] = val
                self.h_l[r + i] = -_INF
                self.h_u[r + i] = 0.0

    def solve(self) -> bool:
        if not self._is_setup:
            self.solver.setup(self.P.T, self.c, self.A_eq, self.b_eq, self.G, self.h_l, self.h_u, self.x_l, self.x_u)
            self._is_setup = True
        else:
            self.solver.update(P=self.P.T, c=self.c, A=self.A_eq, b=self.b_eq, G=self.G, h_l=self.h_l, h_u=self.h_u)
        status = self.solver.solve()
        info = self.solver.result.info
        ok = status == piqp.PIQP_SOLVED or (status == piqp.PIQP_MAX_ITER_REACHED and info.primal_res < 1e-3)
        if ok:
            self.x[:] = self.solver.result.x
        return ok


class WholeBodyQP:
    def __init__(self, config: QpConfig, dynamics: RobotDynamics) -> None:
        self.config = config
        self.dyn = dynamics
        nv = dynamics.nv
        self.nv = nv
        self.n_joints = nv - 6
        self.tau_max = np.asarray(rm.TORQUE_LIMITS_NM, dtype=float)
        self._neg_tau_max = -self.tau_max
        self.problems = {
            1: _ContactProblem(nv, self.n_joints, 1, config),
            2: _ContactProblem(nv, self.n_joints, 2, config),
        }
        self.problems[1].set_contact_rows(
            config.friction_coefficient,
            config.cop_half_length_m,
            config.cop_half_width_m,
            config.yaw_moment_ratio,
            self.n_joints,
        )
        self.problems[2].set_contact_rows(
            config.friction_coefficient,
            config.cop_half_length_stand_m,
            config.cop_half_width_stand_m,
            config.yaw_moment_ratio,
            self.n_joints,
        )
        self.torques = np.zeros(self.n_joints)
        self.qdd = np.zeros(nv)
        self.wrenches = np.zeros((2, 6))  # per foot [left, right], sole frame; zero when not in contact
        self.failures = 0
        self.last_iterations = 0
        self._tmp_v = np.zeros(6)

    def solve(self, stance_feet: tuple[int, ...], swing_foot: int, refs: TaskReferences) -> np.ndarray:
        """Torques (Nm, preallocated) for the given stance feet; ``swing_foot`` is used in single support."""
        cfg, dyn = self.config, self.dyn
        nv, nj = self.nv, self.n_joints
        prob = self.problems[len(stance_feet)]
        A, b, sw = prob.A_task, prob.b_task, prob.sqrt_w
        # ---- tasks (drift moved to the right-hand side: A qdd = a* - Jdot v) ----
        b[0:3] = refs.pelvis_angacc_body  # the root joint's angular drift in its own frame is zero
        A[3:6, :nv] = dyn.J_com
        np.subtract(refs.com_acc, dyn.com_drift, out=b[3:6])
        sw[3:6] = np.sqrt(refs.com_weights)
        if prob.n_swing_rows:
            A[6:12, :nv] = dyn.J_foot_world[swing_foot]
            np.subtract(refs.swing_acc, dyn.drift_foot_world[swing_foot], out=b[6:12])
        b[prob.row_posture : prob.row_tau] = refs.posture_qdd
        # torque rows: tau = M_j qdd + h_j - J_c,j^T w ; reused for the torque-regularisation task
        G_tau = prob.G_tau
        G_tau[:, :nv] = dyn.M[6:, :]
        for k, foot in enumerate(stance_feet):
            cols = slice(nv + 6 * k, nv + 6 * k + 6)
            G_tau[:, cols] = -dyn.J_foot_local[foot][:, 6:].T
        A[prob.row_tau :, :] = G_tau
        np.negative(dyn.h[6:], out=b[prob.row_tau :])
        np.subtract(self._neg_tau_max, dyn.h[6:], out=prob.h_l[:nj])
        np.subtract(self.tau_max, dyn.h[6:], out=prob.h_u[:nj])
        # ---- cost P = A' W A + reg, c = -A' W b ----
        np.multiply(A, sw[:, None], out=prob.Aw)
        np.multiply(b, sw, out=prob.bw)
        np.matmul(prob.Aw.T, prob.Aw, out=prob.P)
        prob.P.flat[:: prob.nx + 1] += prob.reg
        if len(prob.internal_vals):
            prob.P[prob.internal_rows, prob.internal_cols] += prob.internal_vals
        np.matmul(prob.bw, prob.Aw, out=prob.c)
        np.negative(prob.c, out=prob.c)
        # ---- equalities ----
        A_eq = prob.A_eq
        A_eq[0:6, :nv] = dyn.M[0:6, :]
        np.negative(dyn.h[0:6], out=prob.b_eq[0:6])
        for k, foot in enumerate(stance_feet):
            cols = slice(nv + 6 * k, nv + 6 * k + 6)
            J = dyn.J_foot_local[foot]
            A_eq[0:6, cols] = -J[:, 0:6].T
            r = 6 + 6 * k
            A_eq[r : r + 6, :nv] = J
            np.matmul(J, dyn.v, out=self._tmp_v)
            self._tmp_v *= -cfg.contact_velocity_damping
            np.subtract(self._tmp_v, dyn.drift_foot_local[foot], out=prob.b_eq[r : r + 6])
        ok = prob.solve()
        if not ok:
            self.failures += 1  # keep the previous torques: better than an unsolved guess
            return self.torques
        self.last_iterations = int(prob.solver.result.info.iter)
        x = prob.x
        self.qdd[:] = x[:nv]
        np.matmul(G_tau, x, out=self.torques)
        self.torques += dyn.h[6:]
        np.minimum(self.torques, self.tau_max, out=self.torques)
        np.maximum(self.torques, self._neg_tau_max, out=self.torques)
        self.wrenches[:] = 0.0
        for k, foot in enumerate(stance_feet):
            self.wrenches[foot] = x[nv + 6 * k : nv + 6 * k + 6]
        return self.torques


def _rot_z(yaw: float, out: np.ndarray) -> np.ndarray:
    c, s = math.cos(yaw), math.sin(yaw)
    out[:] = ((c, -s, 0.0), (s, c, 0.0), (0.0, 0.0, 1.0))
    return out


class QpLaw:
    """The QP as a whole-body law: ``TaskTargets`` -> PD task accelerations (QpConfig gains) -> QP torques."""

    def __init__(self, config: QpConfig, dynamics: RobotDynamics) -> None:
        self.config = config
        self.dyn = dynamics
        self.qp = WholeBodyQP(config, dynamics)
        nj = dynamics.nv - 6
        self.refs = TaskReferences(
            pelvis_angacc_body=np.zeros(3),
            com_acc=np.zeros(3),
            com_weights=np.zeros(3),
            swing_acc=np.zeros(6),
            posture_qdd=np.zeros(nj),
        )
        self._R_des = np.eye(3)
        self._tmp3 = np.zeros(3)

    @property
    def failures(self) -> int:
        return self.qp.failures

    @property
    def wrenches(self) -> np.ndarray:
        return self.qp.wrenches

    @property
    def saturated_joints(self) -> int:
        """Joints at their torque limit this tick."""
        return int(np.count_nonzero(np.abs(self.qp.torques) >= self.qp.tau_max - 1e-6))

    def solve(
        self, stance_feet: tuple[int, ...], swing: int, t: TaskTargets, q_joint: np.ndarray, dq_joint: np.ndarray
    ) -> np.ndarray:
        cfg, dyn, refs = self.config, self.dyn, self.refs
        dyn.prepare_feet(stance_feet, swing if t.walking else None)
        gz = cfg.com_height
        refs.com_acc[2] = gz.kp * (t.com_height_m - dyn.com[2]) - gz.kd * dyn.com_vel[2]
        refs.com_weights[2] = gz.weight
        if t.walking:
            ref = t.swing_ref
            gp, go = cfg.swing_position, cfg.swing_orientation
            acc = refs.swing_acc
            vel_w = dyn.foot_vel_world[swing]
            acc[0:3] = ref.acc + gp.kp * (ref.pos - dyn.foot_pos[swing]) + gp.kd * (ref.vel - vel_w[0:3])
            _rot_z(ref.yaw, self._R_des)
            err = pin.log3(self._R_des @ dyn.foot_rot[swing].T)
            self._tmp3[:] = (0.0, 0.0, ref.yaw_rate)
            acc[3:6] = go.kp * err + go.kd * (self._tmp3 - vel_w[3:6])
            acc[5] += ref.yaw_acc
            refs.com_acc[0] = t.com_lip_acc[0]  # LIP feedforward only
            refs.com_acc[1] = t.com_lip_acc[1]
            refs.com_weights[0] = refs.com_weights[1] = cfg.com_horizontal_weight
        else:
            gs = cfg.com_stand
            for i in range(2):
                refs.com_acc[i] = gs.kp * (t.com_xy_m[i] - dyn.com[i]) - gs.kd * dyn.com_vel[i]
            refs.com_weights[0] = refs.com_weights[1] = gs.weight
            refs.swing_acc[:] = 0.0
        # pelvis orientation PD (roll = pitch = 0), output in the pelvis frame
        g = cfg.pelvis_orientation
        R = dyn.pelvis_rotation
        _rot_z(t.pelvis_yaw_rad, self._R_des)
        err_world = pin.log3(self._R_des @ R.T)
        omega_world = R @ dyn.pelvis_angvel_body
        refs.pelvis_angacc_body[:] = R.T @ (g.kp * err_world - g.kd * omega_world)
        # posture PD about the nominal joint angles
        gpost = cfg.posture
        p = refs.posture_qdd
        np.subtract(t.q_nominal, q_joint, out=p)
        p *= gpost.kp
        p -= gpost.kd * dq_joint
        return self.qp.solve(stance_feet, swing, refs)

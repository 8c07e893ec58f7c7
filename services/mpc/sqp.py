"""Heading-LIP MPC with discrete control barriers, solved by SQP with PIQP.

Problem (paper eq. (8)), horizon N touchdowns after the initial one:

    min   sum_k  w_t |P_k - W_k|^2 + w_v (v_k - v_ref,k)^2 + w_th dtheta_k^2   paper eq. (6)
          + w_f (p_k - p_{k-1})^2 + w_g |P_N - g|^2                             paper eq. (7)
          + rho_l s + rho_q s^2
    s.t.  LIP dynamics (eqs. (3)-(4), eliminated: states are functions of the inputs)
          p_k in [foot_x_min, foot_x_max] and -p_k in [-c_max, c_max]           paper eq. (5)
          |dtheta_k| <= dtheta_max                                              paper eq. (5)
          v_min <= v_k <= v_max                                                 paper eq. (5)
          -c_max <= c_end,k <= c_max   (CoM offset from the foot at step end)  paper eq. (5)
          h_j(x_{k+1}) - (1 - gamma) h_j(x_k) + s >= 0   for every pedestrian j in range, every k
          s >= 0

with h_j = |P - q_j(t)| - r_k, r_k = r_robot + r_ped + margin + min(e_v tau_k,
e_max) (tau_k: prediction time of touchdown k; the extra term covers the
error of the constant-velocity prediction), and q_j predicted at constant
velocity (the paper uses only the closest pedestrian; every pedestrian in
range is its future work (ii)).

The barrier is enforced on supporting halfspaces of the disks around the
predicted pedestrians (``_choose_normals``): hl_k = n_k.(P_k - q_k) - r_k
<= h_k for any unit n_k, so the linear chain hl_{k+1} >= (1-gamma) hl_k with
hl_0 = h_0 implies h_k >= (1-gamma)^k h_0 >= 0: a plan without slack keeps
every predicted pedestrian outside, exactly, not only to first order (the
idea of the linear discrete CBFs of Peng et al., arXiv 2411.03619).

Decision vector z = [p_0..p_{N-1}, dtheta_0..dtheta_{N-1}, s] (one slack: the worst barrier
shortfall; with 2N + 1 variables the dense QP is ~30% faster than with one slack per step).
The sagittal part (v, c_end) is linear in p, so velocity and CoM-offset rows
are constant matrices. Only positions (cos/sin of the heading) and the
barrier (a distance) are nonlinear: each SQP iteration linearises them around
the current iterate (Gauss-Newton for the tracking cost), bounds the heading
change by a trust region, and backtracks along the QP step (1, 1/2, 1/4) until
the nonlinear merit (cost + exact l1 penalty on barrier / box violation)
decreases; if it never does, the trust region is halved. QP solves per call
are capped (``sqp.max_iterations``) for real time.

Slack keeps every QP solvable with respect to the barrier. The state boxes
are hard; they can only be unreachable when the initial velocity is already
outside them (the periodic gait at any in-box speed satisfies them), and then
they are widened to the reachable set of the hardest deceleration (or
acceleration) and the plan is flagged. A barrier slack above tolerance, a
box violation or a solver failure is reported in the flags, never hidden.

PIQP (an interior-point method) has no primal/dual warm start in its Python
API (0.6.4); what is warm started is the SQP linearisation point (the
previous plan shifted by one step) and the solver object itself (``update``
on preallocated, fixed-shape matrices: no allocation, no re-setup).
The number of barrier rows changes with the crowd, so there is one
preallocated solver per pedestrian-count bucket.
"""

from __future__ import annotations

import dataclasses
import math
import time

import numpy as np
import piqp

from services.mpc.config import MpcConfig
from services.mpc.lip import LipModel
from shared.limits import LocomotionLimits, turn_ratio

_ROW_BUCKETS = (0, 4, 8, 12, 16, 24, 32, 48, 64, 96, 128)  # barrier rows per preallocated QP
_P_REGULARISATION = 1.0e-8
_BARRIER_ACTIVE_M = 1.0e-2  # a barrier residual below this counts as binding
_LINE_SEARCH = (1.0, 0.5, 0.25)
_SIDE_TIE_M = 0.05  # |lateral offset| at closest approach below which the passing side is a tie


@dataclasses.dataclass
class MpcProblem:
    """One MPC call, all in the world frame at the initial touchdown time."""

    state0: np.ndarray  # (4,) x, y, theta, v at the initial touchdown
    waypoints: np.ndarray  # (N, 2) reference CoM positions at touchdowns 1..N
    v_ref: np.ndarray  # (N,) reference touchdown velocities 1..N
    terminal_target: np.ndarray  # (2,) goal point of paper eq. (7)
    ped_pos: np.ndarray  # (M, 2) pedestrian positions at the initial touchdown
    ped_vel: np.ndarray  # (M, 2) their velocities (constant-velocity prediction)
    stop: bool = False  # stop mode: velocity weight switched to weights.stop_velocity
    prediction_age_s: float = 0.0  # crowd measurement -> initial touchdown (prediction time at k = 0)
    step_index: int | None = None  # touchdown index, for shifting the warm start


@dataclasses.dataclass
class MpcSolution:
    foot_x_m: np.ndarray  # (N,) p_k
    dtheta_rad: np.ndarray  # (N,)
    states: np.ndarray  # (N+1, 4) nonlinear rollout of the returned inputs: x, y, theta, v
    com_end_m: np.ndarray  # (N,) CoM offset from the stance foot at the end of each step
    barrier_residual: np.ndarray  # (M_used, N) paper's h_{k+1} - (1-gamma) h_k, exact h, predicted crowd
    barrier_h: np.ndarray  # (M_used, N+1) exact h at each touchdown (predicted crowd)
    barrier_chain_residual: np.ndarray  # (M_used, N) the enforced halfspace chain (see _halfspace_barrier)
    min_predicted_h_m: float  # min exact h over the horizon (inf without pedestrians)
    pedestrian_index: np.ndarray  # (M_used,) rows of the problem's crowd that were used
    max_barrier_slack_m: float  # how far the returned plan misses the enforced barrier chain
    box_violation: float  # worst violation of the shared-limits state box by the returned plan
    box_relaxed: bool  # initial state outside the box: bounds widened to the reachable set
    barrier_active: bool  # some barrier condition is binding (residual < 1 cm) or violated
    infeasible: bool  # slack used, box violated or solver failed: no plan meets every constraint
    start_inside_barrier: bool  # h < 0 already at the initial touchdown
    solver_failed: bool  # no QP solved: the returned inputs are the starting guess (flagged infeasible)
    pedestrians_considered: int
    pedestrians_dropped: int  # in range but beyond barrier.max_pedestrians (farthest dropped)
    sqp_iterations: int
    qp_status: str
    solve_time_s: float
    cost: float


class _QpBucket:
    """Preallocated dense QP with a fixed number of barrier rows."""

    def __init__(self, n_var: int, n_box_rows: int, n_cbf_rows: int, cfg: MpcConfig) -> None:
        self.n_cbf = n_cbf_rows
        rows = n_box_rows + n_cbf_rows
        self.P = np.zeros((n_var, n_var), order="F")
        self.c = np.zeros(n_var)
        self.G = np.zeros((rows, n_var), order="F")
        self.h_l = np.full(rows, -np.inf)
        self.h_u = np.full(rows, np.inf)
        self.x_l = np.zeros(n_var)
        self.x_u = np.full(n_var, np.inf)
        self.solver = piqp.DenseSolver()
        s = self.solver.settings
        s.verbose = False
        s.compute_timings = False
        s.check_duality_gap = False  # primal/dual residuals suffice here; saves ~25% of IPM iterations
        s.max_iter = cfg.sqp.qp_max_iter
        s.eps_abs = cfg.sqp.qp_eps_abs
        s.eps_rel = cfg.sqp.qp_eps_rel
        self.is_setup = False

    def solve(self) -> piqp.Status:
        if self.is_setup:
            self.solver.update(P=self.P, c=self.c, G=self.G, h_l=self.h_l, h_u=self.h_u, x_l=self.x_l, x_u=self.x_u)
        else:
            self.solver.setup(self.P, self.c, None, None, self.G, self.h_l, self.h_u, self.x_l, self.x_u)
            self.is_setup = True
        return self.solver.solve()


class _Rollout:
    """Nonlinear evaluation of one input sequence (reused as linearisation point)."""

    __slots__ = (
        "u", "sag", "v1", "c_end", "travel", "theta", "cs", "cos", "sin", "pos", "box_tmp",
        "h", "residual", "hl", "hl_residual", "cost", "base", "merit",
    )  # fmt: skip

    def __init__(self, horizon: int, n_ped_max: int) -> None:
        n = horizon
        self.u = np.zeros(2 * n)
        self.sag = np.zeros(3 * n)  # [v_1..v_N | c_end_0..c_end_{N-1} | travel_0..travel_{N-1}]
        self.v1, self.c_end, self.travel = self.sag[:n], self.sag[n : 2 * n], self.sag[2 * n :]
        self.theta = np.zeros(n)
        self.cs = np.zeros((n, 2))  # cos, sin of the step headings
        self.cos, self.sin = self.cs[:, 0], self.cs[:, 1]
        self.pos = np.zeros((n + 1, 2))
        self.box_tmp = np.zeros(2 * n)
        self.h = np.zeros((n_ped_max, n + 1))
        self.residual = np.zeros((n_ped_max, n))
        self.hl = np.zeros((n_ped_max, n + 1))
        self.hl_residual = np.zeros((n_ped_max, n))
        self.cost = 0.0
        self.base = 0.0  # cost + box penalty
        self.merit = 0.0  # base + barrier penalty


class LipSqpMpc:
    """SQP solver for the heading-LIP MPC with pedestrian barriers (configure once, solve often)."""

    def __init__(self, limits: LocomotionLimits, config: MpcConfig, horizon_steps: int | None = None) -> None:
        self.limits = limits
        self.config = config
        self.N = n = int(horizon_steps if horizon_steps is not None else limits.horizon_steps)
        self.model = m = LipModel(limits.lip_com_height_m, limits.step_time_s, config.gravity_mps2)
        self.n_var = 2 * n + 1
        self.i_p = slice(0, n)
        self.i_th = slice(n, 2 * n)
        self.i_s = slice(2 * n, 2 * n + 1)
        self.r_safe = limits.robot_radius_m + limits.pedestrian_radius_m + config.barrier.margin_m
        self.one_minus_gamma = 1.0 - config.barrier.gamma
        self.max_peds = config.barrier.max_pedestrians
        max_rows = self.max_peds * n
        self._bucket_sizes = tuple(b for b in _ROW_BUCKETS if b < max_rows) + (max_rows,)

        # ---- constant linear maps of the sagittal LIP (paper eq. (3)) -------
        a, b, e = m.cosh_wt, m.omega * m.sinh_wt, m.sinh_wt / m.omega
        self._a, self._b, self._e = a, b, e
        self.a_pow = a ** np.arange(n + 1)  # v_k = a^k v0 + Bv p
        bv = np.zeros((n + 1, n))
        for k in range(1, n + 1):
            for i in range(k):
                bv[k, i] = -b * a ** (k - 1 - i)
        self.Bv1 = np.ascontiguousarray(bv[1:])  # touchdowns 1..N
        self.Bd = (1.0 - a) * np.eye(n) + e * bv[:n]  # travel d_k = e a^k v0 + Bd p
        self.Bc = -a * np.eye(n) + e * bv[:n]  # c_end,k = e a^k v0 + Bc p
        self.e_a_pow = e * self.a_pow[:n]
        self._S = np.vstack([self.Bv1, self.Bc, self.Bd])  # sag = S p + v0 s_free
        self._s_free = np.concatenate([self.a_pow[1:], self.e_a_pow, self.e_a_pow])
        self.L = np.tril(np.ones((n, n)))  # theta_{k+1} = theta0 + L dtheta
        self.foot_lo = max(limits.foot_x_min_m, -limits.com_x_rel_max_m)
        self.foot_hi = min(limits.foot_x_max_m, limits.com_x_rel_max_m)
        self.dth_max = limits.dtheta_max_rad
        # heading box per step: dtheta_max, or the WBC's turn envelope at the step's speed
        # (refreshed at each linearisation point, _heading_caps)
        self._turn_envelope = config.service.model_turn_envelope
        self._dth_cap = np.full(n, self.dth_max)
        self._v_pair = np.zeros((2, n))
        w = config.weights
        d = np.zeros((max(n - 1, 0), n))  # foot-rate differences p_k - p_{k-1}, k >= 1
        for k in range(1, n):
            d[k - 1, k], d[k - 1, k - 1] = 1.0, -1.0
        self._foot_rate_hess = 2.0 * w.foot_rate * d.T @ d
        # touchdown-velocity changes dv_k = v_{k+1} - v_k, k = 0..N-1 (v_0 = initial): dv = Mv p + mv v0.
        # Their cost keeps speed changes gradual: the walking controller's per-step speed loop
        # compares each step's command with the speed the previous command produced, so abrupt
        # changes wind it up and the robot overshoots (0.94 commanded -> 1.13 m/s walked).
        self._mv = self.Bv1 - np.vstack([np.zeros((1, n)), self.Bv1[:-1]])
        self._mv_free = self.a_pow[1:] - self.a_pow[:-1]
        self._dv = np.zeros(n)
        bv1tbv1 = self.Bv1.T @ self.Bv1

        def hess_const(w_vel: float) -> np.ndarray:  # input-only cost terms + regularisation
            h = _P_REGULARISATION * np.eye(2 * n)
            h[:n, :n] += 2.0 * w_vel * bv1tbv1 + self._foot_rate_hess + 2.0 * w.velocity_rate * self._mv.T @ self._mv
            h[n:, n:] += 2.0 * w.heading_change * np.eye(n)
            return h

        self._hess_const = hess_const(w.sagittal_velocity)
        self._hess_const_stop = hess_const(w.stop_velocity)
        # block forms for the position Jacobian [X; Y] (see _jacobians)
        self._L2 = np.kron(np.eye(2), self.L)
        self._Bd2 = np.vstack([self.Bd, self.Bd])
        self._Lstack = np.vstack([self.L, self.L])
        # chain operator: row k of (chain @ A) = A_{k+1} - (1 - gamma) A_k over k = 0..N-1, A_0 = 0
        self._chain = np.eye(n) - self.one_minus_gamma * np.eye(n, k=-1)

        # ---- state-box bounds (rows of G) for the current call ---------------
        self._box_lo, self._box_hi = np.zeros(2 * n), np.zeros(2 * n)  # over [v_1..v_N | c_end]
        self._v_lo, self._v_hi = self._box_lo[:n], self._box_hi[:n]
        self._c_lo, self._c_hi = self._box_lo[n:], self._box_hi[n:]
        self._box_mid, self._box_half = np.zeros(2 * n), np.zeros(2 * n)
        self._lim_mid = np.r_[np.full(n, 0.5 * (limits.v_sag_max_mps + limits.v_sag_min_mps)), np.zeros(n)]
        self._lim_half = np.r_[
            np.full(n, 0.5 * (limits.v_sag_max_mps - limits.v_sag_min_mps)), np.full(n, limits.com_x_rel_max_m)
        ]

        # in-box initial speeds never need widening iff both extreme speeds need none (monotone in v0)
        self._box_is_nominal = False
        self._nominal_box_ok = False
        self._nominal_box_ok = not (
            self._set_state_bounds(limits.v_sag_max_mps) or self._set_state_bounds(limits.v_sag_min_mps)
        )

        # ---- preallocated QPs: 2N two-sided box rows + N rows per barrier pedestrian
        self.n_box_rows = 2 * n
        self._buckets = {k: _QpBucket(self.n_var, self.n_box_rows, k, config) for k in self._bucket_sizes}
        for bucket in self._buckets.values():
            self._init_bucket(bucket)

        # ---- work arrays -----------------------------------------------------
        self._cur = _Rollout(n, self.max_peds)
        self._cand = _Rollout(n, self.max_peds)
        self._J = np.zeros((2 * n, 2 * n))  # rows: X_1..X_N, Y_1..Y_N
        self._cs2 = np.zeros(2 * n)
        self._tr2 = np.zeros(2 * n)
        self._res2 = np.zeros(2 * n)
        self._targets2 = np.zeros(2 * n)
        self._ped_pred = np.zeros((self.max_peds, n + 1, 2))
        self._normals = np.zeros((self.max_peds, n, 2))
        self._hl_offset = np.zeros((self.max_peds, n))  # n_k.q_k + r_k of the halfspaces
        self._h0 = np.zeros(self.max_peds)
        self._r_k = np.full(n + 1, self.r_safe)  # barrier radius at touchdowns 0..N
        self._penalty = config.barrier.slack_linear_penalty
        self._merit_dead_zone = 0.5 * config.barrier.slack_tolerance_m
        self._ped_idx = np.zeros(0, dtype=int)
        self._k_times = np.arange(n + 1) * limits.step_time_s
        self._u_prev = np.zeros(2 * n)
        self._has_prev = False
        self._warm_shifted = False
        self._prev_step_index: int | None = None
        self._targets = np.zeros((n, 2))
        self._w_pos = np.full(n, w.track_waypoint)
        self._w_pos[-1] += w.terminal_goal
        self._w2 = np.concatenate([self._w_pos, self._w_pos])

    # ------------------------------------------------------------------ setup
    def _init_bucket(self, bk: _QpBucket) -> None:
        n, cfg = self.N, self.config
        G = bk.G
        G[0:n, self.i_p] = self.Bv1  # v_min <= v_k <= v_max, k = 1..N
        G[n : 2 * n, self.i_p] = self.Bc  # -c_max <= c_end,k <= c_max, k = 0..N-1
        bk.h_l[self.n_box_rows :] = -1.0  # barrier rows are written per iteration (0 >= -1 until then)
        bk.P[self.i_s, self.i_s] = 2.0 * cfg.barrier.slack_quadratic_penalty
        bk.c[self.i_s] = cfg.barrier.slack_linear_penalty
        bk.x_l[self.i_p], bk.x_u[self.i_p] = self.foot_lo, self.foot_hi
        bk.x_l[self.i_th], bk.x_u[self.i_th] = -self.dth_max, self.dth_max
        bk.x_l[self.i_s], bk.x_u[self.i_s] = 0.0, np.inf
        # a well-posed placeholder for the blocks rewritten every call; set up once now
        bk.P[: 2 * n, : 2 * n] = np.eye(2 * n)
        bk.h_l[: 2 * n], bk.h_u[: 2 * n] = -10.0, 10.0
        bk.solve()

    def reset(self, solvers: bool = False) -> None:
        """Forget the warm start (a new goal); ``solvers`` also re-creates the QP solvers.

        PIQP's ``update`` path carries internal state at the 1e-13 level, which
        closed-loop crowds amplify; a full reset makes a run reproduce a fresh
        process bit for bit (episode replays, lockstep determinism).
        """
        self._has_prev = False
        self._prev_step_index = None
        if solvers:
            for k in self._bucket_sizes:
                self._buckets[k] = _QpBucket(self.n_var, self.n_box_rows, k, self.config)
                self._init_bucket(self._buckets[k])

    def _set_state_bounds(self, v0: float) -> bool:
        """Shared-limit state boxes, widened only where the initial state makes them unreachable."""
        lim, a, b, e = self.limits, self._a, self._b, self._e
        if self._nominal_box_ok and lim.v_sag_min_mps <= v0 <= lim.v_sag_max_mps:
            if not self._box_is_nominal:
                self._box_lo[:] = self._lim_mid - self._lim_half
                self._box_hi[:] = self._lim_mid + self._lim_half
                self._box_mid[:], self._box_half[:] = self._lim_mid, self._lim_half
                self._box_is_nominal = True
            return False
        self._box_is_nominal = False
        relaxed = False
        v_hi = v_lo = v0
        for k in range(self.N):
            # c_end,k with the hardest braking / pushing foot from the extreme reachable speeds
            c_hi = max(lim.com_x_rel_max_m, -a * self.foot_hi + e * v_hi)
            c_lo = min(-lim.com_x_rel_max_m, -a * self.foot_lo + e * v_lo)
            v_hi = max(lim.v_sag_max_mps, a * v_hi - b * self.foot_hi)
            v_lo = min(lim.v_sag_min_mps, a * v_lo - b * self.foot_lo)
            self._c_hi[k], self._c_lo[k], self._v_hi[k], self._v_lo[k] = c_hi, c_lo, v_hi, v_lo
            relaxed = relaxed or c_hi > lim.com_x_rel_max_m or c_lo < -lim.com_x_rel_max_m
            relaxed = relaxed or v_hi > lim.v_sag_max_mps or v_lo < lim.v_sag_min_mps
        np.add(self._box_hi, self._box_lo, out=self._box_mid)
        self._box_mid *= 0.5
        np.subtract(self._box_hi, self._box_lo, out=self._box_half)
        self._box_half *= 0.5
        return relaxed

    # --------------------------------------------------------------- rollout
    def _rollout(self, ro: _Rollout, prob: MpcProblem, w_vel: float) -> None:
        """Nonlinear rollout (paper eqs. (3)-(4)), cost (eqs. (6)-(7)) and box penalty of ro.u."""
        n = self.N
        p, dth = ro.u[:n], ro.u[n:]
        v0 = prob.state0[3]
        np.matmul(self._S, p, out=ro.sag)  # sagittal LIP is linear in p: v, c_end, travel
        ro.sag += v0 * self._s_free
        np.cumsum(dth, out=ro.theta)
        ro.theta += prob.state0[2]
        np.cos(ro.theta, out=ro.cos)
        np.sin(ro.theta, out=ro.sin)
        pos = ro.pos
        pos[0] = prob.state0[:2]
        np.cumsum(ro.travel[:, None] * ro.cs, axis=0, out=pos[1:])
        pos[1:] += pos[0]
        w = self.config.weights
        err = pos[1:] - self._targets
        err *= err
        dv = ro.v1 - prob.v_ref
        dp = p[1:] - p[:-1]
        cost = self._w_pos @ err.sum(axis=1) + w_vel * (dv @ dv)
        cost += w.heading_change * (dth @ dth) + w.foot_rate * (dp @ dp)
        if w.velocity_rate:
            dvel = self._dv
            np.matmul(self._mv, p, out=dvel)
            dvel += v0 * self._mv_free
            cost += w.velocity_rate * (dvel @ dvel)
        ro.cost = float(cost)
        # exact l1 penalty on the box (this call's bounds); the barrier term is added by the caller
        ro.base = ro.cost + self._penalty * self._box_violation(ro, self._box_mid, self._box_half)
        ro.merit = ro.base

    def _true_barrier(self, ro: _Rollout, n_ped: int) -> float:
        """h at every touchdown and the paper's residual h_{k+1} - (1-gamma) h_k; returns the worst shortfall."""
        diff = ro.pos[None, :, :] - self._ped_pred[:n_ped]
        h = ro.h[:n_ped]
        np.sqrt((diff * diff).sum(axis=2), out=h)
        h -= self._r_k
        res = ro.residual[:n_ped]
        np.subtract(h[:, 1:], self.one_minus_gamma * h[:, :-1], out=res)
        return max(0.0, -float(res.min()))

    def _halfspace_barrier(self, ro: _Rollout, n_ped: int) -> float:
        """The convexified barrier chain of the QP, evaluated at ro's exact positions.

        hl_k = n_k . (P_k - q_k) - r_k <= h_k for any unit n_k, and hl_0 = h_0,
        so hl_{k+1} >= (1-gamma) hl_k for all k implies h_k >= (1-gamma)^k h_0:
        a plan meeting this chain keeps every predicted pedestrian outside the
        barrier. Returns the worst shortfall (the slack the QP would need).
        """
        hl = ro.hl[:n_ped]
        hl[:, 0] = self._h0[:n_ped]
        # n_k.(P_k - q_k) - r_k = n_k.P_k - c_k with c_k = n_k.q_k + r_k fixed for the call
        np.einsum("mkc,kc->mk", self._normals[:n_ped], ro.pos[1:], out=hl[:, 1:])
        hl[:, 1:] -= self._hl_offset[:n_ped]
        res = ro.hl_residual[:n_ped]
        np.multiply(hl[:, :-1], self.one_minus_gamma, out=res)
        np.subtract(hl[:, 1:], res, out=res)
        # dead zone of half the reporting tolerance: a full QP step that misses an active halfspace by
        # micrometres (cos/sin linearisation) is not rejected for it (Maratos effect)
        return max(0.0, -float(res.min()) - self._merit_dead_zone)

    @staticmethod
    def _box_violation(ro: _Rollout, mid: np.ndarray, half: np.ndarray) -> float:
        """Worst excess of [v_1..v_N | c_end] over a box given by its centre and half-width."""
        tmp = ro.box_tmp
        np.subtract(ro.sag[: len(mid)], mid, out=tmp)
        np.abs(tmp, out=tmp)
        tmp -= half
        return max(0.0, float(tmp.max()))

    # --------------------------------------------------------------- QP build
    def _jacobians(self, ro: _Rollout) -> None:
        """J = d[X_1..X_N, Y_1..Y_N]/d[p, dtheta] at ro (cos/sin linearisation of paper eq. (4)).

        dX_k/dp_j = sum_{i<k} cos(th_i) Bd[i, j];  dX_k/ddth_j = -sum_{j<=i<k} d_i sin(th_i)
        (and the same with sin, cos for Y), as two block-diagonal matmuls.
        """
        n = self.N
        cs2, tr2 = self._cs2, self._tr2
        cs2[:n], cs2[n:] = ro.cos, ro.sin
        np.multiply(ro.travel, ro.sin, out=tr2[:n])
        tr2[:n] *= -1.0
        np.multiply(ro.travel, ro.cos, out=tr2[n:])
        np.matmul(self._L2, cs2[:, None] * self._Bd2, out=self._J[:, :n])
        np.matmul(self._L2, tr2[:, None] * self._Lstack, out=self._J[:, n:])

    def _choose_normals(self, ro: _Rollout, prob: MpcProblem, n_ped: int) -> None:
        """Supporting-halfspace normals of the barrier around the linearisation point ro.

        Plain linearisation of |P - q| is useless head-on: its lateral gradient
        vanishes, and where the nominal path runs through a pedestrian it
        points the wrong way. So each pedestrian gets a passing side s (the
        side of the nominal closest approach; keep right on a tie) and, in the
        frame of the robot's motion relative to it (e_a along, e_b left), the
        normal at step k points to a_k e_a + s max(s b_k, r_safe) e_b: the
        gradient direction where the nominal is already clear, lateral at the
        closest approach otherwise. Any unit normal keeps the QP conservative.
        """
        q = self._ped_pred[:n_ped]
        rel = ro.pos[None, :, :] - q  # (M, N+1, 2)
        self._h0[:n_ped] = np.sqrt((rel[:, 0] * rel[:, 0]).sum(axis=1)) - self._r_k[0]
        motion = rel[:, -1] - rel[:, 0]
        norm = np.sqrt((motion * motion).sum(axis=1))
        th0 = prob.state0[2]
        still = norm < 1e-3
        heading = np.array([math.cos(th0), math.sin(th0)])
        ea = np.where(still[:, None], heading, motion / np.maximum(norm, 1e-3)[:, None])
        eb = np.column_stack([-ea[:, 1], ea[:, 0]])
        a = np.einsum("mkc,mc->mk", rel[:, 1:], ea)
        b = np.einsum("mkc,mc->mk", rel[:, 1:], eb)
        closest = np.argmin(a * a + b * b, axis=1)
        b_star = b[np.arange(n_ped), closest]
        side = np.where(np.abs(b_star) > _SIDE_TIE_M, np.sign(b_star), -1.0)  # -1: robot keeps right
        b_tilt = side[:, None] * np.maximum(side[:, None] * b, self.r_safe)
        t = a[:, :, None] * ea[:, None, :] + b_tilt[:, :, None] * eb[:, None, :]
        t /= np.sqrt((t * t).sum(axis=2))[:, :, None]
        self._normals[:n_ped] = t
        np.einsum("mkc,mkc->mk", t, q[:, 1:], out=self._hl_offset[:n_ped])
        self._hl_offset[:n_ped] += self._r_k[1:]

    def _build_qp(self, bk: _QpBucket, ro: _Rollout, prob: MpcProblem, n_ped: int, w_vel: float, tr: float) -> None:
        """Write the QP at linearisation point ro into the bucket's preallocated arrays."""
        n = self.N
        nu = 2 * n
        self._jacobians(ro)
        J, u0 = self._J, ro.u
        # Gauss-Newton tracking + terminal cost (paper eqs. (6)-(7)): w |P0 + J (u - u0) - W|^2
        r = self._res2
        r[:n], r[n:] = ro.pos[1:, 0], ro.pos[1:, 1]
        r -= self._targets2
        r -= J @ u0
        wJ = self._w2[:, None] * J
        H = bk.P[:nu, :nu]
        np.matmul(J.T, wJ, out=H)
        H *= 2.0
        H += self._hess_const_stop if w_vel != self.config.weights.sagittal_velocity else self._hess_const
        g = bk.c[:nu]
        np.matmul(wJ.T, r, out=g)
        g *= 2.0
        # sagittal velocity tracking: exact quadratic in p
        v0 = prob.state0[3]
        g[:n] += (2.0 * w_vel) * (self.Bv1.T @ (v0 * self.a_pow[1:] - prob.v_ref))
        if self.config.weights.velocity_rate:
            g[:n] += (2.0 * self.config.weights.velocity_rate * v0) * (self._mv.T @ self._mv_free)
        # state boxes: only the right-hand sides depend on v0 (paper eq. (5))
        free = v0 * self._s_free[:nu]
        np.subtract(self._box_lo, free, out=bk.h_l[:nu])
        np.subtract(self._box_hi, free, out=bk.h_u[:nu])
        # heading trust region inside the heading box (kept non-empty where the envelope's cap
        # moved below the linearisation point: the bounds then meet at the cap)
        th_lin = u0[n:]
        cap = self._heading_caps(ro, v0)
        lo, hi = bk.x_l[self.i_th], bk.x_u[self.i_th]
        np.maximum(th_lin - tr, -cap, out=lo)
        np.minimum(th_lin + tr, cap, out=hi)
        np.minimum(lo, cap, out=lo)
        np.maximum(hi, -cap, out=hi)
        # discrete CBF chain on supporting halfspaces (paper eq. (8)), linear in P:
        # hl_{k+1} - (1-gamma) hl_k + s >= 0 with hl_k = n_k.(P_k - q_k) - r_k, hl_0 = h_0 fixed.
        # Only rows whose residual at ro is below barrier.row_activation_m enter the QP (the merit
        # line search still checks every pair on the exact rollout).
        if bk.n_cbf:
            r0 = self.n_box_rows
            m_rows = 0
            if n_ped:
                jj, kk = np.nonzero(ro.hl_residual[:n_ped] < self.config.barrier.row_activation_m)
                m_rows = len(jj)
            if m_rows:
                A = np.einsum("mkc,ckn->mkn", self._normals[:n_ped], J.reshape(2, n, nu))  # d hl_k/du, k=1..N
                rows = np.matmul(self._chain, A)[jj, kk]  # A_{k+1} - (1-gamma) A_k, A_0 = 0
                G = bk.G
                G[r0 : r0 + m_rows, :nu] = rows
                G[r0 : r0 + m_rows, nu] = 1.0  # the slack
                hl = ro.hl[:n_ped]
                lb = self.one_minus_gamma * hl[jj, kk] - hl[jj, kk + 1]
                bk.h_l[r0 : r0 + m_rows] = lb + rows @ u0
            if m_rows < bk.n_cbf:  # unused rows of the bucket: 0 >= -1, always true
                bk.G[r0 + m_rows :] = 0.0
                bk.h_l[r0 + m_rows :] = -1.0

    def _heading_caps(self, ro: _Rollout, v0: float) -> np.ndarray:
        """|dtheta_k| bound per step: the WBC applies its turn envelope at the faster of the step's
        start and end speed (the speed it walks and the one it is asked for), here those of the
        linearisation point."""
        if not self._turn_envelope:
            return self._dth_cap
        lim = self.limits
        pair = self._v_pair
        pair[0, 0] = v0
        pair[0, 1:] = ro.v1[:-1]
        pair[1] = ro.v1
        ratio = turn_ratio(
            pair.max(axis=0), lim.turn_full_below_mps, lim.turn_max_speed_mps, lim.turn_ratio_at_max_speed
        )
        np.multiply(ratio, self.dth_max, out=self._dth_cap)
        return self._dth_cap

    # ------------------------------------------------------------- pedestrians
    def _select_pedestrians(self, prob: MpcProblem, guess_pos: np.ndarray) -> tuple[int, int]:
        """Predict every pedestrian at constant velocity; keep those in range, closest first."""
        m = len(prob.ped_pos)
        if m == 0 or self.max_peds == 0:
            self._ped_idx = np.zeros(0, dtype=int)
            return 0, m
        # cheap pre-filter: who could get within range of the guessed path during the horizon at all
        horizon_s = self._k_times[-1]
        speed = np.sqrt((prob.ped_vel * prob.ped_vel).sum(axis=1))
        d0 = np.sqrt(((prob.ped_pos - guess_pos[0]) ** 2).sum(axis=1))
        # (the guessed path moves < 1.2 v_max: the LIP box allows touchdown speeds up to ~1.14 v_max)
        reach = self.config.barrier.range_m + self.r_safe + (speed + 1.2 * self.limits.v_sag_max_mps) * horizon_s
        near = np.flatnonzero(d0 < reach)
        if len(near) == 0:
            self._ped_idx = near
            return 0, 0
        pred = prob.ped_pos[near, None, :] + prob.ped_vel[near, None, :] * self._k_times[None, :, None]
        diff = pred - guess_pos[None]
        d = np.sqrt((diff * diff).sum(axis=2)).min(axis=1) - self.r_safe
        local = np.flatnonzero(d < self.config.barrier.range_m)
        dropped = 0
        if len(local) > self.max_peds:
            dropped = len(local) - self.max_peds
            local = local[np.argsort(d[local])[: self.max_peds]]
        self._ped_idx = near[local]
        k = len(local)
        self._ped_pred[:k] = pred[local]
        return k, dropped

    # ----------------------------------------------------------- warm starts
    def _cold_guess(self, prob: MpcProblem, out: np.ndarray) -> None:
        """Inputs that steer toward successive waypoints at the reference speeds."""
        n, a, b, e = self.N, self._a, self._b, self._e
        x, y, heading, v = (float(s) for s in prob.state0)
        wp, v_ref = prob.waypoints, prob.v_ref
        for k in range(n):
            dx, dy = float(wp[k, 0]) - x, float(wp[k, 1]) - y
            want = math.atan2(dy, dx) if dx * dx + dy * dy > 1e-4 else heading
            dth = (want - heading + math.pi) % (2.0 * math.pi) - math.pi
            p = min(max((a * v - float(v_ref[k])) / b, self.foot_lo), self.foot_hi)
            cap = self.dth_max
            if self._turn_envelope:
                lim = self.limits
                fast = max(abs(v), abs(a * v - b * p))  # this step's start and end speed
                cap *= float(
                    turn_ratio(fast, lim.turn_full_below_mps, lim.turn_max_speed_mps, lim.turn_ratio_at_max_speed)
                )
            dth = min(max(dth, -cap), cap)
            out[k], out[n + k] = p, dth
            heading += dth
            travel = (1.0 - a) * p + e * v
            v = a * v - b * p
            x += travel * math.cos(heading)
            y += travel * math.sin(heading)

    def _warm_guess(self, step_index: int | None, out: np.ndarray) -> bool:
        """The previous plan, shifted by one step if a touchdown happened since (QP output: in the boxes)."""
        self._warm_shifted = False
        if not self._has_prev:
            return False
        n, prev = self.N, self._u_prev
        if step_index is not None and self._prev_step_index is not None and step_index == self._prev_step_index + 1:
            out[: n - 1] = prev[1:n]
            out[n - 1] = prev[n - 1]
            out[n : 2 * n - 1] = prev[n + 1 :]
            out[2 * n - 1] = 0.0
            self._warm_shifted = True
        elif step_index is None or step_index == self._prev_step_index:
            out[:] = prev
        else:
            return False
        return True

    # ------------------------------------------------------------------ solve
    def solve(self, prob: MpcProblem) -> MpcSolution:
        """Run the capped SQP; the returned plan is the nonlinear rollout of the returned inputs."""
        t_start = time.perf_counter()
        n, cfg = self.N, self.config
        w_vel = cfg.weights.stop_velocity if prob.stop else cfg.weights.sagittal_velocity
        # terminal cost folded into the last waypoint: w_t|P-W|^2 + w_g|P-g|^2 = (w_t+w_g)|P-W'|^2 + const
        wt, wg = cfg.weights.track_waypoint, cfg.weights.terminal_goal
        self._targets[:] = prob.waypoints
        if wt + wg > 0.0:
            self._targets[-1] = (wt * prob.waypoints[-1] + wg * prob.terminal_target) / (wt + wg)
        self._targets2[:n], self._targets2[n:] = self._targets[:, 0], self._targets[:, 1]
        box_relaxed = self._set_state_bounds(float(prob.state0[3]))
        # barrier radius per touchdown, tightened for constant-velocity prediction error
        b = cfg.barrier
        tau = prob.prediction_age_s + self._k_times
        np.minimum(b.prediction_error_mps * tau, b.prediction_error_cap_m, out=self._r_k)
        self._r_k += self.r_safe

        cur, cand = self._cur, self._cand
        warm = self._warm_guess(prob.step_index, cur.u)
        if warm:
            self._rollout(cur, prob, w_vel)
        else:
            self._cold_guess(prob, cur.u)
            self._rollout(cur, prob, w_vel)
        n_ped, dropped = self._select_pedestrians(prob, cur.pos)
        if warm and self._warm_shifted:  # new step: the path may have moved, try a fresh guess too
            if n_ped:
                cur.merit = cur.base + self._penalty * self._true_barrier(cur, n_ped)
            self._cold_guess(prob, cand.u)
            self._rollout(cand, prob, w_vel)
            if n_ped:
                cand.merit = cand.base + self._penalty * self._true_barrier(cand, n_ped)
            if cand.merit < cur.merit:
                cur, cand = cand, cur

        tr = cfg.sqp.trust_region_dtheta_rad
        iterations, accepted, qp_failed, status_name = 0, 0, False, "not_run"
        if n_ped:  # halfspaces around the starting iterate, fixed for this call (the next call moves them)
            self._choose_normals(cur, prob, n_ped)
            cur.merit = cur.base + self._penalty * self._halfspace_barrier(cur, n_ped)
        act = cfg.barrier.row_activation_m
        while iterations < cfg.sqp.max_iterations:
            iterations += 1
            rows = int(np.count_nonzero(cur.hl_residual[:n_ped] < act)) if n_ped else 0
            bk = self._buckets[next(b for b in self._bucket_sizes if b >= rows)]
            self._build_qp(bk, cur, prob, n_ped, w_vel, tr)
            status = bk.solve()
            status_name = status.name
            if status != piqp.Status.PIQP_SOLVED:
                qp_failed = True
                break
            direction = bk.solver.result.x[: 2 * n] - cur.u
            step = float(np.abs(direction).max())
            if step < cfg.sqp.step_tolerance:
                break  # converged: the QP confirms the current iterate
            # backtracking on the exact-penalty merit (cheap: rollouts only, no new QP)
            for alpha in _LINE_SEARCH:
                np.multiply(direction, alpha, out=cand.u)
                cand.u += cur.u
                self._rollout(cand, prob, w_vel)
                if n_ped:
                    cand.merit = cand.base + self._penalty * self._halfspace_barrier(cand, n_ped)
                if cand.merit <= cur.merit:
                    break
            if cand.merit <= cur.merit:
                decrease = cur.merit - cand.merit
                cur, cand = cand, cur
                accepted += 1
                if step * alpha < cfg.sqp.step_tolerance:
                    break
                if alpha == 1.0 and decrease <= cfg.sqp.merit_tolerance * (1.0 + abs(cur.merit)):
                    break  # a full step that barely changed the merit: the next QP would only confirm it
            elif step * _LINE_SEARCH[-1] < cfg.sqp.step_tolerance:
                # No decrease, and even the shortest trial moved less than the step tolerance: the
                # iterate is converged to the resolution of the linearisation (a warm-started re-solve
                # of an unchanged problem lands here). More QPs would only repeat this at 10 Hz cost.
                break
            else:
                tr *= 0.5  # no decrease along the QP direction: shrink the heading trust region
        self._cur, self._cand = cur, cand

        self._u_prev[:] = cur.u
        self._has_prev = True
        self._prev_step_index = prob.step_index
        slack = 0.0
        if n_ped:
            # the returned plan against the halfspace chain it was solved with (exact positions)
            if self._halfspace_barrier(cur, n_ped) > 0.0:
                slack = -float(cur.hl_residual[:n_ped].min())
            self._true_barrier(cur, n_ped)
        box_viol = self._box_violation(cur, self._lim_mid, self._lim_half)
        solver_failed = qp_failed and accepted == 0
        infeasible = slack > cfg.barrier.slack_tolerance_m or box_viol > 1e-3 or solver_failed
        min_h = float(cur.h[:n_ped].min()) if n_ped else math.inf
        states = np.empty((n + 1, 4))
        states[:, :2] = cur.pos
        states[0, 2:] = prob.state0[2:]
        states[1:, 2] = cur.theta
        states[1:, 3] = cur.v1
        return MpcSolution(
            foot_x_m=cur.u[:n].copy(),
            dtheta_rad=cur.u[n:].copy(),
            states=states,
            com_end_m=cur.c_end.copy(),
            barrier_residual=cur.residual[:n_ped].copy(),
            barrier_h=cur.h[:n_ped].copy(),
            barrier_chain_residual=cur.hl_residual[:n_ped].copy(),
            pedestrian_index=self._ped_idx.copy(),
            max_barrier_slack_m=slack,
            box_violation=box_viol,
            box_relaxed=box_relaxed,
            barrier_active=bool(n_ped and float(cur.hl_residual[:n_ped].min()) < _BARRIER_ACTIVE_M),
            min_predicted_h_m=min_h,
            infeasible=infeasible,
            start_inside_barrier=bool(n_ped and float(cur.h[:n_ped, 0].min()) < 0.0),
            solver_failed=solver_failed,
            pedestrians_considered=n_ped,
            pedestrians_dropped=dropped,
            sqp_iterations=iterations,
            qp_status=status_name,
            solve_time_s=time.perf_counter() - t_start,
            cost=cur.cost,
        )

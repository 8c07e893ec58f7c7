"""The numeric core of the passivity law (passivity.py, docs/PASSIVITY.md), compiled with numba.

Why compiled: on the slow machines of this kind every numpy call from Python costs 2-4 us whatever
its size, and this law is ~60 of them per tick (~200 us) for what is ~20 us of arithmetic. One
compiled call does it all. ``cache=True`` keeps the machine code next to this file, so only the
first process on a fresh checkout compiles (seconds); later ones load it.

Everything here is the same algebra as the docstring of passivity.py, in the same order.
"""

from __future__ import annotations

import numba
import numpy as np


@numba.njit(cache=True, fastmath=False, nogil=True)
def log3_err(R: np.ndarray, yaw_des: float, out: np.ndarray, row: int) -> None:
    """out[row:row+3] = log(R Rz(yaw_des)') (world axes): the rotation from the desired yaw-only
    orientation to R, as a rotation vector (Pinocchio's log3)."""
    c, s = np.cos(yaw_des), np.sin(yaw_des)
    # E = R Rz'; Rz' = [[c, s, 0], [-s, c, 0], [0, 0, 1]]
    e00 = R[0, 0] * c - R[0, 1] * s
    e01 = R[0, 0] * s + R[0, 1] * c
    e10 = R[1, 0] * c - R[1, 1] * s
    e11 = R[1, 0] * s + R[1, 1] * c
    e20 = R[2, 0] * c - R[2, 1] * s
    e21 = R[2, 0] * s + R[2, 1] * c
    e02, e12, e22 = R[0, 2], R[1, 2], R[2, 2]
    cos_t = min(max(0.5 * (e00 + e11 + e22 - 1.0), -1.0), 1.0)
    theta = np.arccos(cos_t)
    sin_t = np.sin(theta)
    k = 0.5 if theta < 1e-6 else 0.5 * theta / sin_t  # errors here stay far from pi
    out[row] = k * (e21 - e12)
    out[row + 1] = k * (e02 - e20)
    out[row + 2] = k * (e10 - e01)


@numba.njit(cache=True, fastmath=False, nogil=True)
def _weighted_min_norm(L: np.ndarray, b: np.ndarray, w_inv: np.ndarray) -> np.ndarray:
    """alpha = argmin alpha' W alpha s.t. L alpha = b  (L: n x m, n <= m)."""
    LW = L * w_inv  # scales columns: L W^-1
    y = np.linalg.solve(LW @ L.T, b)
    return LW.T @ y


@numba.njit(cache=True, fastmath=False, nogil=True)
def _broken(w: np.ndarray, comps: np.ndarray, ratios: np.ndarray, skip: np.ndarray, out_c: np.ndarray,
            out_r: np.ndarray, n: int, counts: np.ndarray, kinds: np.ndarray) -> int:  # fmt: skip
    """Append each bound ``w`` breaks (component, signed ratio) after row n; returns the row count."""
    fz = max(w[2], 1e-9)
    for i in range(comps.shape[0]):
        if skip[i]:
            continue
        c = comps[i]
        value = w[c]
        if abs(value) > ratios[i] * fz:
            out_c[n] = c
            out_r[n] = ratios[i] if value > 0.0 else -ratios[i]
            skip[i] = True
            counts[kinds[i]] += 1
            n += 1
    return n


@numba.njit(cache=True, fastmath=False, nogil=True)
def fill_errors(
    E: np.ndarray,
    YD: np.ndarray,
    YDD: np.ndarray,
    rows: np.ndarray,  # pelvis, com, swing (-1: none), arms
    R_pelvis: np.ndarray,
    pelvis_yaw: float,
    com: np.ndarray,
    vcom: np.ndarray,
    com_height: float,
    walking: bool,
    com_target: np.ndarray,  # standing: CoM xy target; walking: CoM xy acceleration (LIP + ankle)
    foot_pos: np.ndarray,
    foot_rot: np.ndarray,
    ref_pos: np.ndarray,
    ref_vel: np.ndarray,
    ref_acc: np.ndarray,
    ref_yaw: np.ndarray,  # yaw, yaw rate, yaw acceleration
    q_arm: np.ndarray,
    q_arm_nominal: np.ndarray,
) -> None:
    """Output errors and desired rates/accelerations (the passivity.py docstring's e, yd_d, ydd_d)."""
    p, cm, sw, a0 = rows[0], rows[1], rows[2], rows[3]
    # pelvis: roll = pitch = 0, yaw = target; rows are the body-frame angular velocity
    tmp = np.empty(3)
    log3_err(R_pelvis, pelvis_yaw, tmp, 0)
    for i in range(3):
        E[p + i] = R_pelvis[0, i] * tmp[0] + R_pelvis[1, i] * tmp[1] + R_pelvis[2, i] * tmp[2]
    E[cm + 2] = com[2] - com_height
    if walking:
        # ankle actuation: no CoM position target horizontally, its acceleration is given
        YD[cm] = vcom[0]
        YD[cm + 1] = vcom[1]
        YDD[cm] = com_target[0]
        YDD[cm + 1] = com_target[1]
        for i in range(3):
            E[sw + i] = foot_pos[i] - ref_pos[i]
            YD[sw + i] = ref_vel[i]
            YDD[sw + i] = ref_acc[i]
        log3_err(foot_rot, ref_yaw[0], E, sw + 3)
        YD[sw + 5] = ref_yaw[1]
        YDD[sw + 5] = ref_yaw[2]
    else:
        E[cm] = com[0] - com_target[0]
        E[cm + 1] = com[1] - com_target[1]
    for i in range(q_arm.shape[0]):
        E[a0 + i] = q_arm[i] - q_arm_nominal[i]


@numba.njit(cache=True, fastmath=False, nogil=True)
def solve(
    A: np.ndarray,  # (26, 26) output + contact rows, C order
    M: np.ndarray,
    C: np.ndarray,
    h: np.ndarray,
    v: np.ndarray,
    E: np.ndarray,
    YD: np.ndarray,
    YDD: np.ndarray,
    DRIFT: np.ndarray,
    lam: np.ndarray,
    W: np.ndarray,
    n_contacts: int,
    contact_damping: float,
    soft_rows: np.ndarray,  # (5,) rows of the soft outputs (single support)
    soft_w_inv: np.ndarray,  # (5,)
    bound_comps: np.ndarray,  # (5,) wrench components with a bound
    bound_ratios: np.ndarray,  # (5,) bound / f_z
    bound_kinds: np.ndarray,  # (5,) counter index per bound
    wrench_w_inv: np.ndarray,  # (12,) double support split weights
    tau_max: np.ndarray,
    body_joint: np.ndarray,  # (20,) bool: counted in counts[5] when saturated (all but the ankles)
    out_tau: np.ndarray,  # (20,)
    out_wrench: np.ndarray,  # (2, 6) per stance row block (not per foot)
    out_Q: np.ndarray,  # (26,)
    out_vr: np.ndarray,
    out_vdr: np.ndarray,
    counts: np.ndarray,  # (6,): contact_clamps, CoP, yaw, friction (totals); joints, body joints saturated this tick
) -> None:
    """Fills out_*; raises np.linalg.LinAlgError on a singular output or contact matrix."""
    nv = A.shape[0]
    nc6 = 6 * n_contacts
    ydot = A @ v
    for i in range(nc6):
        YDD[i] = -contact_damping * ydot[i]
    n_soft = soft_rows.shape[0] if n_contacts == 1 else 0
    rhs = np.zeros((nv, 2 + n_soft))
    for i in range(nv):
        rhs[i, 0] = YD[i] - lam[i] * E[i]
        rhs[i, 1] = YDD[i] - lam[i] * (ydot[i] - YD[i]) - DRIFT[i]
    for j in range(n_soft):
        rhs[soft_rows[j], 2 + j] = 1.0
    X = np.linalg.solve(A, rhs)  # a singular A (straight stance knee) raises LinAlgError
    v_r = X[:, 0].copy()
    vd_r = X[:, 1].copy()
    # Q = M vd_r + C v_r + g - K_D s, g = h - C v, K_D s = A' (W (A v - yd_r))
    sres = W * (ydot - rhs[:, 0])
    Q = M @ vd_r + C @ (v_r - v) + h - A.T @ sres
    out_wrench[:, :] = 0.0
    if n_contacts == 1:
        Jb_t = np.ascontiguousarray(A[0:6, 0:6].T)
        Jj_t = np.ascontiguousarray(A[0:6, 6:].T)
        lam_c = np.linalg.solve(Jb_t, Q[0:6])
        tau = Q[6:] - Jj_t @ lam_c
        # contact bounds of the stance sole: violated ones are met by the soft outputs
        if lam_c[2] > 0.0:
            nb = bound_comps.shape[0]
            skip = np.zeros(nb, dtype=np.bool_)
            rc = np.zeros(nb, dtype=np.int64)
            rr = np.zeros(nb)
            n = _broken(lam_c, bound_comps, bound_ratios, skip, rc, rr, 0, counts, bound_kinds)
            if n > 0:
                N = np.ascontiguousarray(X[:, 2:])
                S = M @ N
                dlam = np.linalg.solve(Jb_t, np.ascontiguousarray(S[0:6]))
                alpha = np.zeros(n_soft)
                for _pass in range(2):
                    L = np.empty((n, n_soft))
                    b = np.empty(n)
                    for i in range(n):
                        c = rc[i]
                        for j in range(n_soft):
                            L[i, j] = dlam[c, j] - rr[i] * dlam[2, j]
                        b[i] = rr[i] * lam_c[2] - lam_c[c]
                    alpha = _weighted_min_norm(L, b, soft_w_inv)
                    if _pass == 1:
                        break
                    n_before = n
                    n = _broken(lam_c + dlam @ alpha, bound_comps, bound_ratios, skip, rc, rr, n, counts,
                                bound_kinds)  # fmt: skip
                    if n == n_before:
                        break
                counts[0] += 1
                lam_c = lam_c + dlam @ alpha
                tau = tau + (np.ascontiguousarray(S[6:]) - Jj_t @ dlam) @ alpha
                Q = Q + S @ alpha
                vd_r = vd_r + N @ alpha
        out_wrench[0, :] = lam_c
    else:
        G = np.empty((6, 12))
        G[:, 0:6] = A[0:6, 0:6].T
        G[:, 6:12] = A[6:12, 0:6].T
        GW = G * wrench_w_inv
        lam_c = GW.T @ np.linalg.solve(GW @ G.T, Q[0:6])
        tau = Q[6:] - np.ascontiguousarray(A[0:12, 6:].T) @ lam_c
        out_wrench[0, :] = lam_c[0:6]
        out_wrench[1, :] = lam_c[6:12]
    saturated = 0
    saturated_body = 0
    for i in range(tau.shape[0]):
        x = tau[i]
        clipped = False
        if x >= tau_max[i]:
            x = tau_max[i]
            clipped = True
        elif x <= -tau_max[i]:
            x = -tau_max[i]
            clipped = True
        if clipped:
            saturated += 1
            if body_joint[i]:
                saturated_body += 1
        out_tau[i] = x
    counts[4] = saturated
    counts[5] = saturated_body
    out_Q[:] = Q
    out_vr[:] = v_r
    out_vdr[:] = vd_r

"""Base state estimator: the walking controller's base pose and velocity from what a real Digit
measures, instead of the simulator's ground truth (docs/WALKING.md sec. 7).

Inputs per tick: the pelvis IMU (orientation quaternion w-first, gyro = body rate, accelerometer =
specific force in body axes), the joint encoders, and which soles the gait has in stance. Outputs:
the four arrays ``WalkingController.step`` takes (``base_pos``, ``base_quat_wxyz``,
``base_linvel_world``, ``base_angvel_body``), updated in place.

- orientation: propagated with the gyro and pulled towards the IMU's own orientation (carried
  forward over the sensor's delay first);
- angular velocity: the gyro;
- linear velocity: a Kalman filter per world axis (the three share one variance): predict with
  the accelerometer rotated to world plus gravity, correct with the base velocity that keeps each
  settled stance sole still (leg kinematics from the Jacobians of the previous tick);
- position: the velocity integrated, pulled towards leg odometry: each stance sole's world position
  is latched when it has settled after landing, and the base is placed from it by kinematics.

The sole Jacobians and placements are read from the controller's Pinocchio data before this
tick's ``RobotDynamics.update``, i.e. one tick old (measured: no worse than fresh ones, sec. 7).
Only quantities relative to the base are read from it (sole minus base position, Jacobian rows),
so the estimate's own position never feeds back through them.

World x, y drift with foot slip (yaw is the IMU's): the estimate is anchored to the soles, which
is what the controller needs (the CoM and the swing target relative to the stance sole).

Cost: a few numpy calls and ~200 scalar operations a tick (11-15 us median in a tight loop);
nothing is allocated but the Jacobians Pinocchio returns and a tuple per stance sole.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
import pinocchio as pin

from services.wbc.config import EstimatorConfig
from services.wbc.dynamics import RobotDynamics

LEFT, RIGHT = 0, 1
#: a quaternion whose squared norm is further than this from 1 is not an orientation (bad sample)
_QUAT_NORM_TOLERANCE = 0.1
#: time steps outside (0, this] are not integrated over in one go (a gap in the states)
_MAX_DT_S = 0.02


class BaseStateEstimator:
    """One instance per controller; ``reset`` when the controller restarts standing."""

    def __init__(self, config: EstimatorConfig, dyn: RobotDynamics) -> None:
        self.config = config
        # the controller's dynamics, read before its update each tick: last tick's Jacobians, and
        # last tick's sole and base positions (whose difference only depends on q_joint and the
        # orientation)
        self.dyn = dyn
        self.model = model = dyn.model
        self.data = dyn.data
        self._fids = tuple(dyn.foot_frame_ids)
        self._g = tuple(float(x) for x in model.gravity.linear)
        self._vfull = np.zeros(model.nv)  # [0, 0, 0, gyro, dq]: the sole velocity relative to the base
        self._q_init = pin.neutral(model)
        # the config's figures as the tick uses them (a frozen config: read once)
        c = config
        self._r_kin = c.kinematic_noise_mps**2
        self._r_settle = self._r_kin * c.settle_noise_scale
        self._outlier2 = c.outlier_velocity_mps**2
        self._settle2 = c.settle_velocity_mps**2
        # outputs: views of one buffer, written with one assignment a tick
        self._out = np.zeros(13)
        self.base_pos = self._out[0:3]
        self.base_quat_wxyz = self._out[3:7]
        self.base_linvel_world = self._out[7:10]
        self.base_angvel_body = self._out[10:13]
        self.base_quat_wxyz[0] = 1.0
        # counters (cumulative since construction)
        self.bad_imu_samples = 0
        self.rejected_kinematics = 0  # a sole's velocity ignored (slipping, in the air, non-finite)
        self.reinits = 0
        self.settles = 0
        self.reset()

    # ------------------------------------------------------------------ lifecycle
    def reset(self, start_xy: tuple[float, float] | np.ndarray = (0.0, 0.0)) -> None:
        """Start again on the next ``update``: standing on both soles at ``ground_z_m``, base x, y
        at ``start_xy`` (a localisation's fix: leg odometry only knows where it started)."""
        self._initialized = False
        self._start_xy = (float(start_xy[0]), float(start_xy[1]))
        self._bad_run = 0
        self.healthy = True

    def _initialize(self, q_joint: np.ndarray, quat: tuple[float, float, float, float]) -> None:
        """Both soles down at ground_z_m: the base height from forward kinematics of this state."""
        qw, qx, qy, qz = quat
        inv = 1.0 / math.sqrt(qw * qw + qx * qx + qy * qy + qz * qz)
        qw, qx, qy, qz = qw * inv, qx * inv, qy * inv, qz * inv
        q = self._q_init
        q[0:3] = 0.0
        q[3], q[4], q[5], q[6] = qx, qy, qz, qw
        q[7:] = q_joint
        model, data = self.model, self.data
        # the controller's data: its update recomputes everything from the estimate right after
        pin.framesForwardKinematics(model, data, q)
        r = [data.oMf[f].translation.tolist() for f in self._fids]
        x0, y0 = self._start_xy
        z0 = self.config.ground_z_m - 0.5 * (r[0][2] + r[1][2])
        self._p = [x0, y0, z0]
        self._v = [0.0, 0.0, 0.0]
        self._P = self.config.kinematic_noise_mps**2
        self._q = [qw, qx, qy, qz]
        self._gyro = [0.0, 0.0, 0.0]
        self._acc = [0.0, 0.0, -self._g[2]]  # standing still: the specific force is -g
        self._contact = [True, True]
        self._settled = [True, True]
        self._t_left = [-math.inf, -math.inf]
        self._t_contact = [-math.inf, -math.inf]
        self._calm = [0, 0]
        self._smooth = [[0.0, 0.0, 0.0], [0.0, 0.0, 0.0]]
        self._latch = [[x0 + r[k][0], y0 + r[k][1], z0 + r[k][2]] for k in (LEFT, RIGHT)]
        self._level = self.config.ground_z_m
        self._initialized = True

    # ------------------------------------------------------------------ per tick
    def update(
        self,
        t: float,
        q_joint: np.ndarray,
        dq_joint: np.ndarray,
        imu_quat_wxyz: np.ndarray,
        imu_gyro_radps: np.ndarray,
        imu_acc_mps2: np.ndarray,
        stance: int,
    ) -> None:
        """One tick. ``stance``: LEFT or RIGHT in single support, -1 in double support (standing).

        A non-finite or non-unit IMU sample is counted and replaced by the last good one (the
        orientation then runs on the gyro alone); ``healthy`` turns False after
        ``max_bad_imu_ticks`` of them in a row and True again at the next good one.
        """
        cfg = self.config
        qw, qx, qy, qz = imu_quat_wxyz.tolist()
        wx, wy, wz = imu_gyro_radps.tolist()
        fx, fy, fz = imu_acc_mps2.tolist()
        n2 = qw * qw + qx * qx + qy * qy + qz * qz
        good = math.isfinite(n2 + wx + wy + wz + fx + fy + fz) and abs(n2 - 1.0) < _QUAT_NORM_TOLERANCE
        if good:
            self._bad_run = 0
            self.healthy = True
        else:
            self.bad_imu_samples += 1
            self._bad_run += 1
            if self._bad_run > cfg.max_bad_imu_ticks:
                self.healthy = False
        if not self._initialized:
            self._initialize(q_joint, (qw, qx, qy, qz) if good else (1.0, 0.0, 0.0, 0.0))
            self._t_prev = t
            self._t_accept = t
            self._t_start = t
            self._write_outputs()
            return
        if good:
            self._gyro[0], self._gyro[1], self._gyro[2] = wx, wy, wz
            self._acc[0], self._acc[1], self._acc[2] = fx, fy, fz
        else:
            wx, wy, wz = self._gyro
            fx, fy, fz = self._acc
        dt = t - self._t_prev
        if not 0.0 < dt <= _MAX_DT_S:
            dt = 0.0 if dt <= 0.0 else _MAX_DT_S  # a repeated state moves nothing; a gap is capped
        self._t_prev = t

        # ---- orientation: gyro propagation, pulled towards the IMU (docs/WALKING.md sec. 7, 1.) ----
        w, x, y, z = self._q
        h = 0.5 * dt
        a, b, c = wx * h, wy * h, wz * h
        w, x, y, z = (w - x * a - y * b - z * c, x + w * a + y * c - z * b, y + w * b - x * c + z * a,
                      z + w * c + x * b - y * a)  # fmt: skip
        if good:
            inv = 1.0 / math.sqrt(n2)
            mw, mx, my, mz = qw * inv, qx * inv, qy * inv, qz * inv
            h = 0.5 * cfg.imu_delay_s  # the sample is this old: carry it forward with the gyro
            a, b, c = wx * h, wy * h, wz * h
            mw, mx, my, mz = (mw - mx * a - my * b - mz * c, mx + mw * a + my * c - mz * b,
                              my + mw * b - mx * c + mz * a, mz + mw * c + mx * b - my * a)  # fmt: skip
            if mw * w + mx * x + my * y + mz * z < 0.0:  # q and -q: the same rotation
                mw, mx, my, mz = -mw, -mx, -my, -mz
            kq = cfg.orientation_gain
            w, x, y, z = w + kq * (mw - w), x + kq * (mx - x), y + kq * (my - y), z + kq * (mz - z)
        inv = 1.0 / math.sqrt(w * w + x * x + y * y + z * z)
        w, x, y, z = w * inv, x * inv, y * inv, z * inv
        self._q[0], self._q[1], self._q[2], self._q[3] = w, x, y, z

        # ---- velocity prediction: accelerometer to world, plus gravity (2.) ----
        # the sample is imu_delay_s old: first-order rotate it back into the current body axes
        d = cfg.imu_delay_s
        ex, ey, ez = wx * d, wy * d, wz * d
        fx, fy, fz = fx - (ey * fz - ez * fy), fy - (ez * fx - ex * fz), fz - (ex * fy - ey * fx)
        r00, r01, r02 = 1.0 - 2.0 * (y * y + z * z), 2.0 * (x * y - w * z), 2.0 * (x * z + w * y)
        r10, r11, r12 = 2.0 * (x * y + w * z), 1.0 - 2.0 * (x * x + z * z), 2.0 * (y * z - w * x)
        r20, r21, r22 = 2.0 * (x * z - w * y), 2.0 * (y * z + w * x), 1.0 - 2.0 * (x * x + y * y)
        gx, gy, gz = self._g
        v = self._v
        v[0] += dt * (r00 * fx + r01 * fy + r02 * fz + gx)
        v[1] += dt * (r10 * fx + r11 * fy + r12 * fz + gy)
        v[2] += dt * (r20 * fx + r21 * fy + r22 * fz + gz)
        sa = cfg.accel_noise_mps2 * dt
        P = self._P + sa * sa

        # ---- contacts: which soles measure and anchor this tick ----
        contact, settled, t_left = self._contact, self._settled, self._t_left
        for k in (LEFT, RIGHT):
            want = stance < 0 or stance == k
            if want and not contact[k]:  # landed: it settles before it is trusted
                contact[k], settled[k], self._calm[k] = True, False, 0
                self._t_contact[k] = t
                s = self._smooth[k]
                s[0] = s[1] = s[2] = 0.0
            elif contact[k] and not want:  # lifting: kept for handover_s if it was settled
                contact[k] = False
                t_left[k] = t
            if not contact[k] and settled[k] and t - t_left[k] >= cfg.handover_s:
                settled[k] = False

        # ---- velocity correction: the base velocity that keeps each sole still (3.) ----
        vfull = self._vfull
        vfull[3], vfull[4], vfull[5] = wx, wy, wz
        vfull[6:] = dq_joint
        data, fids, dyn = self.data, self._fids, self.dyn
        bx, by, bz = dyn.q[0:3].tolist()  # last tick's base and soles, like the Jacobians
        feet = dyn.foot_pos
        r_kin = self._r_kin
        accepted = False
        n_used = 0
        kin_sum = [0.0, 0.0, 0.0]
        anchors = []  # (foot, sole position relative to the base now)
        for k in (LEFT, RIGHT):
            if not (contact[k] or settled[k]):
                continue
            J = pin.getFrameJacobian(self.model, data, fids[k], pin.LOCAL_WORLD_ALIGNED)
            u0, u1, u2 = np.dot(J[0:3], vfull).tolist()  # sole velocity relative to the base origin
            if not math.isfinite(u0 + u1 + u2):
                self.rejected_kinematics += 1
                continue
            n_used += 1
            kin_sum[0] -= u0
            kin_sum[1] -= u1
            kin_sum[2] -= u2
            e0, e1, e2 = -u0 - v[0], -u1 - v[1], -u2 - v[2]
            e_norm2 = e0 * e0 + e1 * e1 + e2 * e2
            ok = e_norm2 < self._outlier2
            if settled[k]:
                R = r_kin
            else:
                R = self._r_settle
                s = self._smooth[k]
                beta = cfg.settle_smoothing
                s[0] += beta * (e0 - s[0])
                s[1] += beta * (e1 - s[1])
                s[2] += beta * (e2 - s[2])
                calm = s[0] * s[0] + s[1] * s[1] + s[2] * s[2] < self._settle2
                self._calm[k] = self._calm[k] + 1 if calm else 0
            if ok:
                gain = P / (P + R)
                v[0] += gain * e0
                v[1] += gain * e1
                v[2] += gain * e2
                P *= 1.0 - gain
                accepted = True
            else:
                self.rejected_kinematics += 1
            # sole position relative to the base now: last tick's plus dt times its relative velocity
            sx, sy, sz = feet[k].tolist()
            anchors.append((k, sx - bx + dt * u0, sy - by + dt * u1, sz - bz + dt * u2))
        self._P = P
        if accepted:
            self._t_accept = t
        elif n_used and t - self._t_accept > cfg.reinit_after_s:
            # every sole disagreed for too long: the filter, not the legs, is wrong
            v[0], v[1], v[2] = kin_sum[0] / n_used, kin_sum[1] / n_used, kin_sum[2] / n_used
            self._P = r_kin
            self._t_accept = t
            self.reinits += 1

        # ---- position: integrate, pull towards leg odometry (4.) ----
        p = self._p
        p0, p1, p2 = p[0] + dt * v[0], p[1] + dt * v[1], p[2] + dt * v[2]
        o0 = o1 = o2 = 0.0
        n_odo = 0
        # standing just after a start: the soles follow the base while the orientation converges
        # (one noisy first sample of it would put them a few mm off for good)
        relatch = stance < 0 and t - self._t_start < cfg.start_settle_s
        for k, r0, r1, r2 in anchors:
            latch = self._latch[k]
            if relatch:
                latch[0], latch[1], latch[2] = p0 + r0, p1 + r1, p2 + r2
                continue
            if not settled[k]:
                # settled: calm for settle_ticks, or settle_max_s after landing anyway (a filter
                # that is off must not keep every new sole from ever counting)
                if self._calm[k] < cfg.settle_ticks and t - self._t_contact[k] < cfg.settle_max_s:
                    continue
                settled[k] = True  # settled now: latch where the estimate puts it
                self.settles += 1
                zl = p2 + r2
                if abs(zl - self._level) < cfg.ground_snap_m:
                    zl = self._level  # on the same level as the last foothold (flat-ground prior)
                else:
                    self._level = zl  # a step up or down: the new level
                latch[0], latch[1], latch[2] = p0 + r0, p1 + r1, zl
            o0 += latch[0] - r0
            o1 += latch[1] - r1
            o2 += latch[2] - r2
            n_odo += 1
        if n_odo:
            kp = cfg.position_gain / n_odo
            p0 += kp * (o0 - n_odo * p0)
            p1 += kp * (o1 - n_odo * p1)
            p2 += kp * (o2 - n_odo * p2)
        p[0], p[1], p[2] = p0, p1, p2
        self._write_outputs(wx, wy, wz)

    def _write_outputs(self, wx: float = 0.0, wy: float = 0.0, wz: float = 0.0) -> None:
        p, q, v = self._p, self._q, self._v
        self._out[:] = (p[0], p[1], p[2], q[0], q[1], q[2], q[3], v[0], v[1], v[2], wx, wy, wz)

    @property
    def velocity_variance(self) -> float:
        """The filter's variance of each velocity component ((m/s)^2)."""
        return self._P

    def counters(self) -> dict[str, int]:
        return {
            "estimator_bad_imu": self.bad_imu_samples,
            "estimator_rejected_kinematics": self.rejected_kinematics,
            "estimator_reinits": self.reinits,
            "estimator_unhealthy": int(not self.healthy),
        }


class EstimateError:
    """Running RMS of an estimate against ground truth (service diagnostics, tests): the base
    linear velocity (norm of the world-frame error) and the orientation (angle between the two).
    A few scalar operations per sample; nothing is stored but the sums."""

    def __init__(self) -> None:
        self.reset()

    def reset(self) -> None:
        self.samples = 0
        self._v2 = 0.0
        self._a2 = 0.0

    def add(self, est_v: Sequence[float], gt_v: Sequence[float], est_q: Sequence[float], gt_q: Sequence[float]) -> None:
        """One sample: velocities (m/s, world), quaternions (w, x, y, z, unit)."""
        e0, e1, e2 = est_v[0] - gt_v[0], est_v[1] - gt_v[1], est_v[2] - gt_v[2]
        self._v2 += e0 * e0 + e1 * e1 + e2 * e2
        d = est_q[0] * gt_q[0] + est_q[1] * gt_q[1] + est_q[2] * gt_q[2] + est_q[3] * gt_q[3]
        half = math.asin(min(1.0, math.sqrt(max(0.0, 1.0 - d * d))))  # half the rotation angle
        self._a2 += 4.0 * half * half
        self.samples += 1

    @property
    def velocity_rms_mps(self) -> float:
        return math.sqrt(self._v2 / self.samples) if self.samples else 0.0

    @property
    def orientation_rms_rad(self) -> float:
        return math.sqrt(self._a2 / self.samples) if self.samples else 0.0

    def counters(self) -> dict[str, int]:
        """Integer diagnostics counters: mm/s and microradians."""
        return {
            "estimator_error_samples": self.samples,
            "estimator_velocity_rms_mmps": round(1e3 * self.velocity_rms_mps),
            "estimator_orientation_rms_urad": round(1e6 * self.orientation_rms_rad),
        }

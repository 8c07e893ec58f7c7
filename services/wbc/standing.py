"""Standing controller: joint PD about the ``stand`` pose plus contact-consistent gravity compensation.

docs/WALKING.md sec. 6 ("Standing"): joint PD alone lets the robot sag and fall forward; what stands is
PD plus a gravity feedforward in which the floating base's gravity wrench is carried by the two
feet. With both soles on the ground the static balance is

    g(q) = S^T tau + J_l^T f_l + J_r^T f_r        (g: generalized gravity, f: 6-D sole wrenches)

The 6 floating-base rows fix the wrenches only up to the internal forces between the feet; we pick
the weighted least-norm solution (sole moments weighted more than forces, so the load is shared by
normal forces and the centres of pressure stay near the sole centres) and read the joint torques
off the remaining rows: tau_ff = g_j - J_l,j^T f_l - J_r,j^T f_r.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin

import robot_model as rm

#: Default PD gains in JOINT_NAMES order per leg / per arm (Nm/rad, Nms/rad).
_LEG_KP = (400.0, 300.0, 400.0, 400.0, 120.0, 40.0)
_LEG_KD = (10.0, 8.0, 10.0, 10.0, 4.0, 2.0)
_ARM_KP = (100.0, 100.0, 60.0, 60.0)
_ARM_KD = (5.0, 5.0, 3.0, 3.0)


@dataclass
class StandingConfig:
    kp: tuple[float, ...] = _LEG_KP * 2 + _ARM_KP * 2
    kd: tuple[float, ...] = _LEG_KD * 2 + _ARM_KD * 2
    q_des: tuple[float, ...] = field(default_factory=lambda: rm.STAND_JOINT_Q)
    #: relative cost of sole moments vs forces in the wrench split (1/m^2 scale)
    moment_weight: float = 10.0


class StandingController:
    """Holds the nominal stand. ``configure()`` allocates; ``step()`` allocates nothing."""

    def __init__(self, config: StandingConfig | None = None) -> None:
        self.config = config or StandingConfig()
        self._configured = False

    def configure(self) -> None:
        cfg = self.config
        self.model = rm.load_pinocchio()
        self.data = self.model.createData()
        nv, nj = self.model.nv, rm.NUM_JOINTS
        self.kp = np.asarray(cfg.kp, dtype=float)
        self.kd = np.asarray(cfg.kd, dtype=float)
        self.q_des = np.asarray(cfg.q_des, dtype=float)
        self.tau_limit = np.asarray(rm.TORQUE_LIMITS_NM)
        self.foot_frame_ids = tuple(self.model.getFrameId(f) for f in rm.FOOT_FRAMES)
        self.q = pin.neutral(self.model)
        self.v = np.zeros(nv)
        self.jac = np.zeros((2, 6, nv))
        self.a_base = np.zeros((6, 12))  # base rows of [J_l^T J_r^T]
        w = np.ones(12)
        w[3:6] = w[9:12] = cfg.moment_weight
        self.w_inv = 1.0 / w
        self.wrench = np.zeros(12)
        self.torques = np.zeros(nj)
        self._configured = True

    def feedforward(self, q_pin: np.ndarray) -> np.ndarray:
        """Gravity torques (joint part) with the base wrench split across both feet (module doc)."""
        model, data = self.model, self.data
        g = pin.computeGeneralizedGravity(model, data, q_pin)
        pin.computeJointJacobians(model, data, q_pin)
        pin.updateFramePlacements(model, data)
        for k, fid in enumerate(self.foot_frame_ids):
            self.jac[k] = pin.getFrameJacobian(model, data, fid, pin.LOCAL_WORLD_ALIGNED)
            self.a_base[:, 6 * k : 6 * k + 6] = self.jac[k, :, :6].T
        # weighted least-norm f: min f' W f  s.t.  A f = g_base  ->  f = W^-1 A' (A W^-1 A')^-1 g_base
        aw = self.a_base * self.w_inv
        self.wrench[:] = aw.T @ np.linalg.solve(aw @ self.a_base.T, g[:6])
        return g[6:] - self.jac[0, :, 6:].T @ self.wrench[:6] - self.jac[1, :, 6:].T @ self.wrench[6:]

    def step(
        self,
        q_joint: np.ndarray,
        dq_joint: np.ndarray,
        base_pos: np.ndarray,
        base_quat_wxyz: np.ndarray,
        base_linvel_world: np.ndarray,
        base_angvel_body: np.ndarray,
    ) -> np.ndarray:
        """Joint torques (Nm, JOINT_NAMES order, within limits); the returned array is reused."""
        if not self._configured:
            raise RuntimeError("StandingController.configure() must be called before step()")
        rm.state_to_pin(
            base_pos, base_quat_wxyz, base_linvel_world, base_angvel_body, q_joint, dq_joint, self.q, self.v
        )
        tau_ff = self.feedforward(self.q)
        np.subtract(self.q_des, q_joint, out=self.torques)
        self.torques *= self.kp
        self.torques -= self.kd * dq_joint
        self.torques += tau_ff
        np.clip(self.torques, -self.tau_limit, self.tau_limit, out=self.torques)
        return self.torques

"""Per-tick Pinocchio quantities the walking controller needs, for the current state (q, v) in
Pinocchio's convention (robot_model conversion).

``update(q, v)``: mass matrix, nonlinear effects, (optionally) the Coriolis matrix, CoM with its
Jacobian and drift, centroidal momentum, pelvis and sole poses. ``prepare_feet(stance, swing)``:
the sole Jacobians and drifts (Jdot v: Pinocchio's classical acceleration at zero joint
acceleration) only for what this tick uses: LOCAL (sole frame, contact
wrenches) for the stance soles, LOCAL_WORLD_ALIGNED (swing task) for the swing sole.

Cost matters more than elegance here: on the slow machines of this kind every Python-level call
costs 2-4 us whatever its size, so this module makes as few as it can (one computeAllTerms, one
forward pass with zero acceleration, the Jacobians actually used) and reads Pinocchio's arrays in
place (views valid until the next ``update``) instead of copying them.
"""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin

import robot_model as rm


def yaw_of(rotation: np.ndarray) -> float:
    """Heading (rad) of a rotation matrix: the angle of its x axis in the world xy plane."""
    return math.atan2(rotation[1, 0], rotation[0, 0])


class RobotDynamics:
    def __init__(self, coriolis: bool = False) -> None:
        """``coriolis``: also compute the Coriolis matrix C(q, v) (``computeCoriolisMatrix``) each update."""
        self.model = rm.load_pinocchio()
        self.data = self.model.createData()
        self.mass = float(pin.computeTotalMass(self.model))
        self.with_coriolis = coriolis
        nv = self.model.nv
        self.nv = nv
        self.q = pin.neutral(self.model)
        self.v = np.zeros(nv)
        self._a0 = np.zeros(nv)
        self.foot_frame_ids = tuple(self.model.getFrameId(f) for f in rm.FOOT_FRAMES)
        self.foot_pos = np.zeros((2, 3))
        self.foot_rot = np.zeros((2, 3, 3))
        self.foot_vel_world = np.zeros((2, 6))  # linear, angular; world axes; swing foot only (prepare_feet)
        self.J_foot_local = np.zeros((2, 6, nv))
        self.J_foot_world = np.zeros((2, 6, nv))
        self.drift_foot_local = np.zeros((2, 6))
        self.drift_foot_world = np.zeros((2, 6))
        self._l_point = np.zeros(3)
        # Pinocchio 4.1 fills the whole of data.M; older versions only its upper triangle.
        # Check once, on a generic state, and mirror per tick only if needed.
        q0 = pin.randomConfiguration(self.model, -np.ones(self.model.nq), np.ones(self.model.nq))
        pin.crba(self.model, self.data, q0)
        self._mirror = not np.allclose(self.data.M, self.data.M.T)
        self._lower = np.tril_indices(nv, -1)
        self.update(self.q, self.v)

    def update(self, q: np.ndarray, v: np.ndarray) -> None:
        model, data = self.model, self.data
        self.q, self.v = q, v  # the caller's buffers, read in place this tick
        pin.computeAllTerms(model, data, q, v)  # M, nle, joint Jacobians, com, Jcom, hg
        # forward pass with zero acceleration: data.a becomes the drift (Jdot v) the frame
        # accelerations read, and acom the CoM drift; it also refreshes com and vcom
        pin.centerOfMass(model, data, q, v, self._a0)
        pin.updateFramePlacements(model, data)
        if self.with_coriolis:
            pin.computeCoriolisMatrix(model, data, q, v)
            self.C = data.C
        M = data.M
        if self._mirror:
            M[self._lower] = M.T[self._lower]
        self.M = M
        self.h = data.nle
        self.J_com = data.Jcom
        self.com = data.com[0]
        self.com_vel = data.vcom[0]
        self.com_drift = data.acom[0]
        self.angular_momentum_com = data.hg.angular  # world axes, about the CoM
        self.pelvis_rotation = data.oMi[1].rotation
        self.pelvis_angvel_body = v[3:6]
        for k, fid in enumerate(self.foot_frame_ids):
            placement = data.oMf[fid]
            self.foot_pos[k] = placement.translation
            self.foot_rot[k] = placement.rotation

    def prepare_feet(self, stance_feet: tuple[int, ...], swing_foot: int | None) -> None:
        """Sole Jacobians and drifts for this tick: LOCAL for the stance soles, world-aligned
        (with its velocity) for the swing sole."""
        model, data = self.model, self.data
        for k in stance_feet:
            fid = self.foot_frame_ids[k]
            self.J_foot_local[k] = pin.getFrameJacobian(model, data, fid, pin.LOCAL)
            self.drift_foot_local[k] = pin.getFrameClassicalAcceleration(model, data, fid, pin.LOCAL).vector
        if swing_foot is not None:
            fid = self.foot_frame_ids[swing_foot]
            J = self.J_foot_world[swing_foot]
            J[:] = pin.getFrameJacobian(model, data, fid, pin.LOCAL_WORLD_ALIGNED)
            self.drift_foot_world[swing_foot] = pin.getFrameClassicalAcceleration(
                model, data, fid, pin.LOCAL_WORLD_ALIGNED
            ).vector
            np.matmul(J, self.v, out=self.foot_vel_world[swing_foot])

    def foot_velocity_world(self, foot: int) -> np.ndarray:
        """A sole's [linear; angular] velocity in world axes (one Pinocchio call; returns a new array)."""
        fid = self.foot_frame_ids[foot]
        return pin.getFrameVelocity(self.model, self.data, fid, pin.LOCAL_WORLD_ALIGNED).vector

    def angular_momentum_about(self, point: np.ndarray) -> np.ndarray:
        """Whole-body angular momentum about a world point: L = L_com + m (c - p) x v_c (docs/WALKING.md sec. 1)."""
        r0, r1, r2 = self.com[0] - point[0], self.com[1] - point[1], self.com[2] - point[2]
        v0, v1, v2 = self.com_vel
        m = self.mass
        out = self._l_point
        L = self.angular_momentum_com
        out[0] = L[0] + m * (r1 * v2 - r2 * v1)  # explicit cross: np.cross costs ~40 us
        out[1] = L[1] + m * (r2 * v0 - r0 * v2)
        out[2] = L[2] + m * (r0 * v1 - r1 * v0)
        return out

"""The whole-body QP's solution is consistent with the rigid-body dynamics and its constraints."""

from __future__ import annotations

import dataclasses

import mujoco
import numpy as np

import robot_model as rm
from services.wbc.config import WalkingConfig
from services.wbc.controller import WalkingController
from services.wbc.lockstep import LockstepSim, walking_tick

QP = dataclasses.replace(WalkingConfig(), controller="qp")


def test_double_support_solution_satisfies_dynamics_and_contact_limits():
    cfg = QP
    sim = LockstepSim()
    ctrl = WalkingController(cfg)
    ctrl.configure()
    tau = walking_tick(ctrl, sim).copy()
    qp, dyn = ctrl.qp, ctrl.dyn
    assert qp.failures == 0
    # M qdd + h = S' tau + sum J_c' w  (all rows, Pinocchio coordinates)
    rhs = np.zeros(dyn.nv)
    rhs[6:] = tau
    for foot in (0, 1):
        rhs += dyn.J_foot_local[foot].T @ qp.wrenches[foot]
    np.testing.assert_allclose(dyn.M @ qp.qdd + dyn.h, rhs, atol=1e-4)
    # the feet do not accelerate: J qdd + Jdot v = -k J v (v = 0 here)
    for foot in (0, 1):
        np.testing.assert_allclose(dyn.J_foot_local[foot] @ qp.qdd + dyn.drift_foot_local[foot], 0.0, atol=1e-5)
    weight = 9.81 * dyn.mass
    fz = qp.wrenches[:, 2]
    assert np.all(fz >= cfg.qp.min_normal_force_n - 1e-6)
    # Newton: the total normal force carries the weight plus the planned CoM acceleration
    com_acc_z = float(dyn.J_com[2] @ qp.qdd + dyn.com_drift[2])
    assert abs(fz.sum() - dyn.mass * (9.81 + com_acc_z)) < 1e-3 * weight
    mu = cfg.qp.friction_coefficient
    assert np.all(np.abs(qp.wrenches[:, 0:2]) <= mu * fz[:, None] + 1e-6)
    assert np.all(np.abs(qp.wrenches[:, 3]) <= cfg.qp.cop_half_width_stand_m * fz + 1e-6)
    assert np.all(np.abs(qp.wrenches[:, 4]) <= cfg.qp.cop_half_length_stand_m * fz + 1e-6)
    assert np.all(np.abs(tau) <= np.asarray(rm.TORQUE_LIMITS_NM) + 1e-9)


def test_predicted_joint_acceleration_matches_mujoco():
    """Applying the QP torques in MuJoCo gives (nearly) the accelerations the QP planned."""
    sim = LockstepSim()
    ctrl = WalkingController(QP)
    ctrl.configure()
    for _ in range(200):  # settle the contacts
        sim.step(walking_tick(ctrl, sim))
    tau = walking_tick(ctrl, sim)
    sim.data.ctrl[:] = tau
    mujoco.mj_forward(sim.model, sim.data)
    qacc_joints = sim.data.qacc[6:]
    assert np.max(np.abs(qacc_joints - ctrl.qp.qdd[6:])) < 2.0  # rad/s^2, soft contact vs pinned model


def test_step_returns_preallocated_torques_and_requires_configure():
    ctrl = WalkingController(QP)
    sim = LockstepSim()
    try:
        walking_tick(ctrl, sim)
    except RuntimeError:
        pass
    else:
        raise AssertionError("step() before configure() must raise")
    ctrl.configure()
    a = walking_tick(ctrl, sim)
    b = walking_tick(ctrl, sim)
    assert a is b and a.shape == (rm.NUM_JOINTS,)
    assert ctrl.status.stance_foot == -1 and ctrl.status.mode == 0

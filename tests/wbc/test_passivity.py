"""The passivity-based law: the model property it rests on, and torques consistent with the dynamics.

- Skew symmetry: with C from Pinocchio's ``computeCoriolisMatrix`` (Christoffel symbols),
  x' (Mdot - 2C) x = 0 for every x; Mdot is taken by central differences of M along v.
- The law's torques, with the stance wrench it computed, satisfy every row of the rigid-body
  dynamics at the reference acceleration it planned, and the wrench stays inside the contact bounds.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pinocchio as pin
import pytest

import robot_model as rm
from services.wbc.config import WalkingConfig
from services.wbc.controller import WalkingController
from services.wbc.lockstep import LockstepSim, walking_tick
from services.wbc.passivity import PassivityWBC

PASSIVITY = dataclasses.replace(WalkingConfig(), controller="passivity")


def _mass_matrix(model: pin.Model, data: pin.Data, q: np.ndarray) -> np.ndarray:
    return pin.crba(model, data, q).copy()


@pytest.mark.parametrize("seed", range(5))
def test_mdot_minus_2c_is_skew_symmetric(seed: int):
    model = rm.load_pinocchio()
    data = model.createData()
    rng = np.random.default_rng(seed)
    q = pin.randomConfiguration(model, -np.ones(model.nq), np.ones(model.nq))
    v = rng.normal(size=model.nv)
    C = pin.computeCoriolisMatrix(model, data, q, v).copy()
    eps = 1e-6
    m_plus = _mass_matrix(model, data, pin.integrate(model, q, eps * v))
    m_minus = _mass_matrix(model, data, pin.integrate(model, q, -eps * v))
    m_dot = (m_plus - m_minus) / (2 * eps)
    N = m_dot - 2 * C
    scale = np.abs(m_dot).max() + np.abs(C).max()
    np.testing.assert_allclose(N + N.T, 0.0, atol=1e-6 * scale)
    for _ in range(10):
        x = rng.normal(size=model.nv)
        assert abs(x @ N @ x) < 1e-6 * scale * (x @ x)
    # C v is the velocity-product part of the dynamics: C v + g = nle
    g = pin.computeGeneralizedGravity(model, data, q)
    np.testing.assert_allclose(C @ v + g, pin.nonLinearEffects(model, data, q, v), atol=1e-8 * scale)


def _walk_until_single_support(ctrl: WalkingController, sim: LockstepSim, seconds: float = 1.6) -> None:
    last = -1
    for _ in range(int(seconds / sim.control_dt)):
        if sim.time > 0.3 and ctrl.status.step_count != last:
            ctrl.set_step_command(0.4, 0.0)
            last = ctrl.status.step_count
        sim.step(walking_tick(ctrl, sim))
    assert ctrl.status.mode == 1, "not walking"


@pytest.mark.parametrize("walking", [False, True], ids=["double_support", "single_support"])
def test_torques_satisfy_the_constrained_dynamics_and_contact_bounds(walking: bool):
    sim = LockstepSim()
    ctrl = WalkingController(PASSIVITY)
    ctrl.configure()
    law = ctrl.law
    assert isinstance(law, PassivityWBC)
    if walking:
        _walk_until_single_support(ctrl, sim)
    tau = walking_tick(ctrl, sim).copy()
    dyn = ctrl.dyn
    stance = (ctrl.gait.stance,) if walking else (0, 1)
    # M vd_r + C v_r + g - K_D s = S' tau + sum J_c' w, every row (law torques before blending/clipping)
    lay = law.layouts[len(stance)]  # its first 6 * len(stance) rows: the stance soles' LOCAL Jacobians
    rhs = np.zeros(dyn.nv)
    rhs[6:] = law.torques
    for k, foot in enumerate(stance):
        rhs += lay.A[6 * k : 6 * k + 6].T @ law.wrenches[foot]
    assert np.all(np.abs(law.torques) < np.asarray(rm.TORQUE_LIMITS_NM)), "saturated: the check below would not hold"
    np.testing.assert_allclose(rhs, law.Q, atol=1e-6 * np.abs(law.Q).max())
    # the planned acceleration keeps the stance soles still: J vd_r + Jdot v = -k J v
    k = PASSIVITY.passivity.contact_velocity_damping
    for k_row in range(len(stance)):
        rows = slice(6 * k_row, 6 * k_row + 6)
        J = lay.A[rows]
        np.testing.assert_allclose(J @ law.vd_r + lay.DRIFT[rows], -k * (J @ dyn.v), atol=1e-6)
    assert np.all(np.abs(tau) <= np.asarray(rm.TORQUE_LIMITS_NM) + 1e-9)
    for foot in stance:
        w = law.wrenches[foot]
        assert w[2] > 0.0, "a stance sole pulls on the ground"
        if walking:
            cfg = PASSIVITY.passivity
            assert abs(w[3]) <= cfg.cop_half_width_m * w[2] * (1 + 1e-6) + 1e-9
            assert abs(w[4]) <= cfg.cop_half_length_m * w[2] * (1 + 1e-6) + 1e-9
            assert abs(w[5]) <= cfg.yaw_moment_ratio * w[2] * (1 + 1e-6) + 1e-6
            assert max(abs(w[0]), abs(w[1])) <= cfg.friction_coefficient * w[2] * (1 + 1e-6) + 1e-6


def test_controller_setting_selects_the_law_and_rejects_unknown_names():
    from shared.config import ConfigError, from_dict

    ctrl = WalkingController(PASSIVITY)
    ctrl.configure()
    assert isinstance(ctrl.law, PassivityWBC) and ctrl.qp is None
    qp = WalkingController(dataclasses.replace(WalkingConfig(), controller="qp"))
    qp.configure()
    assert qp.qp is not None
    with pytest.raises(ConfigError, match="walking.controller"):
        from_dict({"controller": "pid"}, WalkingConfig)


def test_kernel_rotation_error_matches_pinocchio_log3():
    from services.wbc import passivity_kernel as kernel

    rng = np.random.default_rng(3)
    out = np.zeros(3)
    for _ in range(50):
        R = pin.exp3(rng.normal(size=3) * 0.8)
        yaw = float(rng.uniform(-3, 3))
        Rz = pin.exp3(np.array([0.0, 0.0, yaw]))
        kernel.log3_err(R, yaw, out, 0)
        np.testing.assert_allclose(out, pin.log3(R @ Rz.T), atol=1e-9)


def test_saturating_ticks_are_re_solved_by_the_qp():
    """A tick on which the closed form saturates qp_fallback_saturated_joints joints is solved by
    the QP instead (its torques are the ones applied); with 0 there is no fallback."""
    cfg = dataclasses.replace(
        PASSIVITY, passivity=dataclasses.replace(PASSIVITY.passivity, qp_fallback_saturated_joints=1)
    )
    sim = LockstepSim()
    ctrl = WalkingController(cfg)
    ctrl.configure()
    last = -1
    for _ in range(int(4.0 / sim.control_dt)):
        if sim.time > 0.3 and ctrl.status.step_count != last:
            ctrl.set_step_command(0.6, 0.0)
            last = ctrl.status.step_count
        t = sim.time
        tau = walking_tick(ctrl, sim)
        if ctrl._applied_law is not ctrl.law and ctrl.gait.blend_weight(t) >= 1.0:
            np.testing.assert_array_equal(tau, ctrl._fallback.qp.torques)  # the QP's, not the clipped closed form
        sim.step(tau)
        assert not sim.fall_status().fallen
    assert ctrl.fallback_ticks > 0 and ctrl.status.law_fallbacks == ctrl.fallback_ticks
    off = dataclasses.replace(
        PASSIVITY, passivity=dataclasses.replace(PASSIVITY.passivity, qp_fallback_saturated_joints=0)
    )
    c2 = WalkingController(off)
    c2.configure()
    assert c2._fallback is None

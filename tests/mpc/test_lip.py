"""The heading-LIP step model (paper eqs. (3)-(4)) against the continuous LIP."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from services.mpc.config import load_mpc_config
from services.mpc.lip import LipModel
from services.mpc.lip_sim import LipWalker
from shared.limits import load_limits

LIMITS = load_limits()
CFG = load_mpc_config()
MODEL = LipModel(LIMITS.lip_com_height_m, LIMITS.step_time_s, CFG.gravity_mps2)


def _integrate_stance(c0: float, v0: float, t: float) -> tuple[float, float]:
    """Numerically integrate c_ddot = (g/H) c over one stance (the continuous LIP)."""
    w2 = CFG.gravity_mps2 / LIMITS.lip_com_height_m
    sol = solve_ivp(lambda _t, s: [s[1], w2 * s[0]], (0.0, t), [c0, v0], rtol=1e-11, atol=1e-12)
    return float(sol.y[0, -1]), float(sol.y[1, -1])


def test_omega_from_shared_lip_height() -> None:
    # one H for the MPC's LIP and the WBC's ALIP (shared/limits.toml)
    assert LIMITS.lip_com_height_m == pytest.approx(0.85)
    assert MODEL.omega == pytest.approx(math.sqrt(9.81 / 0.85))


@pytest.mark.parametrize("v0, p", [(0.0, 0.0), (0.5, 0.1), (1.0, 0.176), (0.8, -0.1), (-0.1, 0.2), (0.3, 0.4)])
def test_step_matches_integrated_lip(v0: float, p: float) -> None:
    travel, v_end, c_end = MODEL.step_sagittal(v0, p)
    c_num, v_num = _integrate_stance(-p, v0, LIMITS.step_time_s)
    assert c_end == pytest.approx(c_num, abs=1e-8)
    assert v_end == pytest.approx(v_num, abs=1e-8)
    assert travel == pytest.approx(c_num + p, abs=1e-8)


def test_propagate_matches_closed_form_inside_a_step() -> None:
    for t in (0.05, 0.1, 0.23, 0.4):
        c, v = MODEL.propagate(-0.12, 0.7, t)
        c_num, v_num = _integrate_stance(-0.12, 0.7, t)
        assert (c, v) == pytest.approx((c_num, v_num), abs=1e-8)


def test_periodic_gait_is_a_fixed_point() -> None:
    for v in (0.2, 0.6, 1.0):
        p = MODEL.periodic_foot_x(v)
        travel, v_end, c_end = MODEL.step_sagittal(v, p)
        assert v_end == pytest.approx(v, abs=1e-12)
        assert c_end == pytest.approx(p, abs=1e-12)  # symmetric: -p -> +p
        assert travel / LIMITS.step_time_s * MODEL.touchdown_to_mean_speed == pytest.approx(v, rel=1e-9)


def test_rollout_matches_stepwise_and_a_piecewise_continuous_simulation() -> None:
    """Eq. (4) global update vs integrating each stance along its heading line."""
    rng = np.random.default_rng(3)
    n = LIMITS.horizon_steps
    p = rng.uniform(0.0, 0.2, n)
    dth = rng.uniform(-LIMITS.dtheta_max_rad, LIMITS.dtheta_max_rad, n)
    s0 = np.array([1.0, -2.0, 0.3, 0.6])
    roll = MODEL.rollout(s0, p, dth)
    state = s0.copy()
    xy, theta, v = s0[:2].copy(), s0[2], s0[3]
    for k in range(n):
        state = MODEL.step(state, p[k], dth[k])
        np.testing.assert_allclose(roll[k + 1], state, atol=1e-12)
        theta += dth[k]  # new stance foot yawed, placed p ahead of the CoM
        foot = xy + p[k] * np.array([math.cos(theta), math.sin(theta)])
        c_end, v = _integrate_stance(-p[k], v, LIMITS.step_time_s)
        xy = foot + c_end * np.array([math.cos(theta), math.sin(theta)])
        np.testing.assert_allclose(roll[k + 1], [xy[0], xy[1], theta, v], atol=1e-8)


def test_walker_follows_the_model_between_and_at_touchdowns() -> None:
    """The evaluation plant is the model: CoM at touchdowns equals the discrete rollout."""
    walker = LipWalker(MODEL, 0.0, 0.0, 0.0, 0.5)
    s0 = walker.state()
    assert s0.step_phase == 0.0 and s0.com_rel_stance_m == pytest.approx(-MODEL.periodic_foot_x(0.5))
    walker.advance(0.2, None)
    mid = walker.state()
    c, v = _integrate_stance(s0.com_rel_stance_m, 0.5, 0.2)
    assert (mid.com_rel_stance_m, mid.v_sag_mps) == pytest.approx((c, v), abs=1e-8)
    assert mid.x_m == pytest.approx(c - s0.com_rel_stance_m, abs=1e-8)

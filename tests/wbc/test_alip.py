"""ALIP placement (docs/WALKING.md sec. 1) against closed-form properties of the LIP."""

from __future__ import annotations

import math

import pytest

from services.wbc.alip import AlipPlanner, StepSpeedIntegrator, average_speed_factor
from services.wbc.config import AlipConfig

M, T, W = 48.0, 0.4, 0.4


def _planner(width: float = W) -> AlipPlanner:
    return AlipPlanner(AlipConfig(com_height_m=0.95), M, T, width)


def test_average_speed_factor_is_1p134_for_h_0p95_t_0p4():
    lam = math.sqrt(9.81 / 0.95)
    assert average_speed_factor(lam, T) == pytest.approx(1.134, abs=2e-3)


def test_lateral_momentum_for_w_0p4_is_about_16p6():
    p = _planner()
    _, lx_left = p.desired_momentum(0.0, 0.0, stance_is_left=True)
    _, lx_right = p.desired_momentum(0.0, 0.0, stance_is_left=False)
    assert lx_left == pytest.approx(-16.6, abs=0.3)
    assert lx_right == pytest.approx(16.6, abs=0.3)


def test_in_place_periodic_orbit_steps_exactly_w():
    """On the periodic in-place gait, the planned step is W laterally and 0 sagittally, every tick."""
    p = _planner()
    lam, mhl = p.lam, p.mhl
    # left stance starts with the CoM W/2 right of the foot, moving left: Lx = -m H vy = -|Lx_des|
    # (the end-of-step momentum of the previous, right-stance step). Propagate along the orbit.
    yc0 = -W / 2
    lx0 = -p.lx_width
    for s in (0.0, 0.3, 0.7):
        tr = (1 - s) * T
        ts = s * T
        yc = math.cosh(lam * ts) * yc0 - math.sinh(lam * ts) * lx0 / mhl
        lx = -mhl * math.sinh(lam * ts) * yc0 + math.cosh(lam * ts) * lx0
        out = p.plan(0.0, yc, lx, 0.0, tr, 0.0, 0.0, stance_is_left=True)
        assert out.step_x == pytest.approx(0.0, abs=1e-9)
        assert out.step_y == pytest.approx(-W, abs=1e-6)
        assert out.lx_end == pytest.approx(p.lx_width, rel=1e-6)


def test_sagittal_speed_command_gives_forward_step_and_clamps():
    p = _planner()
    v = 0.5
    ly = M * 0.95 * v  # moving at 0.5 m/s over the foot
    out = p.plan(0.0, -W / 2, 0.0, ly, 0.2, v, 0.0, stance_is_left=True)
    assert 0.05 < out.step_x < p.config.max_step_x_m
    out = p.plan(0.0, -W / 2, 0.0, 10 * ly, 0.2, v, 0.0, stance_is_left=True)
    assert out.step_x == p.config.max_step_x_m
    # a left stance never places the right foot left of min width (no leg crossing)
    out = p.plan(0.0, +0.3, -30.0, 0.0, 0.2, 0.0, 0.0, stance_is_left=True)
    assert out.step_y == -p.config.min_step_y_m


def test_speed_integrator_gain_and_clamp():
    integ = StepSpeedIntegrator(0.3, 0.3)
    assert integ.update(0.6, 0.5) == pytest.approx(0.03)
    for _ in range(100):
        integ.update(1.0, 0.0)
    assert integ.correction_mps == pytest.approx(0.3)
    integ.reset()
    assert integ.correction_mps == 0.0


def test_two_step_error_is_zero_on_the_orbit_and_prefers_retiming_when_clamped():
    p = _planner()
    # on the periodic in-place orbit nothing is clamped: zero error for the nominal remaining time
    assert p.two_step_error(0.0, -W / 2, -p.lx_width, 0.0, T, True, 0.0) < 1e-9
    # a lateral push towards the stance (left) side: CoM moving left fast over the left foot.
    # The right swing foot cannot cross, so the nominal timing leaves an L error that some other
    # step time reduces.
    yc, lx = -0.05, -40.0
    nominal = p.two_step_error(0.0, yc, lx, 0.0, 0.2, True, 0.0)
    best = min(p.two_step_error(0.0, yc, lx, 0.0, tr, True, 0.0) for tr in (0.05, 0.1, 0.15, 0.25, 0.3))
    assert nominal > 1.0
    assert best < nominal

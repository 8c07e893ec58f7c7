"""Swing reference and gait switching rules."""

from __future__ import annotations

import numpy as np
import pytest

from services.wbc.config import GaitConfig, SwingConfig, TouchdownConfig
from services.wbc.gait import LEFT, RIGHT, GaitMode, GaitScheduler
from services.wbc.swing import SwingTrajectory


def test_swing_endpoints_clearance_and_zero_velocity():
    cfg = SwingConfig(clearance_m=0.08, end_height_m=-0.002, xy_blend_end_phase=0.9)
    sw = SwingTrajectory(cfg)
    sw.reset(np.array([0.0, 0.1, 0.0]), 0.0)
    target = np.array([0.3, 0.12])
    sw.evaluate(0.0, target, 0.0, 0.2, 2.5)
    np.testing.assert_allclose(sw.pos, (0.0, 0.1, 0.0), atol=1e-12)
    np.testing.assert_allclose(sw.vel, 0.0, atol=1e-12)
    sw.evaluate(0.5, target, 0.0, 0.2, 2.5)
    assert sw.pos[2] == pytest.approx(0.08 - 0.001, abs=1e-9)  # bump peak (+ half the end offset)
    sw.evaluate(0.9, target, 0.0, 0.2, 2.5)
    np.testing.assert_allclose(sw.pos[:2], target, atol=1e-12)  # horizontal blend done at s = 0.9
    np.testing.assert_allclose(sw.vel[:2], 0.0, atol=1e-12)
    assert sw.yaw == pytest.approx(0.2)
    sw.evaluate(1.0, target, 0.0, 0.2, 2.5)
    assert sw.pos[2] == pytest.approx(-0.002)  # ends 2 mm below the ground
    assert abs(sw.vel[2]) < 1e-9


def test_swing_velocity_is_derivative_of_position():
    sw = SwingTrajectory(SwingConfig())
    sw.reset(np.array([0.0, 0.0, 0.01]), 0.0)
    target, T, ds = np.array([0.25, -0.1]), 0.4, 1e-6
    for s in (0.1, 0.3, 0.6, 0.85):
        sw.evaluate(s + ds, target, 0.0, 0.3, 1 / T)
        p1, y1 = sw.pos.copy(), sw.yaw
        sw.evaluate(s - ds, target, 0.0, 0.3, 1 / T)
        p0, y0 = sw.pos.copy(), sw.yaw
        sw.evaluate(s, target, 0.0, 0.3, 1 / T)
        np.testing.assert_allclose(sw.vel, (p1 - p0) / (2 * ds * T), rtol=1e-5, atol=1e-6)
        assert sw.yaw_rate == pytest.approx((y1 - y0) / (2 * ds * T), rel=1e-5, abs=1e-6)


def test_touchdown_needs_phase_guard_and_force_or_full_phase():
    force = TouchdownConfig(mode="force")  # the force rule (the kinematic one: tests/wbc/test_touchdown.py)
    cfg = GaitConfig(
        step_time_s=0.4, min_switch_phase=0.5, touchdown_force_n=40.0, first_step_fraction=0.5, touchdown=force
    )
    g = GaitScheduler(cfg)
    assert g.mode == GaitMode.STAND
    g.start_walking(0.0, RIGHT)
    assert g.swing == LEFT
    g.update_phase(0.1)  # first step is half long: s = 0.5 here
    assert g.phase == pytest.approx(0.5)
    g.update_phase(0.04)
    assert not g.touchdown(np.array([300.0, 0.0]))  # loaded swing foot early in the step: no switch
    g.update_phase(0.12)
    assert not g.touchdown(np.array([30.0, 400.0]))
    assert g.touchdown(np.array([41.0, 400.0]))
    g.switch(0.12)
    assert g.stance == LEFT and g.step_count == 1
    g.update_phase(0.12 + 0.401)
    assert g.touchdown(np.array([0.0, 0.0]))  # forced at s >= 1
    assert g.blend_weight(0.12) == 0.0
    assert g.blend_weight(0.12 + 0.5 * cfg.torque_blend_s) == pytest.approx(0.5)
    assert g.blend_weight(0.12 + 1.01 * cfg.torque_blend_s) == 1.0


def test_retime_step_keeps_phase_continuous():
    g = GaitScheduler(GaitConfig(step_time_s=0.4, first_step_fraction=1.0))
    g.start_walking(0.0, LEFT)
    s_before = g.update_phase(0.1)
    assert g.remaining_s == pytest.approx(0.3)
    assert g.retime_step(0.1, 0.15)
    assert g.update_phase(0.1) == pytest.approx(s_before)
    assert g.update_phase(0.25) == pytest.approx(1.0)
    assert g.step_duration_s == pytest.approx(0.25)
    assert g.retime_step(0.2, 0.2)  # lengthening works the same way
    assert g.update_phase(0.4) == pytest.approx(1.0)

"""The speed envelope: step-to-step command limits, the joint-speed guard, and 1.4 m/s from a stand.

The long walks run with the sim's hardware model on (friction, torque-speed limit, latency,
noise: robot_model/hardware.py), the conditions the demo and the evaluation walk in.
"""

from __future__ import annotations

import numpy as np
import pytest

import robot_model as rm
from robot_model.hardware import HardwareConfig
from services.wbc import scenarios as sc
from services.wbc.config import JointLimitConfig, WalkingConfig
from services.wbc.controller import WalkingController
from services.wbc.joint_limits import JointSpeedGuard
from services.wbc.lockstep import LockstepSim, walking_tick
from tests.wbc.helpers import assert_not_fallen, assert_standing

CFG = WalkingConfig()
A = CFG.alip


@pytest.fixture()
def ctrl() -> WalkingController:
    return WalkingController(CFG)  # limit_speed_change needs no configure()


def test_speeding_up_is_limited_per_step_and_more_so_when_fast(ctrl: WalkingController):
    assert ctrl.limit_speed_change(0.0, 1.4) == pytest.approx(A.max_speed_change_mps)
    assert ctrl.limit_speed_change(0.5, 0.6) == pytest.approx(0.6)  # within the limit: unchanged
    # crossing fast_from: the part below it at the full rate, at least the fast rate
    assert ctrl.limit_speed_change(0.9, 1.4) == pytest.approx(A.fast_from_mps)
    assert ctrl.limit_speed_change(1.0, 1.4) == pytest.approx(1.0 + A.fast_speed_change_mps)
    assert ctrl.limit_speed_change(1.3, 1.4) == pytest.approx(1.3 + A.fast_speed_change_mps)
    # backwards is a speed-up too
    assert ctrl.limit_speed_change(0.0, -0.5) == pytest.approx(-A.max_speed_change_mps)


def test_slowing_down_is_limited_by_the_drop_rate_only(ctrl: WalkingController):
    assert ctrl.limit_speed_change(1.4, 0.0) == pytest.approx(1.4 - A.max_speed_drop_mps)
    assert ctrl.limit_speed_change(0.3, 0.0) == pytest.approx(0.0)
    # a reversal goes through the drop limit: from 0.2 forward to 0.3 backward
    assert ctrl.limit_speed_change(0.2, -0.3) == pytest.approx(0.2 - A.max_speed_drop_mps)


def test_cut_commands_are_counted_and_the_ramp_is_what_the_steps_get():
    sim = LockstepSim()
    c = WalkingController(CFG)
    c.configure()
    last, applied = -1, []
    while c.status.step_count < 5:
        if sim.time > 0.3 and c.status.step_count != last:
            last = c.status.step_count
            applied.append(c.last_step.commanded_speed_mps)
            c.set_step_command(1.4, 0.0)
        sim.step(walking_tick(c, sim))
        assert_standing(sim)
    # the half step out of the stand, then +0.2 m/s per step
    assert applied[2:] == pytest.approx([0.2, 0.4, 0.6][: len(applied) - 2])
    assert c.speed_clamps >= 3 and c.status.speed_clamps == c.speed_clamps


def test_joint_guard_brakes_past_the_rated_speed_and_applies_the_envelope():
    w0 = np.asarray(rm.VELOCITY_LIMITS_RADPS)
    tau_max = np.asarray(rm.TORQUE_LIMITS_NM)
    guard = JointSpeedGuard(JointLimitConfig())
    j = rm.JOINT_NAMES.index("left_hip_pitch")
    # slow: nothing changes
    tau, dq = 0.5 * tau_max.copy(), 0.1 * w0
    before = tau.copy()
    guard.apply(tau, dq)
    np.testing.assert_array_equal(tau, before)
    assert guard.braking_ticks == guard.envelope_ticks == 0
    # one joint at 0.95 of its no-load speed, pushed along its motion: the envelope leaves
    # 0.1 of the limit, and the brake takes 30 N m/(rad/s) x 0.05 w0 off before that
    dq = np.zeros_like(w0)
    dq[j] = 0.95 * w0[j]
    tau = np.zeros_like(w0)
    tau[j] = tau_max[j]
    guard.apply(tau, dq)
    assert guard.braking_ticks == 1 and guard.envelope_ticks == 1
    assert tau[j] == pytest.approx(0.1 * tau_max[j])
    assert np.count_nonzero(tau) == 1
    # braking against the motion is never cut by the envelope, and the brake adds to it
    tau = np.zeros_like(w0)
    tau[j] = -50.0
    guard.apply(tau, dq)
    assert tau[j] == pytest.approx(-50.0 - 30.0 * 0.05 * w0[j])
    # off: untouched
    off = JointSpeedGuard(JointLimitConfig(enabled=False))
    tau = np.full_like(w0, 10.0)
    off.apply(tau, 2.0 * w0)
    np.testing.assert_array_equal(tau, 10.0)


@pytest.mark.slow
def test_walks_1_4_mps_from_a_stand_and_stops_with_the_hardware_model():
    """Commanded 1.4 m/s at once from a stand (the controller ramps it), held 20 steps, then "stop"
    (no commands): the robot reaches 1.4 m/s, holds it and ends standing."""

    def schedule(i: int) -> tuple[float, float] | None:
        return (1.4, 0.0) if i < 34 else None

    result = sc.run_scenario(sc.Scenario("fast", 0.5 + 0.4 * 34 + 4.0, schedule), CFG, hardware=HardwareConfig())
    assert_not_fallen(result)
    held = [s.measured_speed_mps for s in result.steps if s.commanded_speed_mps == pytest.approx(1.4)]
    assert len(held) >= 20
    assert np.mean(held[-20:]) == pytest.approx(1.4, rel=0.03)
    assert min(held[-20:]) > 1.2
    assert result.mode[-1] == 0  # standing again


@pytest.mark.slow
def test_brakes_from_1_4_mps_to_a_stop_command():
    """1.4 m/s, then v = 0 commanded: the drop limit brakes over a few steps and the robot stops."""
    cfg = CFG

    def schedule(i: int) -> tuple[float, float] | None:
        return (1.4, 0.0) if i < 26 else (0.0, 0.0) if i < 36 else None

    result = sc.run_scenario(sc.Scenario("brake", 0.5 + 0.4 * 36 + 3.0, schedule), cfg, hardware=HardwareConfig())
    assert_not_fallen(result)
    after = [s for s in result.steps if s.t_touchdown > 0.5 + 0.4 * 30]
    assert abs(after[-1].measured_speed_mps) < 0.15

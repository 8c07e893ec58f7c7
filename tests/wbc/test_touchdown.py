"""Touchdown without force sensing: GaitConfig.touchdown.mode = "kinematic" (gait.py).

The swing sole has landed when it stops while its reference still descends (docs/WALKING.md
sec. 7). Judged against the simulator's contact forces, which the controller does not read in
this mode: on flat ground, on a 3 cm step up (the sole meets the ground early) and a 3 cm step
down (later than planned: the step ends at s = 1 and the sole drops the rest).
"""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest

from robot_model import terrain
from robot_model.hardware import HardwareConfig
from services.wbc.config import GaitConfig, TouchdownConfig
from services.wbc.gait import LEFT, RIGHT, GaitScheduler
from tests.wbc.estimation_helpers import StepLog, config, walk

T = 0.4
#: a step the force rule ends on a soft landing (the sole pressing 40 N at s ~0.96) ends at s = 1
#: kinematically: the sole's centre is still moving then (the box foot lands on an edge)
SOFT_LANDING_S = 0.045 * T
TICK = 0.001


class _FakeDynamics:
    """The two things the kinematic rule reads: sole positions and the swing sole's velocity."""

    def __init__(self) -> None:
        self.foot_pos = np.zeros((2, 3))
        self.vz = 0.0

    def foot_velocity_world(self, foot: int) -> np.ndarray:
        return np.array([0.0, 0.0, self.vz, 0.0, 0.0, 0.0])


def _kinematic_gait() -> GaitScheduler:
    g = GaitScheduler(GaitConfig(step_time_s=T, min_switch_phase=0.5, first_step_fraction=1.0))
    assert g.config.touchdown.mode == "kinematic"
    g.start_walking(0.0, RIGHT)  # the left sole swings
    return g


def test_kinematic_rule_needs_a_stall_below_max_height_for_confirm_ticks_after_the_phase_guard():
    g = _kinematic_gait()
    td = g.config.touchdown
    dyn, ref = _FakeDynamics(), SimpleNamespace(vel=np.array([0.0, 0.0, -0.5]))
    no_forces = None  # never read in this mode
    dyn.foot_pos[LEFT, 2] = 0.03  # above the stance sole: a step up
    dyn.vz = 0.0  # stopped, while the reference descends at 0.5 m/s
    g.update_phase(0.1)  # s = 0.25: the phase guard
    assert not any(g.touchdown(no_forces, dyn, ref) for _ in range(5))
    g.update_phase(0.3)  # s = 0.75
    assert [g.touchdown(no_forces, dyn, ref) for _ in range(td.confirm_ticks)][-1]
    assert g.stall_ticks == td.confirm_ticks
    g.update_phase(0.1)  # the phase guard resets the count
    assert not g.touchdown(no_forces, dyn, ref) and g.stall_ticks == 0
    g.update_phase(0.3)
    dyn.vz = -0.5 + 0.9 * td.stall_velocity_mps  # tracking its reference (within the margin)
    assert not any(g.touchdown(no_forces, dyn, ref) for _ in range(5))
    dyn.vz = 0.0
    dyn.foot_pos[LEFT, 2] = td.max_height_m + 0.01  # stalled high up: not a landing
    assert not any(g.touchdown(no_forces, dyn, ref) for _ in range(5))
    g.update_phase(T)  # s = 1: the step ends whatever the sole does
    assert g.touchdown(no_forces, dyn, ref)
    with pytest.raises(ValueError, match="kinematic touchdown needs"):
        g.update_phase(0.3)
        g.touchdown(no_forces)


def test_force_rule_ignores_the_kinematics():
    g = GaitScheduler(GaitConfig(step_time_s=T, first_step_fraction=1.0, touchdown=TouchdownConfig(mode="force")))
    g.start_walking(0.0, RIGHT)
    g.update_phase(0.3)
    dyn, ref = _FakeDynamics(), SimpleNamespace(vel=np.array([0.0, 0.0, -0.5]))
    assert not any(g.touchdown(np.array([10.0, 400.0]), dyn, ref) for _ in range(5))
    assert g.touchdown(np.array([41.0, 400.0]), dyn, ref)


def _durations(steps: list[StepLog]) -> np.ndarray:
    t = np.array([s.t_switch for s in steps])
    return np.diff(t)


def _no_switch_in_the_air(steps: list[StepLog]) -> None:
    """Every switch before s = 1 came after the sole touched the ground (no false touchdown)."""
    for s in steps:
        if s.phase_before < 1.0 - 1.5 * TICK / T:
            assert not math.isnan(s.t_contact) and s.t_contact <= s.t_switch, s


def _compare_with_force_rule(
    v_mps: float, n_steps: int, hardware: HardwareConfig | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Per-step durations of a kinematic-rule walk minus a force-rule walk's (s); which steps the
    force rule ended early on a soft landing."""
    duration = 0.5 + 0.2 + 0.4 * n_steps + 0.3
    force = walk(config(touchdown="force"), v_mps, duration, hardware=hardware)
    kin = walk(config(touchdown="kinematic"), v_mps, duration, hardware=hardware)
    assert not force.fell and not kin.fell, (force.fall_reason, kin.fall_reason)
    _no_switch_in_the_air(kin.steps)
    n = min(len(force.steps), len(kin.steps))
    assert n >= n_steps
    d_force, d_kin = _durations(force.steps[:n]), _durations(kin.steps[:n])
    soft = np.array([s.phase_before < 0.99 for s in force.steps[1:n]])  # the force rule fired early
    diff = d_kin - d_force
    assert np.all(np.abs(diff[~soft]) <= 2.5 * TICK), diff
    assert np.all(diff[soft] <= SOFT_LANDING_S + TICK) and np.all(diff[soft] >= -2.5 * TICK), diff
    return diff, soft


def test_flat_ground_step_timing_matches_the_force_rule():
    """Ideal sensors: every step the force rule ends at s = 1 ends the same tick kinematically; a
    soft landing the force rule sees at s ~0.96 (the first steps out of a stand) ends at s = 1."""
    diff, soft = _compare_with_force_rule(0.3, 8)
    assert np.count_nonzero(~soft) >= 6


@pytest.mark.slow
def test_flat_ground_with_sensor_noise_has_no_false_touchdowns():
    """The hardware model: noisy encoders and IMU (the sole's velocity is noisy), friction,
    latency. Soft landings the force rule catches early are more frequent here."""
    _compare_with_force_rule(0.6, 12, HardwareConfig())


@pytest.mark.slow
def test_step_up_3_cm_is_detected_when_the_sole_meets_it():
    """Walking onto a 3 cm platform: the sole meets it while its reference still descends (s ~0.8);
    the kinematic rule switches within a few ticks of the first contact, as the force rule would."""
    log = walk(config(), 0.45, 0.5 + 0.2 + 0.4 * 16 + 0.3, terrain=terrain.step(0.03, start_x_m=1.0))
    assert not log.fell, f"fell at {log.t_end:.2f} s: {log.fall_reason}"
    _no_switch_in_the_air(log.steps)
    early = [s for s in log.steps if s.phase_contact < 0.9]
    assert early, [(round(s.phase_contact, 3), s.x_landed) for s in log.steps]
    for s in early:
        assert s.t_switch - s.t_contact <= 5 * TICK, s  # measured 4 ms: 2 confirm ticks + the sensor's 1 ms
        assert s.t_force - s.t_contact <= 1 * TICK, s  # a hard contact: the force rule is as quick
    on_top = [s for s in log.steps if s.x_landed > 1.2]
    assert len(on_top) >= 4
    # measured 11 mm/s: the sole on the edge slides and rolls for a step (flat ground: 1-2 mm/s)
    assert log.error.velocity_rms_mps < 0.025, log.error.velocity_rms_mps
    # an edge foothold rolls the sole about the edge, which leg odometry cannot see: a ~1 cm height error
    assert log.max_abs_pos_err[2] < 0.025, log.max_abs_pos_err


@pytest.mark.slow
def test_step_down_3_cm_ends_the_step_at_full_phase_and_walks_on():
    """Off a 3 cm platform: the reference reaches the upper level first and the step ends at s = 1
    (no early switch in the air); the sole then drops onto the lower ground."""
    log = walk(config(), 0.45, 0.5 + 0.2 + 0.4 * 16 + 0.3, terrain=terrain.step(-0.03, start_x_m=1.0))
    assert not log.fell, f"fell at {log.t_end:.2f} s: {log.fall_reason}"
    _no_switch_in_the_air(log.steps)
    below = [s for s in log.steps if s.x_landed > 1.2]
    assert len(below) >= 4
    assert log.error.velocity_rms_mps < 0.01, log.error.velocity_rms_mps
    assert log.max_abs_pos_err[2] < 0.025, log.max_abs_pos_err

"""Closed-loop walking in lockstep MuJoCo: WalkingController holds the robot up by torques alone.

Every scenario goes through the shared fall check (tests/wbc/helpers.py). The long ones are
marked slow; run them with ``pytest -m slow tests/wbc`` (about 2-3 minutes on 2 cores).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from services.wbc import metrics
from services.wbc import scenarios as sc
from services.wbc.config import CONTROLLERS, WalkingConfig
from tests.wbc.helpers import assert_not_fallen

CFG = WalkingConfig()
HALF_WIDTH = 0.5 * CFG.gait.step_width_m


@pytest.fixture(params=CONTROLLERS)
def cfg(request) -> WalkingConfig:
    """Every walking test runs with both whole-body laws (passivity, QP)."""
    return dataclasses.replace(CFG, controller=request.param)


def test_stands_10_s_without_commands(cfg: WalkingConfig):
    result = sc.run_scenario(sc.stand(10.0), cfg)
    assert_not_fallen(result)
    assert np.all(result.mode == 0)  # never started walking
    assert metrics.drift_m(result) < 0.01
    assert abs(result.com[-1, 2] - CFG.alip.com_height_m) < 0.01


def test_walks_in_place_5_s(cfg: WalkingConfig):
    """Short in-place walk for the fast suite: steps happen every 0.4 s and the robot stays put."""
    result = sc.run_scenario(sc.walk_in_place(5.0), cfg)
    assert_not_fallen(result)
    assert len(result.steps) >= 10
    durations = np.array([s.duration_s for s in result.steps[2:]])
    assert np.all(np.abs(durations - CFG.gait.step_time_s) < 0.03)
    assert metrics.max_excursion_m(result) < 0.1


@pytest.mark.slow
def test_walk_in_place_30_s_drift_below_0p1_m(cfg: WalkingConfig):
    result = sc.run_scenario(sc.walk_in_place(30.0), cfg)
    assert_not_fallen(result)
    assert len(result.steps) >= 70
    assert metrics.drift_m(result) < 0.1
    assert metrics.max_excursion_m(result) < 0.15


@pytest.mark.slow
@pytest.mark.parametrize("v_mps", [0.3, 0.6])
def test_20_straight_steps_speed_and_width(v_mps: float, cfg: WalkingConfig):
    result = sc.run_scenario(sc.straight(v_mps, n_steps=20), cfg)
    assert_not_fallen(result)
    assert len(result.steps) >= 20
    fig = metrics.straight_figures(result, n_eval_steps=12)
    assert abs(fig.speed_mps - v_mps) < 0.1 * v_mps, fig
    # footholds alternate at +/- W/2 about the CoM path (the commanded step width)
    assert fig.left_offset_m == pytest.approx(HALF_WIDTH, abs=0.04), fig
    assert fig.right_offset_m == pytest.approx(-HALF_WIDTH, abs=0.04), fig
    assert np.percentile(metrics.placement_error_m(result), 95) < 0.02


@pytest.mark.slow
def test_turn_90_deg_at_15_deg_per_step(cfg: WalkingConfig):
    scenario = sc.turn(math.pi / 2, math.radians(15.0), v_mps=0.3)
    result = sc.run_scenario(scenario, cfg)
    assert_not_fallen(result)
    per_step = [abs(c[2]) for c in result.commanded]
    assert max(per_step) <= math.radians(15.0) + 1e-9
    assert abs(math.degrees(metrics.final_heading_error_rad(result, math.pi / 2))) < 5.0


@pytest.mark.slow
def test_speed_ramp_0_to_1_mps(cfg: WalkingConfig):
    result = sc.run_scenario(sc.speed_ramp(1.0, dv_per_step=0.05, hold_steps=8), cfg)
    assert_not_fallen(result)
    fig = metrics.straight_figures(result, n_eval_steps=6)
    assert fig.speed_mps > 0.9


@pytest.mark.slow
@pytest.mark.parametrize("seed", [0, 1, 2])
@pytest.mark.parametrize("direction", ["sagittal", "lateral"])
def test_push_recovery_150_n(direction: str, seed: int, cfg: WalkingConfig):
    """4 pushes of 150 N for 0.1 s on the pelvis at random gait phases (alternating sign), >= 10 s, no fall."""
    scenario = sc.pushes(direction, force_n=150.0, n_pushes=4, seed=seed)
    result = sc.run_scenario(scenario, cfg)
    assert_not_fallen(result)
    assert result.t[-1] >= 10.0
    assert metrics.max_excursion_m(result) < 2.0


@pytest.mark.slow
def test_stops_and_stands_when_commands_stop(cfg: WalkingConfig):
    result = sc.run_scenario(sc.stop_after_commands(n_steps=10, v_mps=0.3), cfg)
    assert_not_fallen(result)
    # walking, then back to double support ~2 s after the last command, and it stays there
    assert np.any(result.mode == 1)
    assert result.mode[-1] == 0
    i = np.searchsorted(result.t, result.t[-1] - 1.0)
    assert np.all(result.mode[i:] == 0)
    assert np.linalg.norm(result.com_vel[-1, :2]) < 0.05


def test_lockstep_runs_are_deterministic(cfg: WalkingConfig):
    """Two lockstep runs of the same scenario give bit-identical trajectories (docs/ARCHITECTURE.md "Lockstep")."""
    a = sc.run_scenario(sc.straight(0.3, n_steps=3), cfg)
    b = sc.run_scenario(sc.straight(0.3, n_steps=3), cfg)
    assert_not_fallen(a)
    assert np.array_equal(a.com, b.com)
    assert [s.landed_xy for s in a.steps] == [s.landed_xy for s in b.steps]


def test_reset_mid_walk_then_stands_in_a_new_world(cfg: WalkingConfig):
    """A restarted sim is a new world: after reset() the controller starts standing from it."""
    from services.wbc.controller import WalkingController
    from services.wbc.lockstep import LockstepSim, walking_tick
    from tests.wbc.helpers import assert_standing

    ctrl = WalkingController(cfg)
    ctrl.configure()
    sim = LockstepSim()
    n = int(3.0 / sim.control_dt)
    for i in range(n):
        if i % 400 == 0:
            ctrl.set_step_command(0.4, 0.0)
        sim.step(walking_tick(ctrl, sim))
        assert_standing(sim)
    assert ctrl.status.mode == 1 and ctrl.status.step_count >= 5  # mid-walk
    sim = LockstepSim()  # the world restarts: robot back at the origin, standing, t = 0
    ctrl.reset()
    for _ in range(int(3.0 / sim.control_dt)):
        sim.step(walking_tick(ctrl, sim))
        assert_standing(sim)
    assert ctrl.status.mode == 0 and ctrl.status.step_count == 0
    assert np.linalg.norm(sim.com()[:2]) < 0.05


@pytest.mark.slow
def test_parks_a_minute_then_turns_back(cfg: WalkingConfig):
    """Arrive turning, stand a minute, then walk off towards a goal behind (the soak's goal cycle).

    The soak's robot fell here in every hour run: standing, the soles crept apart (0.41 -> 0.72 m
    in a minute, MuJoCo's soft friction under the QP's leg-aligned internal force), and the first
    turning steps out of that stance fell. The stance must hold to 1 cm, and the turn back must
    not fall.
    """
    from services.wbc.controller import WalkingController
    from services.wbc.lockstep import LockstepSim, walking_tick
    from tests.wbc.helpers import assert_standing

    ctrl = WalkingController(cfg)
    ctrl.configure()
    sim = LockstepSim()
    d15 = math.radians(15.0)
    arrive = [(0.4, d15)] * 4 + [(0.4, 0.0)] * 6  # a 60 deg turn on the way in
    per_step = min(d15, ctrl.turn_limit(0.6))  # the turn envelope allows a little less at 0.6 m/s
    leave = [(0.6, d15)] * round(math.pi / per_step) + [(0.6, 0.0)] * 4  # 180 deg back, accelerating
    sent = -1
    stance_at: dict[str, float] = {}

    def width() -> float:
        feet = ctrl.dyn.foot_pos
        return float(np.linalg.norm(feet[0, :2] - feet[1, :2]))

    def run(seconds: float, schedule: list[tuple[float, float]]) -> None:
        nonlocal sent
        for _ in range(int(round(seconds / sim.control_dt))):
            if schedule and ctrl.status.step_count != sent:
                ctrl.set_step_command(*schedule.pop(0))
                sent = ctrl.status.step_count
            sim.step(walking_tick(ctrl, sim))
            assert_standing(sim)

    run(0.5 + 0.4 * len(arrive) + 3.0, list(arrive))  # walk in, then stand after the command timeout
    assert ctrl.status.mode == 0
    stance_at["start"] = width()
    heading_in = ctrl.heading_des
    run(60.0, [])
    stance_at["end"] = width()
    assert abs(stance_at["end"] - stance_at["start"]) < 0.01, stance_at
    run(0.4 * (len(leave) + 4), list(leave))
    turned = math.degrees(math.remainder(ctrl.heading_des - heading_in, 2 * math.pi))
    assert abs(abs(turned) - 180.0) < 5.0, turned


def test_request_stand_stops_a_fast_walk_within_two_steps_and_resume_walks_again(cfg: WalkingConfig):
    """The real-time guard's stop: from 0.6 m/s, stand within ~1 s and stay up; then walk on."""
    from services.wbc.controller import WalkingController
    from services.wbc.lockstep import LockstepSim, walking_tick
    from tests.wbc.helpers import assert_standing

    ctrl = WalkingController(cfg)
    ctrl.configure()
    sim = LockstepSim()
    sent = -1

    def run(seconds: float, v: float | None) -> None:
        nonlocal sent
        for _ in range(int(round(seconds / sim.control_dt))):
            if v is not None and ctrl.status.step_count != sent:
                ctrl.set_step_command(v, 0.0)  # the MPC keeps asking for speed
                sent = ctrl.status.step_count
            sim.step(walking_tick(ctrl, sim))
            assert_standing(sim)

    run(4.0, 0.6)
    assert ctrl.status.mode == 1 and np.linalg.norm(sim.com_velocity()[:2]) > 0.3
    ctrl.request_stand(0.7)
    run(1.6, 0.6)  # commands keep coming; they do not restart the walk
    assert ctrl.status.mode == 0, "still walking 1.6 s after request_stand"
    run(2.0, 0.6)
    assert ctrl.status.mode == 0 and np.linalg.norm(sim.com_velocity()[:2]) < 0.05
    ctrl.resume()
    run(2.0, 0.3)
    assert ctrl.status.mode == 1

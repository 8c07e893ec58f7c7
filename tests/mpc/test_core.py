"""MPC service core in closed loop with the LIP walker (no transport, no wall clock)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from services.mpc.config import load_mpc_config
from services.mpc.core import CrowdInput, MpcCore, PathInput, RobotStepState, StepMode
from services.mpc.lip_sim import LipWalker
from shared.config import ConfigError
from shared.limits import load_limits

LIMITS = load_limits()
CFG = load_mpc_config()
TICK = 0.1
SUB = 10  # clearance sampled every 10 ms


@pytest.fixture
def core() -> MpcCore:
    c = MpcCore(LIMITS, CFG)
    c.reset()
    return c


def _clearance(robot_xy: np.ndarray, ped_xy: np.ndarray) -> float:
    """Clearance = centre distance minus robot and pedestrian radii (shared limits)."""
    return float(np.linalg.norm(robot_xy - ped_xy)) - LIMITS.robot_radius_m - LIMITS.pedestrian_radius_m


def _run_head_on(core: MpcCore, lateral_m: float, ped_speed: float, seconds: float = 24.0) -> tuple[float, MpcCore]:
    core.reset()
    core.set_goal(10.0, 0.0)
    walker = LipWalker(core.model, 0.0, 0.0, 0.0, 0.6)
    ped0, ped_v = np.array([8.0, lateral_m]), np.array([-ped_speed, 0.0])
    cmd, min_clear = None, math.inf
    for _ in range(int(seconds / TICK)):
        t = walker.time_s
        core.set_crowd(CrowdInput(t, (ped0 + ped_v * t)[None], ped_v[None]))
        state = walker.state()
        if core.due(t, state.step_index):
            cmd = core.step(state)
        for _ in range(SUB):
            walker.advance(TICK / SUB, cmd)
            min_clear = min(min_clear, _clearance(walker.position, ped0 + ped_v * walker.time_s))
    return min_clear, walker


@pytest.mark.parametrize("lateral_m, ped_speed", [(0.0, 1.0), (0.1, 1.0), (-0.3, 1.3), (0.0, 1.5)])
def test_barrier_keeps_a_head_on_pedestrian_outside_the_margin(core: MpcCore, lateral_m, ped_speed) -> None:
    """Clearance (distance - robot radius - pedestrian radius) stays >= barrier.margin_m = 0.2 m, in continuous time."""
    min_clear, walker = _run_head_on(core, lateral_m, ped_speed)
    assert CFG.barrier.margin_m == pytest.approx(0.2)
    assert min_clear >= CFG.barrier.margin_m
    assert np.linalg.norm(walker.position - np.array([10.0, 0.0])) <= CFG.service.goal_tolerance_m + 0.05


def test_modes_track_fallback_stop(core: MpcCore) -> None:
    core.set_goal(3.0, 0.0)
    walker = LipWalker(core.model, 0.0, 0.0, 0.0, 0.0)
    assert core.step(walker.state()).mode is StepMode.GOAL_FALLBACK  # no path yet
    path = np.column_stack([0.3 * np.arange(1, 9), np.zeros(8)])
    core.set_path(PathInput(walker.time_s, path, LIMITS.step_time_s))
    assert core.step(walker.state()).mode is StepMode.TRACK_PATH
    walker.advance(CFG.service.path_timeout_s + 0.05, None)
    stale = core.step(walker.state())
    assert stale.mode is StepMode.GOAL_FALLBACK and stale.path_stale
    # walk to the goal and stay there
    cmd, speeds = stale, []
    for _ in range(200):
        state = walker.state()
        cmd = core.step(state)
        walker.advance(TICK, cmd)
        if cmd.mode is StepMode.STOP:
            speeds.append(abs(walker.state().v_sag_mps))
    assert cmd.mode is StepMode.STOP
    assert np.linalg.norm(walker.position - np.array([3.0, 0.0])) <= CFG.service.goal_tolerance_m + 0.05
    assert max(speeds[-20:]) < 0.05  # standing (stepping in place)


def test_fallback_still_respects_the_barrier(core: MpcCore) -> None:
    """No path at all (planner dead): walk to the goal around a standing person."""
    core.set_goal(6.0, 0.0)
    walker = LipWalker(core.model, 0.0, 0.0, 0.0, 0.5)
    person = np.array([3.0, 0.05])
    core.set_crowd(CrowdInput(0.0, person[None], np.zeros((1, 2))))
    min_clear, cmd = math.inf, None
    for _ in range(150):
        cmd = core.step(walker.state())
        assert cmd.mode in (StepMode.GOAL_FALLBACK, StepMode.STOP)
        for _ in range(SUB):
            walker.advance(TICK / SUB, cmd)
            min_clear = min(min_clear, _clearance(walker.position, person))
    assert min_clear >= CFG.barrier.margin_m
    assert cmd.mode is StepMode.STOP


def test_mid_step_calls_plan_from_the_predicted_touchdown(core: MpcCore) -> None:
    core.set_goal(20.0, 0.0)
    walker = LipWalker(core.model, 0.0, 0.0, 0.3, 0.7)
    walker.advance(0.25, None)
    state = walker.state()
    predicted, t_td = core.predict_touchdown(state)
    cmd = core.step(state)
    assert cmd.for_step_index == state.step_index + 1 and t_td == pytest.approx(0.4)
    walker.advance(walker.time_to_touchdown() - 1e-9, None)
    at_td = walker.state()
    np.testing.assert_allclose(predicted, [at_td.x_m, at_td.y_m, at_td.heading_rad, at_td.v_sag_mps], atol=1e-6)
    np.testing.assert_allclose(cmd.horizon[0], predicted, atol=1e-12)


def test_due_at_each_step_and_at_the_replan_rate(core: MpcCore) -> None:
    core.set_goal(5.0, 0.0)
    walker = LipWalker(core.model, 0.0, 0.0, 0.0, 0.3)
    assert core.due(0.0, 0)
    core.step(walker.state())
    assert not core.due(0.05, 0)
    assert core.due(0.1, 0)
    assert core.due(0.02, 1)  # a touchdown always triggers a re-plan


def test_config_is_strict(tmp_path) -> None:
    bad = tmp_path / "mpc.toml"
    bad.write_text("gravity_mps2 = 9.81\nunknown_key = 1\n")
    with pytest.raises(ConfigError, match="unknown_key"):
        load_mpc_config(bad)
    with pytest.raises(ConfigError, match="gamma"):
        load_mpc_config(overrides={"barrier": {"gamma": 1.5}})


# ------------------------------------------------------------ walking-controller interface
def _walking_state(t: float, phase: float, step: int, x_m: float = 0.0, v_td: float = 0.5, **kw) -> RobotStepState:
    """The periodic LIP gait at touchdown velocity v_td along +x, at phase 0 or 0.5 (as the gait status)."""
    model = MpcCore(LIMITS, CFG).model
    p = model.periodic_foot_x(v_td)  # the CoM goes from -p to +p about each stance foot
    if phase == 0.0:
        stance, v = x_m + p, v_td
    else:
        assert phase == 0.5
        stance, v = x_m, v_td / math.cosh(0.5 * model.omega * LIMITS.step_time_s)
    base = dict(
        time_s=t,
        x_m=x_m,
        y_m=0.0,
        heading_rad=0.0,
        v_sag_mps=v,
        step_phase=phase,
        step_index=step,
        com_rel_stance_m=x_m - stance,
        com_vel_xy=(v, 0.0),
        stance_xy=(stance, 0.0),
        committed_foot_xy=(stance + 2.0 * p, 0.0),
    )
    base.update(kw)
    return RobotStepState(**base)


def test_plan_starts_where_the_command_acts(core: MpcCore) -> None:
    """With the WBC's committed foothold the plan starts one touchdown later (command consumed at step
    k+1, realised by the foot placed during it), from the velocity the command in execution asked for."""
    core.set_goal(10.0, 0.0)
    s = _walking_state(1.0, 0.5, 3)
    state0, t0 = core.predict_touchdown(s)
    assert t0 == pytest.approx(1.0 + 0.5 * core.T + core.T)
    # no command of ours in execution yet: the committed foothold's LIP, here the periodic gait
    p = core.model.periodic_foot_x(0.5)
    np.testing.assert_allclose(state0, [3.0 * p, 0.0, 0.0, 0.5], atol=1e-9)
    cmd = core.step(s)
    assert cmd.for_step_index == 4 and cmd.touchdown_time_s == pytest.approx(t0)
    # step 4's command is now known: when step 4 runs, the plan starts from the velocity it asked for
    s4 = _walking_state(1.2, 0.0, 4, x_m=p)
    state4, _ = core.predict_touchdown(s4)
    assert state4[3] == pytest.approx(cmd.sagittal_velocity_mps)
    assert state4[0] > 3.0 * p  # moved on by step 4 and the committed step 5
    # from a stand: the WBC's half step and a step in place come first; the plan starts at rest
    standing = _walking_state(2.0, 0.0, 7, standing=True, committed_foot_xy=None, v_sag_mps=0.0)
    state_s, t_s = core.predict_touchdown(standing)
    assert t_s == pytest.approx(2.0 + 1.5 * core.T) and state_s[3] == 0.0


def test_no_mid_step_replan_just_before_touchdown(core: MpcCore) -> None:
    core.set_goal(5.0, 0.0)
    core.step(_walking_state(0.0, 0.0, 0))
    assert not core.due(0.39, 0, time_to_touchdown_s=0.01)  # would reach the WBC after the touchdown
    assert core.due(0.39, 1, time_to_touchdown_s=0.4)  # the touchdown's own re-plan


def test_a_slow_path_is_followed_forward_not_backward(core: MpcCore) -> None:
    """A path slower than the robot (the planner extrapolating the robot's own slow-down) gives
    references ahead of the plan start at >= min_reference_speed, never behind it."""
    core.set_goal(10.0, 0.0)
    path = np.column_stack([0.02 * np.arange(1, 9), np.zeros(8)])  # 5 cm/s, stamped at t = 0
    core.set_path(PathInput(0.0, path, LIMITS.step_time_s))
    s = _walking_state(0.05, 0.0, 2, x_m=0.5)
    state0, _ = core.predict_touchdown(s)
    cmd = core.step(s)
    assert cmd.mode is StepMode.TRACK_PATH
    spacing = np.diff(np.vstack([state0[:2], core._waypoints]), axis=0)[:, 0]
    assert np.all(spacing >= CFG.service.min_reference_speed_mps * core.T - 1e-9)
    assert cmd.sagittal_velocity_mps > 0.0


def test_references_respect_the_speed_cap_and_stop_at_the_goal(core: MpcCore) -> None:
    core.set_goal(2.0, 0.0)
    path = np.column_stack([0.5 * np.arange(1, 9), np.zeros(8)])  # 1.25 m/s, past the goal
    core.set_path(PathInput(0.0, path, LIMITS.step_time_s))
    s = _walking_state(0.05, 0.0, 2)
    state0, _ = core.predict_touchdown(s)
    core.step(s)
    spacing = np.linalg.norm(np.diff(np.vstack([state0[:2], core._waypoints]), axis=0), axis=1)
    assert np.all(spacing <= CFG.service.max_reference_speed_mps * core.T + 1e-9)
    assert np.all(core._waypoints[:, 0] <= 2.0 + 1e-9)


def test_velocity_box_is_the_walking_controller_envelope(core: MpcCore) -> None:
    assert core.limits.v_sag_max_mps == pytest.approx(min(LIMITS.v_sag_max_mps, CFG.service.max_touchdown_speed_mps))
    assert core.limits.v_sag_min_mps == pytest.approx(max(LIMITS.v_sag_min_mps, CFG.service.min_touchdown_speed_mps))


def _yielding_core_walking_to_goal():
    """An MPC that may yield, walking from the origin toward (10, 0): (core, state, touchdown state, its time)."""
    core = MpcCore(LIMITS, load_mpc_config(overrides={"service": {"yield_when_infeasible": True}}))
    core.set_goal(10.0, 0.0)
    s = _walking_state(0.0, 0.0, 0)
    state0, t0 = core.predict_touchdown(s)
    return core, s, state0, t0


def test_infeasible_plan_yields_in_place() -> None:
    """A pedestrian walking straight into the plan start: no safe plan along the path -> stop, heading held."""
    core, s, state0, t0 = _yielding_core_walking_to_goal()
    ped = np.array([[state0[0] + 0.9, 0.0]])
    core.set_crowd(CrowdInput(t0, ped, np.array([[-1.2, 0.0]])))
    cmd = core.step(s)
    assert cmd.yielding
    assert cmd.heading_change_rad == 0.0
    assert cmd.sagittal_velocity_mps < state0[3]  # slowing down


def test_no_yield_to_someone_standing_in_the_way() -> None:
    """A person standing just ahead (a social-force deadlock: both would wait): plan round them."""
    core, s, state0, t0 = _yielding_core_walking_to_goal()
    core.set_crowd(CrowdInput(t0, np.array([[state0[0] + 0.8, 0.0]]), np.zeros((1, 2))))
    cmd = core.step(s)
    assert cmd.infeasible  # starts inside the barrier
    assert not cmd.yielding

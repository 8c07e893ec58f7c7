"""SQP MPC (paper eq. (8)): returned plans satisfy the model, boxes and barrier; infeasibility is flagged."""

from __future__ import annotations

import math

import numpy as np
import pytest

from services.mpc.config import load_mpc_config
from services.mpc.sqp import LipSqpMpc, MpcProblem, MpcSolution
from shared.limits import load_limits

LIMITS = load_limits()
CFG = load_mpc_config()
TOL = 1e-6


@pytest.fixture(scope="module")
def mpc() -> LipSqpMpc:
    return LipSqpMpc(LIMITS, CFG)


def _straight_problem(n: int, v0: float = 0.6, speed: float = 0.7, heading: float = 0.0, **kw) -> MpcProblem:
    d = np.array([math.cos(heading), math.sin(heading)])
    wp = np.outer(speed * LIMITS.step_time_s * np.arange(1, n + 1), d)
    return MpcProblem(
        state0=np.array([0.0, 0.0, heading, v0]),
        waypoints=wp,
        v_ref=np.full(n, min(speed * 1.13, LIMITS.v_sag_max_mps)),
        terminal_target=kw.pop("terminal_target", wp[-1]),
        ped_pos=kw.pop("ped_pos", np.zeros((0, 2))),
        ped_vel=kw.pop("ped_vel", np.zeros((0, 2))),
        **kw,
    )


def _check_plan(mpc: LipSqpMpc, prob: MpcProblem, sol: MpcSolution) -> None:
    """Dynamics, input boxes, state boxes (paper eq. (5)) and, when feasible, the barrier chain."""
    rollout = mpc.model.rollout(prob.state0, sol.foot_x_m, sol.dtheta_rad)
    np.testing.assert_allclose(sol.states, rollout, atol=1e-9)
    lo = max(LIMITS.foot_x_min_m, -LIMITS.com_x_rel_max_m)
    hi = min(LIMITS.foot_x_max_m, LIMITS.com_x_rel_max_m)
    assert np.all(sol.foot_x_m >= lo - TOL) and np.all(sol.foot_x_m <= hi + TOL)
    assert np.all(np.abs(sol.dtheta_rad) <= LIMITS.dtheta_max_rad + TOL)
    assert np.all(np.isfinite(sol.states))
    if not sol.box_relaxed:
        v = sol.states[1:, 3]
        assert np.all(v >= LIMITS.v_sag_min_mps - 1e-5) and np.all(v <= LIMITS.v_sag_max_mps + 1e-5)
        assert np.all(np.abs(sol.com_end_m) <= LIMITS.com_x_rel_max_m + 1e-5)
    if not sol.infeasible and sol.pedestrians_considered:
        # the enforced chain holds on the exact rollout, hence h_k >= (1 - gamma)^k h_0 for every pedestrian
        assert sol.barrier_chain_residual.min() >= -CFG.barrier.slack_tolerance_m
        h0 = sol.barrier_h[:, :1]
        decay = (1.0 - CFG.barrier.gamma) ** np.arange(mpc.N + 1)
        assert np.all(sol.barrier_h >= np.minimum(h0, 0.0) * decay - CFG.barrier.slack_tolerance_m)
        if np.all(h0 >= 0.0):
            assert sol.min_predicted_h_m >= -CFG.barrier.slack_tolerance_m


def test_tracks_a_straight_path_without_pedestrians(mpc: LipSqpMpc) -> None:
    mpc.reset()
    prob = _straight_problem(mpc.N)
    sol = mpc.solve(prob)
    _check_plan(mpc, prob, sol)
    assert not sol.infeasible and not sol.barrier_active and sol.qp_status == "PIQP_SOLVED"
    assert np.abs(sol.states[:, 1]).max() < 1e-6  # straight ahead
    err = np.linalg.norm(sol.states[1:, :2] - prob.waypoints, axis=1)
    assert err[2:].max() < 0.15  # reaches the reference after the speed-up


def test_random_problems_return_valid_plans(mpc: LipSqpMpc) -> None:
    rng = np.random.default_rng(7)
    n = mpc.N
    for _ in range(40):
        mpc.reset()
        heading = rng.uniform(-math.pi, math.pi)
        v0 = rng.uniform(LIMITS.v_sag_min_mps, LIMITS.v_sag_max_mps)
        m = int(rng.integers(0, 7))
        ped_pos = rng.uniform(-4.0, 4.0, (m, 2))
        ped_vel = rng.uniform(-1.3, 1.3, (m, 2))
        prob = _straight_problem(n, v0, rng.uniform(0.0, 0.9), heading, ped_pos=ped_pos, ped_vel=ped_vel)
        prob.waypoints = prob.waypoints + rng.normal(0.0, 0.3, prob.waypoints.shape)
        sol = mpc.solve(prob)
        _check_plan(mpc, prob, sol)
        assert sol.sqp_iterations <= CFG.sqp.max_iterations
        # infeasible is exactly "slack, box violation or solver failure"
        expect = sol.max_barrier_slack_m > CFG.barrier.slack_tolerance_m or sol.box_violation > 1e-3
        assert sol.infeasible == (expect or sol.solver_failed)


def test_warm_start_keeps_improving_and_converges(mpc: LipSqpMpc) -> None:
    """Iteration-capped SQP: re-solving from the previous plan never gets worse and settles."""
    mpc.reset()
    prob = _straight_problem(mpc.N, ped_pos=np.array([[4.0, 0.6]]), ped_vel=np.array([[-0.8, 0.0]]))
    sols = [mpc.solve(prob) for _ in range(8)]
    costs = [s.cost for s in sols]
    assert all(b <= a + 1e-9 for a, b in zip(costs[1:], costs[2:]))
    assert sols[-1].sqp_iterations <= 2
    for i, s in enumerate(sols):
        _check_plan(mpc, prob, s)
        if i == 0 and s.infeasible:
            # the cold, iteration-capped first solve may stop a few mm short of the barrier (it
            # did at v_sag_max = 1.4 m/s: 1.8 mm): flagged, as it must be, and the warm start fixes it
            assert s.max_barrier_slack_m < 5e-3
        else:
            assert not s.infeasible


def test_pedestrian_overlapping_the_start_is_flagged_not_hidden(mpc: LipSqpMpc) -> None:
    """Infeasible start: a pedestrian already inside the barrier and walking into the robot."""
    mpc.reset()
    prob = _straight_problem(mpc.N, ped_pos=np.array([[0.5, 0.0]]), ped_vel=np.array([[-1.2, 0.0]]))
    sol = mpc.solve(prob)
    _check_plan(mpc, prob, sol)
    assert sol.start_inside_barrier
    assert sol.infeasible and sol.max_barrier_slack_m > CFG.barrier.slack_tolerance_m
    assert not sol.solver_failed  # still a best-effort, box-feasible command (checked above)


def test_speed_above_the_box_is_flagged_and_relaxed(mpc: LipSqpMpc) -> None:
    mpc.reset()
    prob = _straight_problem(mpc.N, v0=LIMITS.v_sag_max_mps + 0.3, speed=0.8)
    sol = mpc.solve(prob)
    _check_plan(mpc, prob, sol)
    assert sol.box_relaxed and sol.infeasible and sol.box_violation > 0.0
    assert sol.foot_x_m[0] == pytest.approx(min(LIMITS.foot_x_max_m, LIMITS.com_x_rel_max_m), abs=1e-4)


def test_limits_come_from_the_shared_file(mpc: LipSqpMpc) -> None:
    assert mpc.N == LIMITS.horizon_steps == 8
    assert mpc.dth_max == LIMITS.dtheta_max_rad
    assert mpc.r_safe == pytest.approx(LIMITS.robot_radius_m + LIMITS.pedestrian_radius_m + CFG.barrier.margin_m)


def test_turn_envelope_caps_heading_changes_at_speed() -> None:
    """service.model_turn_envelope: a sharp turn asked at 1.2 m/s gets at most the walking
    controller's envelope per step (shared/limits.toml turn_*), not the flat dtheta_max; slow
    steps keep the full 15 deg."""
    from dataclasses import replace

    from shared.limits import turn_ratio

    on = replace(CFG, service=replace(CFG.service, model_turn_envelope=True))
    n = LIMITS.horizon_steps
    # waypoints 90 deg to the left at walking pace, robot already at 1.2 m/s along x
    wp = np.column_stack([np.full(n, 0.5), 0.5 * LIMITS.step_time_s * np.arange(1, n + 1)])
    prob = MpcProblem(
        state0=np.array([0.0, 0.0, 0.0, 1.2]),
        waypoints=wp,
        v_ref=np.full(n, 1.2),
        terminal_target=wp[-1],
        ped_pos=np.zeros((0, 2)),
        ped_vel=np.zeros((0, 2)),
    )
    free = LipSqpMpc(LIMITS, CFG).solve(prob)
    capped_mpc = LipSqpMpc(LIMITS, on)
    capped = capped_mpc.solve(prob)
    _check_plan(capped_mpc, prob, capped)
    assert abs(free.dtheta_rad[0]) > 0.9 * LIMITS.dtheta_max_rad  # unaware: the full 15 deg at 1.2 m/s
    v = capped.states[:, 3]
    allowed = LIMITS.dtheta_max_rad * turn_ratio(
        np.maximum(np.abs(v[:-1]), np.abs(v[1:])),
        LIMITS.turn_full_below_mps,
        LIMITS.turn_max_speed_mps,
        LIMITS.turn_ratio_at_max_speed,
    )
    # the executed first step is within the envelope at the plan's own speeds; later steps are
    # capped at the last linearisation point's speeds (re-planned every step, sqp.py _heading_caps)
    assert abs(capped.dtheta_rad[0]) <= allowed[0] + 1e-3
    assert abs(capped.dtheta_rad[0]) <= LIMITS.dtheta_max_rad * LIMITS.turn_ratio_at_max_speed + 1e-3
    assert capped.cost > free.cost  # the envelope is a real constraint here
    slow = replace(prob, state0=np.array([0.0, 0.0, 0.0, 0.3]), v_ref=np.full(n, 0.3))
    assert abs(capped_mpc.solve(slow).dtheta_rad[0]) > 0.9 * LIMITS.dtheta_max_rad

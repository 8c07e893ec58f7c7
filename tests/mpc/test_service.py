"""The MPC service's pure update: gait status + goal + path + crowd in, step commands out, without
Zenoh (its live round trip is tests/mpc/test_service_zenoh.py)."""

from __future__ import annotations

import pytest

from services.mpc.config import load_mpc_config
from services.mpc.service import MpcService
from shared import msgs, topics


def gait(t: float, step: int, x: float = 0.0, phase: float = 0.1) -> msgs.GaitStatus:
    g = msgs.GaitStatus(mode=msgs.GaitMode.GAIT_WALK, phase=phase, step_index=step, heading_rad=0.0)
    g.com_position_m.extend([x, 0.0, 0.9])
    g.com_velocity_mps.extend([0.3, 0.0, 0.0])
    g.stance_foot_position_m.extend([x - 0.02, 0.1, 0.0])
    g.header.sim_time_s = t
    return g


def crowd_ahead(t: float) -> msgs.CrowdState:
    c = msgs.CrowdState(id=[1], x_m=[4.0], y_m=[0.0], vx_mps=[-1.0], vy_mps=[0.0], radius_m=[0.25])
    c.header.sim_time_s = t
    return c


def straight_path(t: float) -> msgs.Path:
    p = msgs.Path(x_m=[0.25 * (k + 1) for k in range(8)], y_m=[0.0] * 8, dt_s=0.4)
    p.header.sim_time_s, p.header.stamp_ns = t, 123
    return p


GOAL = msgs.Goal(x_m=5.0, y_m=0.0, tolerance_m=0.3, goal_id=1)


@pytest.fixture
def mpc() -> MpcService:
    return MpcService(None, load_mpc_config())


def test_a_due_step_is_planned_on_the_path_then_falls_back_to_the_goal(mpc: MpcService) -> None:
    inputs = {topics.GOAL: GOAL, topics.CROWD: crowd_ahead(1.0), topics.PATH: straight_path(1.0)}
    g = gait(1.0, 3)
    (out,) = mpc.update({**inputs, topics.GAIT: g}, 1.0)
    cmd = out.msg
    assert out.topic is topics.STEP_COMMAND and out.cause is g.header and out.plan.stamp_ns == 123
    assert cmd.mode == msgs.StepMode.STEP_TRACK_PATH and cmd.for_step_index == 4
    assert len(cmd.horizon_x_m) == 9 and 0.0 <= cmd.sagittal_velocity_mps <= 1.0
    assert abs(cmd.heading_change_rad) <= 0.262 + 1e-6
    assert mpc.update({**inputs, topics.GAIT: g}, 1.0) == ()  # the same step again: not due
    # no new path for > 1 s of sim time: the goal fallback, with the barrier still on
    (out,) = mpc.update({**inputs, topics.GAIT: gait(2.6, 7, x=0.5)}, 2.6)
    assert out.msg.mode == msgs.StepMode.STEP_GOAL_FALLBACK


def test_nothing_without_a_fresh_gait_status_or_a_goal(mpc: MpcService) -> None:
    assert mpc.update({topics.GOAL: GOAL}, 1.0) == ()  # gait absent: stale or never came
    assert mpc.update({topics.GAIT: gait(1.0, 3)}, 1.0) == ()
    assert mpc.counters["no_goal"] == 1


def test_time_going_back_consistently_is_a_new_world_and_once_is_ignored(mpc: MpcService) -> None:
    base = {topics.GOAL: GOAL, topics.CROWD: crowd_ahead(0.0)}
    assert mpc.update({**base, topics.GAIT: gait(20.0, 40)}, 20.0)
    # one status from another timeline (forged, or stray): ignored, the plan stands
    assert mpc.update({**base, topics.GAIT: gait(90.0, 1)}, 90.0) == ()
    assert mpc.counters["gait_time_refused"] == 1 and mpc.counters["sim_restarts"] == 0
    assert mpc.update({**base, topics.GAIT: gait(20.04, 41)}, 20.04)  # the real stream goes on
    # a restarted sim: statuses from behind that continue each other
    assert mpc.update({**base, topics.GAIT: gait(0.96, 1)}, 0.96) == ()
    assert mpc.update({**base, topics.GAIT: gait(1.0, 1, phase=0.2)}, 1.0) == ()
    (out,) = mpc.update({**base, topics.GAIT: gait(1.04, 2)}, 1.04)
    assert mpc.counters["sim_restarts"] == 1 and out.msg.for_step_index == 3


def test_an_incomplete_gait_status_is_refused_on_receive(mpc: MpcService) -> None:
    mpc._wake.clear()
    assert not mpc._wake_on_gait(msgs.GaitStatus(mode=msgs.GaitMode.GAIT_WALK))  # no CoM, no stance foot
    assert not mpc._wake.is_set()
    assert mpc._wake_on_gait(gait(1.0, 3)) and mpc._wake.is_set()

"""The planner service's pure update: pose + crowd + goal in, a valid path out (0 and 200+
neighbours), nothing without a goal; no Zenoh (the live loop: test_service_zenoh.py)."""

from __future__ import annotations

import numpy as np
import pytest

from services.planner.config import PlannerServiceConfig
from services.planner.service import PlannerService
from shared import msgs, topics
from shared.limits import load_limits


def crowd(n: int, t: float) -> msgs.CrowdState:
    rng = np.random.default_rng(n)
    xy = rng.uniform(-6, 6, size=(n, 2))
    c = msgs.CrowdState(id=list(range(n)), x_m=xy[:, 0], y_m=xy[:, 1], vx_mps=[0.0] * n, vy_mps=[0.0] * n,
                        radius_m=[0.25] * n)  # fmt: skip
    c.header.sim_time_s = t
    return c


def pose(t: float) -> msgs.BasePose:
    p = msgs.BasePose(x_m=0.5 * t - 2.0, y_m=0.0, z_m=1.0, vx_mps=0.5)  # walking +x at 0.5 m/s
    p.header.sim_time_s = t
    return p


GOAL = msgs.Goal(x_m=5.0, y_m=1.0, tolerance_m=0.3, goal_id=1)


@pytest.fixture(scope="module")
def planner() -> PlannerService:
    return PlannerService(None, PlannerServiceConfig())


@pytest.mark.parametrize("people", [0, 220])
def test_a_synthetic_crowd_gets_a_valid_path(planner: PlannerService, people: int) -> None:
    lim = load_limits()
    paths = []
    for k in range(10):  # 4 s of planning ticks
        t = k * lim.step_time_s
        inputs = {topics.BASE_POSE: pose(t), topics.CROWD: crowd(people, t), topics.GOAL: GOAL}
        outs = planner.update(inputs, t)
        assert all(o.topic is topics.PATH and o.cause is inputs[topics.CROWD].header for o in outs)
        paths += [o.msg for o in outs]
    assert len(paths) == 10
    p = paths[-1]
    assert len(p.x_m) == lim.horizon_steps and p.dt_s == pytest.approx(lim.step_time_s)
    assert len(p.samples) >= 20 and 0 <= p.selected < len(p.samples)
    assert (0 < p.neighbours <= 64) if people else p.neighbours == 0  # nearest within 4 m, capped
    xy = np.column_stack((p.x_m, p.y_m))
    assert np.isfinite(xy).all()
    assert np.hypot(*(xy[0] - (0.5 * 3.6 - 2.0, 0.0))) < 1.0  # starts near the robot ...
    assert xy[-1, 0] > xy[0, 0]  # ... and heads toward the goal


def test_no_goal_no_path(planner: PlannerService) -> None:
    before = planner.counters["no_goal"]
    for k in range(5):
        assert planner.update({topics.BASE_POSE: pose(k * 0.4)}, k * 0.4) == ()
    assert planner.update({topics.GOAL: GOAL}, 2.0) == ()  # no pose: nothing to plan from
    assert planner.counters["no_goal"] == before + 5

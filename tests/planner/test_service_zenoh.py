"""Planner service over a real Zenoh router: pose + crowd + goal in, a valid path out (0 and 200+
neighbours), nothing out without a goal."""

from __future__ import annotations

import time

import numpy as np
import pytest

from services.planner.config import PlannerServiceConfig
from services.planner.service import PlannerService
from shared import msgs, topics
from shared.limits import load_limits
from shared.transport import Bus
from tests.conftest import running


@pytest.fixture
def planner(router_endpoint, namespace):
    with running(PlannerService(Bus("planner", namespace=namespace), PlannerServiceConfig())) as svc:
        yield svc


def crowd(n: int, t: float) -> msgs.CrowdState:
    rng = np.random.default_rng(n)
    xy = rng.uniform(-6, 6, size=(n, 2))
    c = msgs.CrowdState(id=list(range(n)), x_m=xy[:, 0], y_m=xy[:, 1], vx_mps=[0.0] * n, vy_mps=[0.0] * n,
                        radius_m=[0.25] * n)  # fmt: skip
    c.header.sim_time_s = t
    return c


@pytest.mark.parametrize("people", [0, 220])
def test_service_answers_a_synthetic_crowd_with_a_valid_path(planner, namespace, people):
    lim = load_limits()
    peer = Bus("tester", namespace=namespace)
    try:
        paths: list[msgs.Path] = []
        peer.subscribe(topics.PATH, paths.append)
        pose_pub = peer.publisher(topics.BASE_POSE)
        crowd_pub = peer.publisher(topics.CROWD)
        goal_pub = peer.publisher(topics.GOAL)
        time.sleep(0.5)
        goal_pub.publish(msgs.Goal(x_m=5.0, y_m=1.0, tolerance_m=0.3, goal_id=1))
        time.sleep(0.1)
        # 4 s of a robot walking +x at 0.5 m/s, poses at 50 Hz, crowd at 10 Hz
        for k in range(200):
            t = k * 0.02
            pose = msgs.BasePose(x_m=0.5 * t - 2.0, y_m=0.0, z_m=1.0, vx_mps=0.5)
            pose_pub.publish(pose, sim_time_s=t)
            if k % 5 == 0:
                crowd_pub.publish(crowd(people, t), sim_time_s=t)
            time.sleep(0.004)
        end = time.monotonic() + 10
        while len(paths) < 3 and time.monotonic() < end:
            time.sleep(0.05)
        assert len(paths) >= 3, "no path"
        p = paths[-1]
        assert len(p.x_m) == lim.horizon_steps and p.dt_s == pytest.approx(lim.step_time_s)
        assert len(p.samples) >= 20 and 0 <= p.selected < len(p.samples)
        if people:
            assert 0 < p.neighbours <= 64  # the nearest within 4 m, capped (latency bound)
        else:
            assert p.neighbours == 0
        xy = np.column_stack((p.x_m, p.y_m))
        assert np.isfinite(xy).all()
        # the path starts near the robot and heads toward the goal
        assert np.hypot(*(xy[0] - (-0.05, 0.0))) < 1.0
        assert xy[-1, 0] > xy[0, 0]
    finally:
        peer.close()


def test_no_goal_no_path(planner, namespace):
    peer = Bus("tester", namespace=namespace)
    try:
        paths: list[msgs.Path] = []
        peer.subscribe(topics.PATH, paths.append)
        pose_pub = peer.publisher(topics.BASE_POSE)
        time.sleep(0.5)
        for k in range(60):
            pose_pub.publish(msgs.BasePose(x_m=0.0, y_m=0.0, z_m=1.0), sim_time_s=k * 0.02)
            time.sleep(0.004)
        time.sleep(0.5)
        assert paths == []
        assert planner.counters.get("no_goal") > 0
    finally:
        peer.close()

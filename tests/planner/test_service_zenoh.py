"""Planner service live over a real Zenoh router: poses at 50 Hz + crowd + goal in, paths out at
the planning rate, with the crowd's header as their cause."""

from __future__ import annotations

import pytest

from services.planner.config import PlannerServiceConfig
from services.planner.service import PlannerService
from shared import msgs, topics
from shared.transport import Bus
from tests.conftest import running, wait_for
from tests.planner.test_service import GOAL, crowd, pose


@pytest.fixture
def planner(router_endpoint, namespace):
    with running(PlannerService(Bus("planner", namespace=namespace), PlannerServiceConfig())) as svc:
        yield svc


def test_poses_drive_paths(planner, namespace):
    with Bus("tester", namespace=namespace) as peer:
        paths: list[msgs.Path] = []
        peer.subscribe(topics.PATH, paths.append)
        pose_pub, crowd_pub, goal_pub = (peer.publisher(t) for t in (topics.BASE_POSE, topics.CROWD, topics.GOAL))
        ticks = iter(range(100_000))

        def feed() -> bool:  # 20 ms of sim time per poll until three paths came back
            k = next(ticks)
            t = k * 0.02
            goal_pub.publish(GOAL)
            if k % 5 == 0:
                crowd_pub.publish(crowd(30, t), sim_time_s=t)
            pose_pub.publish(pose(t), sim_time_s=t)
            return len(paths) >= 3

        assert wait_for(feed, timeout=15.0, poll_s=0.004), "no path"
        p = paths[-1]
        assert len(p.x_m) == 8 and p.header.cause_seq > 0 and 0 < p.neighbours <= 30

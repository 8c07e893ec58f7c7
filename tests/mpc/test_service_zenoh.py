"""MPC service live over a real Zenoh router: its declared ports wired, a step command answering a
gait status, and an incomplete gait status counted as rejected."""

from __future__ import annotations

import pytest

from services.mpc.config import load_mpc_config
from services.mpc.service import MpcService
from shared import msgs, topics
from shared.transport import Bus
from tests.conftest import running, wait_for
from tests.mpc.test_service import GOAL, crowd_ahead, gait, straight_path


@pytest.fixture
def running_mpc(router_endpoint, namespace):
    with running(MpcService(Bus("mpc", namespace=namespace), load_mpc_config())) as svc:
        yield svc


def test_step_command_round_trip(running_mpc, namespace):
    with Bus("tester", namespace=namespace) as peer:
        got: list[msgs.StepCommand] = []
        peer.subscribe(topics.STEP_COMMAND, got.append)
        pubs = {t: peer.publisher(t) for t in (topics.GAIT, topics.GOAL, topics.PATH, topics.CROWD)}
        step = iter(range(3, 10_000))

        def send_all() -> bool:  # until every input met the service and a command came back
            pubs[topics.GOAL].publish(GOAL)
            pubs[topics.CROWD].publish(crowd_ahead(1.0), sim_time_s=1.0)
            pubs[topics.PATH].publish(straight_path(1.0), sim_time_s=1.0)
            pubs[topics.GAIT].publish(gait(1.0, next(step)), sim_time_s=1.0)
            return bool(got) and got[-1].header.plan_stamp_ns > 0

        assert wait_for(send_all, poll_s=0.05), "no step command"
        cmd = got[-1]
        assert cmd.mode == msgs.StepMode.STEP_TRACK_PATH and len(cmd.horizon_x_m) == 9
        assert cmd.header.cause_seq > 0


def test_incomplete_gait_status_is_rejected(running_mpc, namespace):
    with Bus("tester", namespace=namespace) as peer:
        pub = peer.publisher(topics.GAIT)
        key = running_mpc.bus.key(topics.GAIT.key)
        bad = msgs.GaitStatus(mode=msgs.GaitMode.GAIT_WALK)  # no CoM, no stance foot
        assert wait_for(lambda: (pub.publish(bad, sim_time_s=1.0), running_mpc.counters.get(f"{key}:rejected"))[1])

"""The example service on a real Zenoh session: its step driven directly, then its live loop."""

from __future__ import annotations

import time

import pytest

from services.example.__main__ import ExampleConfig, ProgressService, main
from shared import msgs, topics
from shared.transport import Bus
from tests.conftest import running, wait_for


def test_reports_each_metre_of_progress(router_endpoint, namespace):
    """Drake-style: inputs over the bus, then one forced update per pose, no wall-clock loop."""
    with Bus("feeder", namespace=namespace) as feeder, Bus("example", namespace=namespace) as bus:
        events: list[msgs.Event] = []
        feeder.subscribe(topics.events("example"), events.append)
        goal_pub, pose_pub = feeder.publisher(topics.GOAL), feeder.publisher(topics.BASE_POSE)
        svc = ProgressService(bus, ExampleConfig(every_m=1.0))
        svc.configure()
        time.sleep(0.3)  # let the subscriptions meet the publishers
        goal_pub.publish(msgs.Goal(x_m=4.5, y_m=0.0))
        assert wait_for(lambda: svc.goal.msg is not None)
        svc.step(0, 0.0)  # no pose yet: nothing to report
        for k, x in enumerate([0.0, 0.5, 1.0, 1.5, 2.0, 2.5, 3.0, 3.5, 4.0, 4.5], start=1):
            pose_pub.publish(msgs.BasePose(x_m=x, y_m=0.0))
            assert wait_for(lambda x=x: svc.pose.msg is not None and svc.pose.msg.x_m == x)
            svc.step(k, k * 0.5)
        assert wait_for(lambda: len(events) == 5), [e.value for e in events]
    assert [e.value for e in events] == pytest.approx([4.5, 3.5, 2.5, 1.5, 0.5])
    assert events[0].text == "4.5 m to the goal"


def test_runs_live_with_its_declared_ports(router_endpoint, namespace):
    with Bus("feeder", namespace=namespace) as feeder:
        events: list[msgs.Event] = []
        feeder.subscribe(topics.events("example"), events.append)
        goal_pub, pose_pub = feeder.publisher(topics.GOAL), feeder.publisher(topics.BASE_POSE)
        with running(ProgressService(Bus("example", namespace=namespace), ExampleConfig())) as svc:
            assert wait_for(lambda: svc.state == "active")  # run() checked the declared ports
            assert wait_for(
                lambda: (goal_pub.publish(msgs.Goal(x_m=3.0)), pose_pub.publish(msgs.BasePose()), events)[2]
            )
    assert events[0].value == pytest.approx(3.0)


def test_a_bad_setting_is_a_one_line_error(router_endpoint, capsys):
    assert main(["--set", "every_m=-1"]) == 2
    assert "every_m" in capsys.readouterr().err

"""The example service: its pure update driven without Zenoh, then its live loop on a real session."""

from __future__ import annotations

import pytest

from services.example.__main__ import PROGRESS, ExampleConfig, ProgressService, main
from shared import msgs, topics
from shared.transport import Bus
from tests.conftest import running, wait_for


def test_reports_each_metre_of_progress() -> None:
    """Drake-style: inputs in, outputs out, no transport and no wall-clock loop."""
    svc = ProgressService(None, ExampleConfig(every_m=1.0))
    goal = msgs.Goal(x_m=4.5, y_m=0.0)
    assert svc.update({topics.GOAL: goal}, 0.0) == ()  # no pose yet: nothing to report
    reports = []
    for k, x in enumerate([0.0, 0.5, 1.0, 1.5, 2.0, 2.5, 3.0, 3.5, 4.0, 4.5], start=1):
        outs = svc.update({topics.GOAL: goal, topics.BASE_POSE: msgs.BasePose(x_m=x, y_m=0.0)}, k * 0.5)
        assert all(o.topic is PROGRESS for o in outs)
        reports += [o.msg for o in outs]
    assert [e.value for e in reports] == pytest.approx([4.5, 3.5, 2.5, 1.5, 0.5])
    assert reports[0].text == "4.5 m to the goal"


def test_runs_live_with_its_declared_ports(router_endpoint, namespace):
    with Bus("feeder", namespace=namespace) as feeder:
        reports: list[msgs.Event] = []
        feeder.subscribe(PROGRESS, reports.append)
        goal_pub, pose_pub = feeder.publisher(topics.GOAL), feeder.publisher(topics.BASE_POSE)
        with running(ProgressService(Bus("example", namespace=namespace), ExampleConfig())) as svc:
            assert wait_for(lambda: svc.state == "active")  # run() checked the declared ports
            assert wait_for(
                lambda: (goal_pub.publish(msgs.Goal(x_m=3.0)), pose_pub.publish(msgs.BasePose()), reports)[2]
            )
    assert reports[0].value == pytest.approx(3.0)


def test_a_bad_setting_is_a_one_line_error(router_endpoint, capsys):
    assert main(["--set", "every_m=-1"]) == 2
    assert "every_m" in capsys.readouterr().err

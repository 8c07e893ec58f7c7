"""The robot and the offboard computer as two hosts (Linux network namespaces, a delaying relay
between them, the offboard clock 1000 s ahead): the robot walks to its goal, and the offboard
recorder gets every BLOCK-class message. Skipped, saying why, where namespaces cannot be made."""

from __future__ import annotations

import math
import shutil
from pathlib import Path

import pytest

from tests.multihost import netns
from tests.multihost.harness import LinkSettings, TwoHostStack
from tools.demo.episode import EpisodeSpec
from tools.soak.__main__ import account_recording

pytestmark = pytest.mark.slow


@pytest.fixture
def hosts():
    if shutil.which("unshare") is None:
        pytest.skip("needs unshare(1) for the offboard host's clock")
    try:
        h = netns.create()
    except netns.UnavailableError as exc:
        pytest.skip(f"cannot make network namespaces here: {exc}")
    yield h
    netns.remove(h)


def reached(goal: tuple[float, float], tol: float):
    def done(m) -> bool:
        return m.t_goal is not None and m.t_last - m.t_goal >= 1.0

    return done


def test_robot_walks_to_its_goal_across_two_hosts(hosts, tmp_path: Path) -> None:
    spec = EpisodeSpec(scenario="ci_short", mode="lockstep", time_limit_s=40.0, record=True)
    link = LinkSettings(delay_s=0.002, jitter_s=0.001, stall_every_s=5.0, stall_s=0.2)
    stack = TwoHostStack(hosts, spec, tmp_path / "two", link)
    try:
        stack.start()
        ok = stack.run_until(reached(stack.goal, stack.tolerance), timeout_s=300.0)
        m = stack.monitor
        where = f"robot at {m.robot_xy[-1][1:] if m.robot_xy else None}, sim t {m.elapsed():.1f} s"
    finally:
        stack.stop()
    assert m.falls == 0, where
    assert ok, f"goal {stack.goal} not reached: {where}"
    assert m.min_dist > 0.55, "a collision"
    # the planning layers ran offboard, across the link: the robot followed their plans
    assert len(m.paths) > 10 and len(m.step_cmds) > 10
    assert stack.relay.stalls >= 1 and stack.relay.bytes > 0
    # nothing recorded is lost: every BLOCK-class message published on either host is in the MCAP
    res = account_recording(tmp_path / "two" / "recording", dict(m.diag), {}, m.elapsed(), 1, m.falls, {}, {})
    lost = {r["topic"]: r["lost"] for r in res.topics if r["lost"] and r["delivery"] == "block"}
    assert res.lost_block == 0, lost
    assert res.mcap_files, "the offboard recorder wrote nothing"
    # the offboard clock runs 1000 s ahead: a stamp compared across hosts would have made the
    # planner see the robot as stale forever (no paths) or the WBC drop every command
    assert stack.counters("wbc").get("step_commands_applied", 0) > 10
    assert math.isfinite(m.min_dist)

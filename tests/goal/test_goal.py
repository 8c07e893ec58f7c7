"""The goal service: latched by repetition, and it adopts only newer goals (pure, without Zenoh)."""

from __future__ import annotations

from services.goal.__main__ import GoalService
from shared import msgs, topics


def test_repeats_its_goal_and_adopts_only_newer_ones() -> None:
    svc = GoalService(None, msgs.Goal(x_m=8.0, goal_id=5))
    ((topic, msg, *_),) = svc.update({}, 0.0)
    assert topic is topics.GOAL and (msg.x_m, msg.goal_id) == (8.0, 5)
    assert svc.adopt(msgs.Goal(x_m=1.0, goal_id=4))  # older (or our own coming back): kept ours
    assert svc.update({}, 1.0)[0].msg.x_m == 8.0
    assert svc.adopt(msgs.Goal(x_m=-2.0, y_m=3.0, tolerance_m=0.5, goal_id=9))
    g = svc.update({}, 2.0)[0].msg
    assert (g.x_m, g.y_m, g.tolerance_m, g.goal_id) == (-2.0, 3.0, 0.5, 9)
    assert svc.counters["goals_adopted"] == 1

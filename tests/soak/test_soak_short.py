"""Two-minute soak of the full stack in real time (the CI version of ``python -m services.soak``):
every message any service published on any topic is in the MCAP, and memory stays flat."""

from __future__ import annotations

import pytest

from services.soak.__main__ import run_soak

pytestmark = pytest.mark.slow


def test_two_minute_soak_loses_nothing(tmp_path):
    res = run_soak(2.0, 30.0, tmp_path / "soak", "standing_group", quiet=True)
    by_topic = {r["topic"]: r for r in res.topics}
    for rel in ("state/robot", "cmd/joint", "gait/status", "plan/step", "plan/path", "crowd/state", "diag/sim"):
        assert by_topic[rel]["published"] > 0, rel
    assert res.lost_total == 0, [r for r in res.topics if r["lost"]]
    assert not any(r["topic"].startswith("health/") for r in res.topics)  # not recorded by configuration
    assert res.goals_sent >= 3
    for svc in ("sim", "wbc", "mpc", "planner", "recorder"):
        assert svc in res.rss
        # 2 minutes is short: a loose bound that still catches a leak of a few KB per tick
        assert res.rss[svc]["growth_pct"] < 15.0, (svc, res.rss[svc])

"""Two-minute soak of the full stack in real time (the CI version of ``python -m tools.soak``):
every message published on a BLOCK-class topic is in the MCAP, DROP-class control traffic loses at
most a stall's worth, and memory stays flat.

Why not zero on every topic: state and joint commands are DROP-class by design (a late control
message is worthless and must never block the 1 kHz loop). On this VM a busy guest gets its vCPUs
descheduled for 25-180 ms (measured: a SCHED_FIFO C loop alone on one CPU, with a spinning process
on the other, woke 107 ms late; tests/bench/bench_host_jitter.py), and such a stall overflows the
16-slot queues: 2-98 of ~117,000 state messages in a two-minute run, each a counted gap.
"""

from __future__ import annotations

import pytest

from tools.soak.__main__ import run_soak

pytestmark = [pytest.mark.slow, pytest.mark.realtime]


def test_two_minute_soak_loses_nothing(tmp_path):
    res = _soak_checked(tmp_path)
    assert res.stalls == {}, res.stalls  # a quiet machine: the watchdog must not cry wolf


def test_two_minute_soak_under_a_cpu_hog_loses_nothing_recorded(tmp_path, cpu_hog):
    """The recorder keeps up with the full stack plus one competing CPU-bound process: nothing
    of a BLOCK-class topic is missing from the log (issue 14: 13,933 were)."""
    _soak_checked(tmp_path)


def _soak_checked(tmp_path):
    res = run_soak(2.0, 30.0, tmp_path / "soak", "standing_group", quiet=True)
    by_topic = {r["topic"]: r for r in res.topics}
    for rel in ("state/robot", "cmd/joint", "gait/status", "plan/step", "plan/path", "crowd/state", "diag/sim"):
        assert by_topic[rel]["published"] > 0, rel
    assert res.lost_block == 0, [r for r in res.topics if r["lost"] and r["delivery"] == "block"]
    control = [r for r in res.topics if r["delivery"] == "drop"]
    assert {r["topic"] for r in control} >= {"state/robot", "cmd/joint"}
    for r in control:
        assert r["lost"] <= 0.002 * r["published"], r  # a few stalls' worth at most
    assert not any(r["topic"].startswith("health/") for r in res.topics)  # not recorded by configuration
    assert res.goals_sent >= 3
    for svc in ("sim", "wbc", "mpc", "planner", "recorder"):
        assert svc in res.rss and res.rss[svc]["memory"] == "private"  # sampled from /proc, not RSS
        # 2 minutes is short: a loose bound that still catches a leak of a few KB per tick
        assert res.rss[svc]["growth_pct"] < 15.0, (svc, res.rss[svc])
    return res

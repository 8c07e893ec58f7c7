"""The episode's degradation report names inputs that subscribers dropped as malformed."""

from __future__ import annotations

from shared import msgs
from tools.demo.episode import degradation_report


def diag(service: str, counters: dict[str, int]) -> msgs.Diagnostics:
    d = msgs.Diagnostics(service=service)
    for name, value in counters.items():
        c = d.counters.add()
        c.name, c.value = name, value
    return d


def test_malformed_drops_are_reported_per_service_and_topic() -> None:
    report = degradation_report(
        {
            "planner": diag("planner", {"ep1/crowd/state:oversize": 213, "inputs_rejected": 4}),
            "mpc": diag("mpc", {"ep1/crowd/state:oversize": 213, "ep1/plan/path:non_finite": 0}),
            "wbc": diag("wbc", {"step_commands_applied": 50}),
        }
    )
    assert "planner: 213 crowd/state messages dropped (oversize)" in report
    assert "mpc: 213 crowd/state messages dropped (oversize)" in report
    assert not any("non_finite" in line or "wbc" in line for line in report)  # zero counts stay quiet


def test_a_healthy_episode_reports_nothing() -> None:
    assert degradation_report({"planner": diag("planner", {"sent:plan/path": 10})}) == []

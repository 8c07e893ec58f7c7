"""Fault injection on the real stack in real time (short version of ``python -m tools.faults``).

Each case launches every service, lets Digit walk, injects the fault and checks what
docs/ARCHITECTURE.md "Failure behaviour" promises: the stack notices, by the expected
mechanism, and the robot does not fall for planner, MPC and recorder faults.
"""

from __future__ import annotations

import pytest

from tools.faults.__main__ import run_fault

pytestmark = [pytest.mark.slow, pytest.mark.realtime]


@pytest.mark.parametrize(
    "service, fault, detectors",
    [
        # SIGSTOP keeps the socket open: only the heartbeat watchdog can see it this fast
        ("planner", "stop", {"heartbeat"}),
        # the MPC's loss: walk in place and stand, no fall
        ("mpc", "kill", {"liveliness", "heartbeat"}),
        # the recorder's loss: the stack walks on and the log up to the kill is recoverable
        ("recorder", "kill", {"liveliness", "heartbeat"}),
    ],
)
def test_fault_is_detected_and_robot_stays_up(tmp_path, service, fault, detectors):
    r = run_fault(service, fault, "head_on", after_s=3.0, observe_s=4.0, out=tmp_path / f"{service}-{fault}")
    assert r.detected_ms is not None, r
    assert r.detected_by in detectors, r
    assert not r.fell, r
    if service == "mpc":
        # came to a stop instead of walking on blind: from ~0.7 m/s the step in progress, the
        # pending command's step and the deceleration take ~1 m; the last second is standing
        assert r.walked_after_m < 1.6, r
        assert r.moved_last_s_m is not None and r.moved_last_s_m < 0.1, r
    if service == "planner":
        assert r.walked_after_m > 0.3, r  # kept walking toward the goal (MPC fallback)
    if service == "recorder":
        assert "messages recovered" in r.note, r
        # log time of the last recovered message vs the kill: one 100 ms chunk at most, plus
        # scheduling slack on a loaded 2-core machine
        assert r.lost_window_ms is not None and r.lost_window_ms < 500.0, r

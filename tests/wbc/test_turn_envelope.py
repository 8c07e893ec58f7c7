"""The turn envelope: a fast step command may turn less than a slow one (AlipConfig.turn_*)."""

from __future__ import annotations

import dataclasses
import math

import pytest

from services.wbc.config import AlipConfig, WalkingConfig
from services.wbc.controller import WalkingController
from services.wbc.lockstep import LockstepSim, walking_tick
from shared.config import ConfigError, from_dict


def test_limit_is_full_when_slow_and_shrinks_linearly_to_the_ratio():
    ctrl = WalkingController(WalkingConfig())
    a = ctrl.config.alip
    full = a.max_heading_change_rad
    assert ctrl.turn_limit(0.0) == ctrl.turn_limit(a.turn_full_below_mps) == pytest.approx(full)
    assert ctrl.turn_limit(-0.3) == pytest.approx(full)  # backwards at walking pace
    assert ctrl.turn_limit(a.turn_max_speed_mps) == pytest.approx(full * a.turn_ratio_at_max_speed)
    assert ctrl.turn_limit(5.0) == pytest.approx(full * a.turn_ratio_at_max_speed)  # no extrapolation
    mid = 0.5 * (a.turn_full_below_mps + a.turn_max_speed_mps)
    assert ctrl.turn_limit(mid) == pytest.approx(full * 0.5 * (1.0 + a.turn_ratio_at_max_speed))
    speeds = [0.1 * k for k in range(12)]
    limits = [ctrl.turn_limit(v) for v in speeds]
    assert all(x >= y for x, y in zip(limits, limits[1:], strict=False))


def test_fast_walk_turns_within_the_envelope_and_counts_the_cuts():
    """15 deg steps while ramping to 0.8 m/s: each fast step turns by the envelope's limit at the
    faster of the commanded speed and the speed the last step walked, counted. Without the
    envelope (turn_ratio_at_max_speed = 1) this walk fell after 10 steps."""
    sim = LockstepSim()
    ctrl = WalkingController(WalkingConfig())
    ctrl.configure()
    assert ctrl.turn_limit(0.8) < math.radians(15.0)
    last, headings, expected, sent = -1, [], [], None
    for _ in range(int(6.0 / sim.control_dt)):
        if sim.time > 0.3 and ctrl.status.step_count != last:
            last = ctrl.status.step_count
            headings.append(ctrl.heading_des)
            if sent is not None:  # the command sent a step ago was consumed at this touchdown
                walked = ctrl.last_step.measured_speed_mps if last > 1 else 0.0
                expected.append(min(math.radians(15.0), ctrl.turn_limit(max(sent, walked))))
            sent = min(0.8, 0.2 + 0.15 * last)
            ctrl.set_step_command(sent, math.radians(15.0))
        sim.step(walking_tick(ctrl, sim))
        assert not sim.fall_status().fallen
    turns = [b - a for a, b in zip(headings[1:], headings[2:], strict=False)]
    assert max(turns) <= math.radians(15.0) + 1e-9
    fast = turns[-5:]  # the ramp reached 0.8 m/s by the 5th step
    assert fast == pytest.approx(expected[-5:], abs=1e-9)  # the cut, not a smaller turn
    assert all(t < math.radians(15.0) for t in fast)
    assert ctrl.turn_clamps > 0 and ctrl.status.turn_clamps == ctrl.turn_clamps


@pytest.mark.parametrize(
    "bad",
    [
        {"turn_full_below_mps": 1.2},  # above the speed where the ratio applies
        {"turn_ratio_at_max_speed": 0.0},
        {"turn_ratio_at_max_speed": 1.5},
    ],
)
def test_nonsense_envelopes_are_config_errors(bad: dict):
    with pytest.raises((ConfigError, ValueError)):
        from_dict({"alip": dataclasses.asdict(dataclasses.replace(AlipConfig(), **bad))}, WalkingConfig, "test")

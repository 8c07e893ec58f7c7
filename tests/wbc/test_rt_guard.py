"""The real-time guard's window rules (services/wbc/rt_guard.py), on a synthetic clock."""

from __future__ import annotations

import pytest

from services.wbc.rt_guard import RtGuard, RtGuardConfig
from shared.config import ConfigError, from_dict

MS = 1_000_000


def _feed(guard: RtGuard, t0: int, seconds: float, stale_every: int = 0, gap_at: int = -1) -> tuple[int, list[int]]:
    changes = []
    t = t0
    for i in range(int(seconds * 1000)):
        t += MS if i != gap_at else 200 * MS
        c = guard.observe(t, bool(stale_every) and i % stale_every == 0)
        if c:
            changes.append(c)
    return t, changes


def test_quiet_loop_never_trips():
    g = RtGuard(RtGuardConfig())
    _, changes = _feed(g, 0, 10.0, stale_every=50)  # 2 % stale
    assert changes == [] and not g.degraded and g.trips == 0


def test_a_stale_window_trips_and_good_windows_clear_it():
    cfg = RtGuardConfig()
    g = RtGuard(cfg)
    t, changes = _feed(g, 0, 1.0, stale_every=2)  # 50 % stale
    assert changes == [1] and g.degraded and "stale" in g.last_reason
    # a window at 10 % stale is neither bad nor good: no recovery while it lasts
    t, changes = _feed(g, t, 3.0, stale_every=10)
    assert changes == [] and g.degraded
    t, changes = _feed(g, t, cfg.window_s * (cfg.recover_windows + 1.5))
    assert changes == [-1] and not g.degraded
    assert g.trips == 1 and g.degraded_windows >= cfg.recover_windows


def test_one_long_input_gap_trips():
    g = RtGuard(RtGuardConfig())
    _, changes = _feed(g, 0, 1.0, gap_at=300)
    assert changes == [1] and "gap" in g.last_reason


def test_disabled_guard_does_nothing():
    g = RtGuard(RtGuardConfig(enabled=False))
    _, changes = _feed(g, 0, 2.0, stale_every=1)
    assert changes == [] and not g.degraded


@pytest.mark.parametrize(
    "bad", [{"window_s": 0.0}, {"recover_windows": 0}, {"good_fraction": 0.5, "bad_fraction": 0.2}, {"max_gap_s": -1.0}]
)
def test_nonsense_settings_are_config_errors(bad: dict):
    from services.wbc.config import WbcConfig

    with pytest.raises(ConfigError, match=r"service\.rt_guard\.\w+'?: (expected|must be)"):
        from_dict({"service": {"rt_guard": bad}}, WbcConfig)

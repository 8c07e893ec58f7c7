"""Loop runtime: absolute deadlines (no drift), miss accounting, statistics."""

from __future__ import annotations

import time

import numpy as np

from shared.loop import CycleStats, FixedRateLoop


class _FakeClock:
    """Monotonic ns that advance 1 us per reading, plus what the step under test "costs": the
    loop's timing logic is checked without depending on how this VM schedules the test (its host
    deschedules busy vCPUs for 25-180 ms, which made a wall-clock version of this test flaky)."""

    def __init__(self) -> None:
        self.t = 1_000_000_000

    def __call__(self) -> int:
        self.t += 1_000
        return self.t


def test_fixed_rate_loop_does_not_drift():
    clock = _FakeClock()
    starts = []

    def step(k, t):
        starts.append((k, t, clock.t))
        clock.t += 2_000_000  # each step costs 2 ms of a 5 ms period

    loop = FixedRateLoop(200.0, step, clock=clock)
    loop.run(max_ticks=100)
    ks = [k for k, _, _ in starts]
    assert ks == list(range(100))
    # scheduled times are exact multiples of the period
    assert np.allclose([t for _, t, _ in starts], np.arange(100) / 200.0)
    # 99 periods between the first and the last start: 0.495 s; sleeping a period after each step
    # would drift by the 2 ms step cost each time (0.693 s)
    span = (starts[-1][2] - starts[0][2]) / 1e9
    assert abs(span - 0.495) < 1e-4
    assert loop.stats.cycles == 100


def test_overrun_is_counted_and_schedule_skips_ahead():
    clock = _FakeClock()
    ticks = []

    def step(k, t):
        ticks.append(k)
        if k == 5:
            clock.t += 35_000_000  # this step costs 3.5 periods at 100 Hz

    loop = FixedRateLoop(100.0, step, clock=clock)
    loop.run(max_ticks=15)
    s = loop.stats
    assert s.overruns >= 1 and s.missed >= 1
    # ticks 6..8 cannot be made and are skipped instead of run in a burst
    assert ticks[6] >= 8
    snap = s.snapshot()
    assert snap.runtime_max_us > 30_000 and snap.slow


def test_cycle_stats_percentiles_and_window():
    s = CycleStats(0.001, window=64)
    t = 0
    for i in range(200):
        s.record(t, t + (100_000 if i % 10 else 2_000_000))
        t += 1_000_000
    snap = s.snapshot()
    assert snap.cycles == 200 and snap.window_cycles == 64
    assert abs(snap.runtime_p50_us - 100) < 1e-6
    assert snap.runtime_max_us == 2000
    assert snap.overruns == 20 and snap.missed_deadlines == 20
    rt, pe = s.arrays()
    assert rt.shape == (64,) and np.all(pe[1:] == 1_000_000)


def test_stop_interrupts_the_wait():
    loop = FixedRateLoop(0.5, lambda k, t: None)  # 2 s period
    t0 = time.monotonic()
    import threading

    threading.Timer(0.2, loop.stop).start()
    loop.run()
    assert time.monotonic() - t0 < 1.0

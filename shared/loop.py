"""The loop runtime: fixed-rate loops on absolute deadlines and cycle statistics.

Modelled on MIT Cheetah's PeriodicTask: one small, honest abstraction that
owns the timing, records runtime and period of every cycle into preallocated
buffers, and answers "is it slow?". Every service uses it; nothing else in the
project times loops.

- ``FixedRateLoop``: deadline k = start + k*period (no drift); sleep to just
  before the deadline, then spin 20 us (SCHED_FIFO wakes within tens of us). A cycle
  that starts more than one period late is a missed deadline: counted, and the
  schedule skips ahead instead of bursting to catch up.
- ``CycleStats``: used directly by input-driven services ("run on each
  input"): the period is the time between inputs, a miss is a runtime over
  budget or a gap over 1.5x nominal.
"""

from __future__ import annotations

import gc
import math
import os
import threading
import time
from collections.abc import Callable

import numpy as np

from shared import msgs

SLOW_PERIOD_FACTOR = 1.3  # Cheetah's isSlow(): max period > 1.3x nominal


class CycleStats:
    """Runtime/period of the last ``window`` cycles in preallocated ring buffers.

    ``record`` is O(1) and allocation-free (safe in the 1 kHz path);
    ``snapshot`` computes percentiles and is called from the diagnostics thread.
    """

    def __init__(self, nominal_period_s: float, window: int = 4096, budget_s: float | None = None) -> None:
        self.nominal_ns = int(nominal_period_s * 1e9)
        self.budget_ns = int((budget_s if budget_s is not None else nominal_period_s) * 1e9)
        self._runtime = np.zeros(window, dtype=np.int64)
        self._period = np.zeros(window, dtype=np.int64)
        self._window = window
        self._i = 0
        self.cycles = 0
        self.missed = 0
        self.overruns = 0
        self._last_start_ns = 0
        self._window_start_cycle = 0

    def record(self, start_ns: int, end_ns: int, missed: bool = False) -> None:
        runtime = end_ns - start_ns
        period = start_ns - self._last_start_ns if self._last_start_ns else self.nominal_ns
        self._last_start_ns = start_ns
        i = self._i
        self._runtime[i] = runtime
        self._period[i] = period
        self._i = i + 1 if i + 1 < self._window else 0
        self.cycles += 1
        if runtime > self.budget_ns:
            self.overruns += 1
            missed = True
        if missed:
            self.missed += 1

    @property
    def last_start_ns(self) -> int:
        """monotonic_ns of the last recorded cycle's start (0 before the first)."""
        return self._last_start_ns

    def gap_missed(self, arrival_ns: int) -> bool:
        """For input-driven loops: an input arriving > 1.5x nominal after the previous is a miss."""
        return bool(self._last_start_ns) and arrival_ns - self._last_start_ns > 1.5 * self.nominal_ns

    def snapshot(self) -> msgs.LoopStats:
        n = min(self.cycles, self._window)
        out = msgs.LoopStats(
            nominal_period_us=self.nominal_ns / 1e3,
            cycles=self.cycles,
            missed_deadlines=self.missed,
            overruns=self.overruns,
            window_cycles=n,
        )
        if n == 0:
            return out
        rt = self._runtime[:n] / 1e3
        pe = self._period[:n] / 1e3
        r50, r99 = np.percentile(rt, (50, 99))
        p50, p99 = np.percentile(pe, (50, 99))
        out.runtime_p50_us, out.runtime_p99_us, out.runtime_max_us = r50, r99, float(rt.max())
        out.period_p50_us, out.period_p99_us, out.period_max_us = p50, p99, float(pe.max())
        out.slow = bool(
            out.period_max_us > SLOW_PERIOD_FACTOR * out.nominal_period_us or out.runtime_max_us > out.nominal_period_us
        )
        return out

    def arrays(self) -> tuple[np.ndarray, np.ndarray]:
        """Copies of (runtime_ns, period_ns) for the recorded window, oldest first."""
        n = min(self.cycles, self._window)
        if self.cycles <= self._window:
            return self._runtime[:n].copy(), self._period[:n].copy()
        idx = np.r_[self._i : self._window, 0 : self._i]
        return self._runtime[idx].copy(), self._period[idx].copy()


class LatencyWindow:
    """End-to-end latencies (ns) of the last ``window`` events in a preallocated ring; O(1) record."""

    def __init__(self, name: str, window: int = 8192) -> None:
        self.name = name
        self._buf = np.zeros(window, dtype=np.int64)
        self._window = window
        self._i = 0
        self.count = 0

    def record(self, latency_ns: int) -> None:
        self._buf[self._i] = latency_ns
        self._i = self._i + 1 if self._i + 1 < self._window else 0
        self.count += 1

    def snapshot(self) -> msgs.Latency:
        n = min(self.count, self._window)
        out = msgs.Latency(name=self.name, count=self.count, window=n)
        if n:
            v = self._buf[:n] / 1e3
            out.p50_us, out.p90_us, out.p99_us = np.percentile(v, (50, 90, 99))
            out.max_us = float(v.max())
        return out


def try_realtime(priority: int = 50) -> bool:
    """Ask for SCHED_FIFO for the calling thread; False (and no change) where not permitted."""
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
        return True
    except (PermissionError, OSError, AttributeError):
        return False


def promote_other_threads(priority: int) -> int:
    """SCHED_FIFO ``priority`` for every other thread of this process; returns how many changed.

    Why: Zenoh's receive threads take the GIL for every command (decode, validate, store). At
    normal priority on a loaded machine such a thread can be preempted while it holds the GIL,
    and the SCHED_FIFO loop then waits for it for milliseconds (priority inversion through the
    GIL). These threads block on sockets, so FIFO costs nothing while they are idle.
    """
    me = threading.get_native_id()
    changed = 0
    try:
        tids = [int(t) for t in os.listdir("/proc/self/task")]
    except OSError:
        return 0
    for tid in tids:
        if tid == me:
            continue
        try:
            os.sched_setscheduler(tid, os.SCHED_FIFO, os.sched_param(priority))
            changed += 1
        except OSError:
            pass
    return changed


def promote_current_thread(priority: int) -> bool:
    """SCHED_FIFO ``priority`` for the calling thread (False if not permitted)."""
    try:
        os.sched_setscheduler(threading.get_native_id(), os.SCHED_FIFO, os.sched_param(priority))
        return True
    except (OSError, AttributeError):
        return False


class GcPauses:
    """Garbage collections per generation and the longest pause of each (via ``gc.callbacks``).

    A collection stops every thread of the process (it holds the GIL): a real-time service
    reports them so a latency spike can be told apart from a scheduling one. Collections are per
    process, so there is one instance per process (``gc_pauses()``).
    """

    def __init__(self) -> None:
        self.count = [0, 0, 0]
        self.max_pause_us = [0.0, 0.0, 0.0]
        self._t0 = 0
        gc.callbacks.append(self._on_gc)

    def _on_gc(self, phase: str, info: dict) -> None:
        if phase == "start":
            self._t0 = time.perf_counter_ns()
            return
        g = info.get("generation", 0)
        self.count[g] += 1
        pause = (time.perf_counter_ns() - self._t0) / 1e3
        if pause > self.max_pause_us[g]:
            self.max_pause_us[g] = pause

    def counters(self) -> dict[str, int]:
        out = {}
        for g in range(3):
            out[f"gc_collections_g{g}"] = self.count[g]
            out[f"gc_max_pause_us_g{g}"] = int(self.max_pause_us[g])
        return out


_GC_PAUSES: GcPauses | None = None


def gc_pauses() -> GcPauses:
    """This process's GcPauses (its gc callback is installed once, whatever creates Services)."""
    global _GC_PAUSES
    if _GC_PAUSES is None:
        _GC_PAUSES = GcPauses()
    return _GC_PAUSES


def quiet_gc() -> None:
    """Collect once, then freeze start-up objects so no full collection (25-40 ms) hits the loop."""
    gc.collect()
    gc.freeze()


class FixedRateLoop:
    """Calls ``step(tick, t_s)`` at ``rate_hz`` on absolute monotonic deadlines.

    ``t_s`` is the scheduled time of the tick since the loop started (not the
    wake-up time), so control laws see an exact period.
    """

    def __init__(
        self,
        rate_hz: float,
        step: Callable[[int, float], None],
        *,
        spin_s: float = 20e-6,
        stats: CycleStats | None = None,
        clock: Callable[[], int] = time.monotonic_ns,
    ) -> None:
        if not (rate_hz > 0 and math.isfinite(rate_hz)):
            raise ValueError(f"rate_hz must be a positive finite number, got {rate_hz}")
        self.period_ns = int(round(1e9 / rate_hz))
        self.step = step
        self.spin_ns = int(spin_s * 1e9)
        self.stats = stats or CycleStats(self.period_ns / 1e9)
        self._clock = clock
        self._stop = threading.Event()

    def stop(self) -> None:
        self._stop.set()

    @property
    def stopping(self) -> bool:
        return self._stop.is_set()

    def run(self, max_ticks: int | None = None) -> int:
        """Run until ``stop()`` (or ``max_ticks``); return the number of ticks executed."""
        clock = self._clock
        period = self.period_ns
        spin = self.spin_ns
        stats = self.stats
        start = clock()
        k = 0
        done = 0
        while not self._stop.is_set():
            deadline = start + k * period
            now = clock()
            wait = deadline - now
            if wait > spin:
                # Short waits (a 1 kHz loop's) sleep plainly: one syscall, where Event.wait builds
                # a timed lock wait in Python each tick; stop() is then seen within a period.
                # Long waits stay interruptible.
                if wait < 10_000_000:
                    time.sleep((wait - spin) / 1e9)
                elif self._stop.wait((wait - spin) / 1e9):
                    break
            while clock() < deadline:
                pass
            t0 = clock()
            late = t0 - deadline > period
            self.step(k, k * period / 1e9)
            stats.record(t0, clock(), missed=late)
            done += 1
            if max_ticks is not None and done >= max_ticks:
                break
            k += 1
            behind = clock() - (start + k * period)
            if behind > period:
                # Skip the ticks we cannot make; they are already counted as one miss.
                k += behind // period
        return done

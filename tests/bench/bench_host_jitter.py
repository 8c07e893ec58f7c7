"""Benchmark: how late a 1 kHz SCHED_FIFO loop wakes while the rest of the machine is busy.

Run:  ./stack bench-host_jitter [--seconds 8] [--hogs 0,1]
A loop pinned to CPU 0 (SCHED_FIFO 50 where permitted) sleeps to absolute 1 ms deadlines and
does 50 us of work; meanwhile N processes spin on the *other* CPU. On dedicated hardware the
hogs cannot touch the loop (another CPU, lower class). On a VM whose vCPUs the host deschedules
when the guest is busy, the loop stalls anyway: the stack's real-time figures (state -> command
p99, sim misses, DROP-class losses) are bounded by this, not by the code. Printed: median, p99,
p99.9 and max lateness, and how many wake-ups were more than 10 ms late, per hog count,
side by side in one run.
"""

from __future__ import annotations

import argparse
import multiprocessing as mp
import os
import time

import numpy as np

from shared.loop import try_realtime


def _spin(cpu: int) -> None:
    os.sched_setaffinity(0, {cpu})
    while True:
        pass


def _loop(seconds: float) -> np.ndarray:
    os.sched_setaffinity(0, {0})
    period = 1_000_000
    now = time.monotonic_ns
    n = int(seconds * 1000)
    late = np.empty(n)
    nxt = now() + period
    for i in range(n):
        delay = nxt - now()
        if delay > 0:
            time.sleep(delay / 1e9)
        t = now()
        late[i] = (t - nxt) / 1e3
        end = t + 50_000
        while now() < end:
            pass
        nxt += period
        if now() > nxt:  # overran: re-anchor rather than burst
            nxt = now() + period
    return late


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--seconds", type=float, default=8.0)
    ap.add_argument("--hogs", default="0,1", help="comma-separated numbers of spinning processes on CPU 1")
    args = ap.parse_args()
    if os.cpu_count() is None or os.cpu_count() < 2:
        raise SystemExit("needs 2 CPUs")
    rt = try_realtime(50)
    fifo = "yes" if rt else "NOT permitted (normal scheduling)"
    print(f"loop on CPU 0, SCHED_FIFO {fifo}; {args.seconds:.0f} s each")
    for hogs in (int(h) for h in args.hogs.split(",")):
        procs = [mp.Process(target=_spin, args=(1,), daemon=True) for _ in range(hogs)]
        for p in procs:
            p.start()
        try:
            late = _loop(args.seconds)
        finally:
            for p in procs:
                p.terminate()
                p.join()
        p50, p99, p999 = np.percentile(late, [50, 99, 99.9])
        print(
            f"hogs on CPU 1: {hogs}  wake-up lateness median {p50:7.1f} us  p99 {p99:9.1f} us  "
            f"p99.9 {p999:9.1f} us  max {late.max() / 1e3:7.1f} ms  >10 ms late: {int((late > 10_000).sum())}"
        )


if __name__ == "__main__":
    main()

"""Planner latency: TorchScript inference of K = 20 samples with 50 neighbours (target p99 <= 2 ms).

    .venv/bin/python tests/bench/bench_planner.py [--model services/planner/models/zara1_stl.pt] [--iters 2000]

Times (one thread, as the planner process runs) the raw scripted forward and the whole
``SocialPlanner.plan`` call (input building, sampling, STL scoring, selection). Reports wall time
and the thread's CPU time: on a shared 2-core machine the wall-time tail is mostly preemption by
other processes, which ``--fifo`` (SCHED_FIFO, as the real-time loops use; falls back with a note
when not permitted) removes. Not a pytest test: timings here are not pass/fail material.
"""

from __future__ import annotations

import argparse
import gc
import os
import time
from pathlib import Path

import numpy as np
import torch

from services.planner.social_planner import SocialPlanner


def percentiles(samples_s: list[float]) -> str:
    a = 1e3 * np.asarray(samples_s)
    return f"p50 {np.percentile(a, 50):.3f} ms  p99 {np.percentile(a, 99):.3f} ms  max {a.max():.3f} ms"


def timed(fn, iters: int) -> tuple[list[float], list[float]]:
    wall, cpu = [], []
    for _ in range(iters):
        t0, c0 = time.perf_counter(), time.thread_time()
        fn()
        cpu.append(time.thread_time() - c0)
        wall.append(time.perf_counter() - t0)
    return wall, cpu


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--model", type=Path, default=Path("services/planner/models/zara1_stl.pt"))
    ap.add_argument("--iters", type=int, default=2000)
    ap.add_argument("--neighbours", type=int, default=50)
    ap.add_argument("--samples", type=int, default=20)
    ap.add_argument("--fifo", action="store_true", help="run under SCHED_FIFO priority 10 if permitted")
    args = ap.parse_args()
    torch.set_num_threads(1)
    sched = "SCHED_OTHER"
    if args.fifo:
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(10))
            sched = "SCHED_FIFO(10)"
        except (PermissionError, OSError) as exc:
            sched = f"SCHED_OTHER (SCHED_FIFO refused: {exc})"
    planner = SocialPlanner(args.model, num_samples=args.samples, max_neighbours=args.neighbours)
    rng = np.random.default_rng(0)
    N, K = args.neighbours, args.samples
    ego = torch.from_numpy(np.cumsum(rng.normal(0, 0.2, (1, 8, 2)), axis=1).astype(np.float32))
    ego = ego - ego[:, -1:]
    neigh = torch.from_numpy(rng.uniform(-4, 4, (1, N, 8, 2)).astype(np.float32))
    mask, goal = torch.ones(1, N), torch.tensor([[5.0, 1.0]])
    z = torch.randn(1, K, planner.zdim) * planner.sigma
    module = planner.module
    with torch.no_grad():
        for _ in range(200):  # warm-up: TorchScript profiles and optimises the first calls
            module(ego, neigh, mask, goal, z)
        gc.collect()
        gc.freeze()
        raw, raw_cpu = timed(lambda: module(ego, neigh, mask, goal, z), args.iters)
    robot = np.cumsum(rng.normal(0, 0.2, (8, 2)), axis=0)
    people = robot[-1] + rng.uniform(-2.5, 2.5, (N, 8, 2))  # all within 4 m
    for _ in range(50):
        planner.plan(robot, people, robot[-1] + [5.0, 1.0])
    full, full_cpu = timed(lambda: planner.plan(robot, people, robot[-1] + [5.0, 1.0]), args.iters)
    print(
        f"model {args.model} ({args.model.stat().st_size / 1e6:.2f} MB), K={K}, neighbours={N}, 1 thread, "
        f"{sched}, load avg {os.getloadavg()[0]:.1f}"
    )
    print(f"TorchScript forward, wall      : {percentiles(raw)}")
    print(f"TorchScript forward, CPU       : {percentiles(raw_cpu)}")
    print(f"SocialPlanner.plan (all), wall : {percentiles(full)}")
    print(f"SocialPlanner.plan (all), CPU  : {percentiles(full_cpu)}")


if __name__ == "__main__":
    main()

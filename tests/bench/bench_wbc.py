"""Benchmark: WalkingController compute per 1 kHz tick (Python included), both whole-body laws side by side.

Run:  ./stack bench-wbc [--seconds 8] [--v 0.3] [--controller passivity qp]
Targets (issue 12, on the slow end of this machine kind): CPU per tick p50 <= 250 us, p99 <= 400 us.
The robot walks in lockstep MuJoCo; only the controller's step() is timed, in this thread's CPU
time (the controller's own cost) and in wall-clock time (what a real-time loop sees, includes
preemption). The laws run one after the other in this process, same seed and same walk, so
compare their ratio; absolute figures differ up to 3x between machines of this kind.
"""

from __future__ import annotations

import argparse
import dataclasses
import gc
import os
import time

import numpy as np

from services.wbc.config import CONTROLLERS, WalkingConfig
from services.wbc.controller import WalkingController
from services.wbc.gait import GaitMode
from services.wbc.lockstep import LockstepSim, walking_tick


def _time(fn, n: int = 300) -> float:
    fn()
    t = np.empty(n)
    for i in range(n):
        t0 = time.thread_time_ns()
        fn()
        t[i] = time.thread_time_ns() - t0
    return float(np.median(t) * 1e-3)


def run(controller: str, seconds: float, v: float) -> dict:
    sim = LockstepSim()
    ctrl = WalkingController(dataclasses.replace(WalkingConfig(), controller=controller))
    ctrl.configure()
    n = int(seconds / sim.control_dt)
    wall = np.empty(n)
    cpu = np.empty(n)
    standing = np.zeros(n, dtype=bool)
    last_count = -1
    gc.disable()  # the loop allocates (almost) nothing; keep collector pauses out of the figures
    try:
        for k in range(n):
            if sim.time > 0.5 and ctrl.status.step_count != last_count:
                ctrl.set_step_command(v, 0.0)
                last_count = ctrl.status.step_count
            standing[k] = ctrl.gait.mode == GaitMode.STAND
            c0 = time.thread_time_ns()
            t0 = time.perf_counter_ns()
            tau = walking_tick(ctrl, sim)
            wall[k] = (time.perf_counter_ns() - t0) * 1e-3
            cpu[k] = (time.thread_time_ns() - c0) * 1e-3
            sim.step(tau)
            if sim.fall_status().fallen:
                raise SystemExit(f"{controller}: robot fell at t = {sim.time:.2f} s")
    finally:
        gc.enable()
    walk = ~standing
    walk[: int(1.0 / sim.control_dt)] = False  # walking ticks after the first second
    dyn = ctrl.dyn
    out = {
        "controller": controller,
        "walk_ticks": int(walk.sum()),
        "cpu_p50": float(np.percentile(cpu[walk], 50)),
        "cpu_p99": float(np.percentile(cpu[walk], 99)),
        "cpu_max": float(cpu[walk].max()),
        "wall_p50": float(np.percentile(wall[walk], 50)),
        "wall_p99": float(np.percentile(wall[walk], 99)),
        "stand_cpu_p50": float(np.percentile(cpu[standing], 50)) if standing.any() else float("nan"),
        "dynamics_us": _time(lambda: dyn.update(dyn.q, dyn.v)),
    }
    law = ctrl.law
    q, dq = sim.state.q_joint.copy(), sim.state.dq_joint.copy()
    stance = (ctrl.gait.stance,)
    dyn.prepare_feet(stance, ctrl.gait.swing)
    out["law_us"] = _time(lambda: law.solve(stance, ctrl.gait.swing, ctrl.targets, q, dq))
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=8.0)
    parser.add_argument("--v", type=float, default=0.3, help="commanded speed (m/s)")
    parser.add_argument("--controller", nargs="+", choices=CONTROLLERS, default=list(CONTROLLERS))
    args = parser.parse_args()
    rows = [run(c, args.seconds, args.v) for c in args.controller]
    print(f"WalkingController.step, walking at {args.v} m/s, {args.seconds:.0f} s lockstep; CPU us per tick")
    print(f"  load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores; targets p50 <= 250, p99 <= 400")
    print("  controller   CPU p50  CPU p99  CPU max | wall p50 wall p99 | stand p50 | dynamics  law alone")
    for r in rows:
        print(
            f"  {r['controller']:10s} {r['cpu_p50']:8.0f} {r['cpu_p99']:8.0f} {r['cpu_max']:8.0f} |"
            f" {r['wall_p50']:8.0f} {r['wall_p99']:8.0f} | {r['stand_cpu_p50']:9.0f} | {r['dynamics_us']:8.0f}"
            f" {r['law_us']:9.0f}"
        )
    if len(rows) == 2:
        a, b = rows
        print(f"  ratio {a['controller']}/{b['controller']}: p50 {a['cpu_p50'] / b['cpu_p50']:.2f}, "
              f"p99 {a['cpu_p99'] / b['cpu_p99']:.2f}")  # fmt: skip


if __name__ == "__main__":
    main()

"""Benchmark: median / p99 wall time of one mj_step on robot_model/digit.xml (target median <= 60 us).

Run:  .venv/bin/python -m tests.bench.bench_mj_step [--steps N]
The robot stands under the standing controller (so contacts are active) while mj_step is timed.
"""

from __future__ import annotations

import argparse
import time

import mujoco
import numpy as np

from services.wbc.lockstep import LockstepSim
from services.wbc.standing import StandingController


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--steps", type=int, default=20000)
    args = parser.parse_args()
    sim = LockstepSim(substeps=1)
    ctrl = StandingController()
    ctrl.configure()
    times = np.empty(args.steps)
    s = sim.state
    for k in range(args.steps):
        if k % max(1, round(0.001 / sim.model.opt.timestep)) == 0:  # controller at 1 kHz
            sim.data.ctrl[:] = ctrl.step(
                s.q_joint, s.dq_joint, s.base_pos, s.base_quat_wxyz, s.base_linvel_world, s.base_angvel_body
            )
        t0 = time.perf_counter_ns()
        mujoco.mj_step(sim.model, sim.data)
        times[k] = (time.perf_counter_ns() - t0) * 1e-3
    med, p99 = np.percentile(times, [50, 99])
    print(
        f"mj_step digit.xml: nv={sim.model.nv} ncon={sim.data.ncon} dt={sim.model.opt.timestep * 1e3:.1f} ms "
        f"steps={args.steps}  median {med:.1f} us  p99 {p99:.1f} us  (target median <= 60 us)"
    )


if __name__ == "__main__":
    main()

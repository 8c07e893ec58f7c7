"""Benchmark: SimCore's per-tick cost in process (no transport), hardware model on vs off.

    .venv/bin/python -m tests.bench.bench_sim_tick [--ticks N] [--hardware on|off|both]

One tick = what the sim service does per state/command round: ``apply_command`` (a stiff joint
PD toward the stand pose, computed outside the timed region, so the robot stands and contacts
are loaded), ``step_physics`` (torque in force, mj_step) and ``fill_state`` (the RobotState
message). ``update_world`` (crowd, checks) runs too but at its own rates, so it is timed apart.
``both`` interleaves blocks of off and on ticks so a noisy shared machine biases neither side.
"""

from __future__ import annotations

import argparse
import dataclasses
import time

import numpy as np

import robot_model as rm
from services.sim.config import CrowdConfig, SimConfig
from services.sim.core import SimCore
from shared import msgs

STAND_Q = np.asarray(rm.STAND_JOINT_Q)


def make_core(hardware: bool, scenario: str) -> SimCore:
    cfg = SimConfig(crowd=CrowdConfig(scenario=scenario))
    if any(f.name == "hardware" for f in dataclasses.fields(SimConfig)):
        from robot_model.hardware import HardwareConfig

        hw = HardwareConfig() if hardware else HardwareConfig.off()
        cfg = dataclasses.replace(cfg, hardware=hw)
    elif hardware:
        raise SystemExit("this SimConfig has no hardware section")
    return SimCore(cfg)


def run(core: SimCore, ticks: int, out_tick: np.ndarray, out_world: np.ndarray, start: int) -> None:
    msg = msgs.RobotState()
    tau = np.zeros(rm.NUM_JOINTS)
    q, dq = core._q_meas, core._dq_meas  # what a controller sees (noisy with the noise model on)
    cmd = [0.0] * rm.NUM_JOINTS
    for k in range(ticks):
        np.subtract(STAND_Q, q, out=tau)
        tau *= 1000.0
        tau -= 20.0 * dq
        cmd[:] = tau.tolist()
        t0 = time.perf_counter_ns()
        core.apply_command(cmd)
        core.step_physics()
        core.fill_state(msg)
        t1 = time.perf_counter_ns()
        core.update_world()
        t2 = time.perf_counter_ns()
        out_tick[start + k] = (t1 - t0) * 1e-3
        out_world[start + k] = (t2 - t1) * 1e-3


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--ticks", type=int, default=20000)
    ap.add_argument("--block", type=int, default=2000, help="ticks per interleaved block")
    ap.add_argument("--hardware", choices=("on", "off", "both"), default="both")
    ap.add_argument("--scenario", default="dense_group")
    args = ap.parse_args()
    modes = {"on": (True,), "off": (False,), "both": (False, True)}[args.hardware]
    cores = {m: make_core(m, args.scenario) for m in modes}
    tick_us = {m: np.empty(args.ticks) for m in modes}
    world_us = {m: np.empty(args.ticks) for m in modes}
    done = 0
    while done < args.ticks:
        n = min(args.block, args.ticks - done)
        for m in modes:
            run(cores[m], n, tick_us[m], world_us[m], done)
        done += n
    for m in modes:
        c = cores[m]
        p50, p90, p99 = np.percentile(tick_us[m], (50, 90, 99))
        w50, w99 = np.percentile(world_us[m], (50, 99))
        extra = f", emf_limited_ticks {c.emf_limited_ticks}" if hasattr(c, "emf_limited_ticks") else ""
        print(
            f"hardware {'on ' if m else 'off'}: {args.ticks} ticks, apply_command+step_physics+fill_state "
            f"p50 {p50:.1f} us p90 {p90:.1f} us p99 {p99:.1f} us; update_world p50 {w50:.1f} us p99 {w99:.1f} us; "
            f"fallen {c.fallen}{extra}"
        )


if __name__ == "__main__":
    main()

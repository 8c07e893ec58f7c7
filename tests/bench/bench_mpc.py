"""MPC solve-time benchmark on closed-loop problems from real ETH/UCY scenes.

Every MPC call of the Fig. 4b substitution episodes (LIP robot replacing one
pedestrian, 10 Hz re-plans, N = limits.horizon_steps = 8) is timed from the
start to the end of ``LipSqpMpc.solve`` (all SQP iterations, QP assembly,
rollouts and result packaging; the planner is not timed). Episodes cycle over
the five test scenes until ``--calls`` problems were solved.

    .venv/bin/python tests/bench/bench_mpc.py [--calls 3000] [--planner straight|stl|nostl] [--realtime] [--json]

The measured time includes the scheduler's preemptions: on a loaded shared
machine run it a few times, and with ``--realtime`` (the solve under
SCHED_FIFO, as the service loop runs it where permitted).

Targets (issue): median <= 1 ms, p99 <= 3 ms on this machine (2 shared vCPUs).
"""

from __future__ import annotations

import argparse
import gc
import json
import os
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))

from crowd_data.eth_ucy import SPLITS  # noqa: E402
from crowd_data.substitution import pick_substitutions  # noqa: E402
from offline.mpc import eval_lip  # noqa: E402
from offline.mpc.scenes import load_test_scenes  # noqa: E402
from services.mpc.config import load_mpc_config  # noqa: E402
from services.mpc.core import MpcCore  # noqa: E402
from shared.limits import load_limits  # noqa: E402
from shared.loop import try_realtime  # noqa: E402

#: the ETH/UCY data root: --data, else $ETH_UCY
DEFAULT_DATA = os.environ.get("ETH_UCY")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", type=Path, default=DEFAULT_DATA, required=DEFAULT_DATA is None,
                    help="ETH/UCY data root (default: $ETH_UCY)")  # fmt: skip
    ap.add_argument("--calls", type=int, default=3000, help="minimum number of timed MPC calls")
    ap.add_argument("--planner", default="straight", help="straight (stand-in), stl or nostl")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--json", action="store_true", help="print the figures as one JSON line")
    ap.add_argument(
        "--realtime",
        action="store_true",
        help="run each timed solve under SCHED_FIFO, as the deployed service loop does (shared.loop.try_realtime)",
    )
    args = ap.parse_args(argv)

    limits, cfg = load_limits(), load_mpc_config()
    core = MpcCore(limits, cfg)
    scenes = {s: load_test_scenes(args.data, s) for s in SPLITS}
    rng = np.random.default_rng(args.seed)
    queue = []
    for split, sc in scenes.items():
        queue += [(split, si, ti) for si, ti in pick_substitutions([s.tracks for s in sc], 200, rng)]
    order = rng.permutation(len(queue))  # interleave scenes
    planners = {}
    gc.collect()
    gc.freeze()  # as the service does after start-up: no gc pauses in loops (docs/ARCHITECTURE.md)
    realtime = False
    if args.realtime:
        # only the solve runs at real-time priority (the episode simulation around it stays normal),
        # so a long benchmark never hogs a core that other people share
        solve = core.mpc.solve
        realtime = try_realtime()
        if realtime:
            os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))

            def rt_solve(prob, _solve=solve):
                os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(50))
                try:
                    return _solve(prob)
                finally:
                    os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))

            core.mpc.solve = rt_solve

    times, iters, peds, infeasible, episodes = [], [], [], 0, 0
    t_wall = time.perf_counter()
    for qi in order:
        split, si, ti = queue[qi]
        sc = scenes[split][si]
        if args.planner == "straight":
            tr = sc.tracks[ti]
            mean = tr.path_length_m / max(tr.duration_s, 1e-6)
            speed = min(max(mean, 0.3), limits.v_sag_max_mps / core.model.touchdown_to_mean_speed)
            planner = eval_lip.straight_line_planner(limits, speed, core.N)
        else:
            if split not in planners:
                planners[split] = eval_lip.learned_planner(eval_lip.MODELS_DIR / f"{split}_{args.planner}.pt")
            planner = planners[split]
            if planner is None:
                continue
        log = []
        orig = core.step

        def timed_step(state, _orig=orig, _log=log):
            cmd = _orig(state)
            _log.append((cmd.solve_time_us, cmd.sqp_iterations, cmd.pedestrians_considered, cmd.infeasible))
            return cmd

        core.step = timed_step
        eval_lip.run_episode(sc, ti, core, planner, split, args.planner)
        core.step = orig
        episodes += 1
        for us, it, n, inf in log:
            times.append(us)
            iters.append(it)
            peds.append(n)
            infeasible += inf
        if len(times) >= args.calls:
            break
    wall = time.perf_counter() - t_wall
    t = np.asarray(times)
    out = {
        "calls": len(t),
        "episodes": episodes,
        "planner": args.planner + (" (STAND-IN)" if args.planner == "straight" else ""),
        "horizon_steps": core.N,
        "median_us": float(np.median(t)),
        "p90_us": float(np.percentile(t, 90)),
        "p99_us": float(np.percentile(t, 99)),
        "max_us": float(t.max()),
        "mean_sqp_iterations": float(np.mean(iters)),
        "mean_pedestrians": float(np.mean(peds)),
        "max_pedestrians": int(np.max(peds)),
        "infeasible_calls": int(infeasible),
        "load_avg_1min": os.getloadavg()[0],
        "sched_fifo": realtime,
        "wall_s": wall,
    }
    if args.json:
        print(json.dumps(out))
    else:
        print(
            f"MPC solve time, N={out['horizon_steps']}, {out['calls']} closed-loop calls from {episodes} "
            f"ETH/UCY substitutions (planner {out['planner']}):"
        )
        print(
            f"  median {out['median_us']:.0f} us   p90 {out['p90_us']:.0f} us   p99 {out['p99_us']:.0f} us   "
            f"max {out['max_us']:.0f} us"
        )
        print(
            f"  SQP iterations mean {out['mean_sqp_iterations']:.2f}; barrier pedestrians mean "
            f"{out['mean_pedestrians']:.1f}, max {out['max_pedestrians']}; infeasible calls {infeasible}"
        )
        print(
            f"  1-min load average during the run: {out['load_avg_1min']:.2f} (2 vCPUs shared); "
            f"solve under SCHED_FIFO: {'yes' if realtime else 'no'}"
        )
        ok = out["median_us"] <= 1000 and out["p99_us"] <= 3000
        print(f"  targets median <= 1000 us, p99 <= 3000 us: {'MET' if ok else 'NOT MET'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

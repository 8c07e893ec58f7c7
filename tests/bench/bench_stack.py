"""Benchmark: the whole real-time stack with each whole-body law, side by side, in one run.

    ./stack bench-stack [--scenario head_on] [--seed 0] [--runs 1] [--controller passivity qp]
                        [--transport link zenoh]

Each run is the demo's episode (tools/demo/episode.py: router, recorder, sim, wbc, mpc,
planner, viz, goal, in real time), same scenario and seed, laws alternating so both see the same
machine. Printed per law: goal reached and time, CPU per process (vCPU, from the first robot pose
to the end), state -> joint command latency (headers: WBC publish - state publish; and as the sim
sees it: command arrival - state stamp), and what degraded. Compare the ratios: machines of this
kind differ up to 3x. ``--transport link zenoh`` compares the sim <-> WBC pair over the low-level
link (UDP, shared/lowlevel.py; the default stack) with the same pair over Zenoh.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))

from services.wbc.config import CONTROLLERS  # noqa: E402
from tools.demo.episode import EpisodeSpec, control_latency_us, run_episode  # noqa: E402

TRANSPORTS = ("link", "zenoh")


def one(controller: str, transport: str, scenario: str, seed: int, out: Path) -> dict:
    spec = EpisodeSpec(scenario=scenario, seed=seed, mode="realtime", controller=controller, link=transport == "link")
    result, _ = run_episode(spec, out)
    lat = control_latency_us(result.mcap)
    sim_lat = result.loop.get("sim", {}).get("latency:state->cmd", {})
    return {
        "controller": controller,
        "transport": transport,
        "variant": f"{controller}/{transport}",
        "goal": result.goal_reached,
        "time_to_goal_s": result.time_to_goal_s,
        "falls": result.falls,
        "cpu": result.cpu_vcpu,
        "hdr_p50": lat.get("p50", float("nan")),
        "hdr_p99": lat.get("p99", float("nan")),
        "sim_p50": sim_lat.get("p50_us", float("nan")),
        "sim_p99": sim_lat.get("p99_us", float("nan")),
        "wbc_runtime_p50": result.loop.get("wbc", {}).get("runtime_p50_us", float("nan")),
        "degradation": result.degradation,
    }


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="head_on")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--runs", type=int, default=1, help="runs per law (alternating)")
    ap.add_argument("--controller", nargs="+", choices=CONTROLLERS, default=list(CONTROLLERS))
    ap.add_argument("--transport", nargs="+", choices=TRANSPORTS, default=["link"], help="sim <-> WBC carrier")
    args = ap.parse_args()
    rows = []
    variants = [(c, t) for c in args.controller for t in args.transport]
    with tempfile.TemporaryDirectory() as tmp:
        for k in range(args.runs):
            for c, t in variants:
                rows.append(one(c, t, args.scenario, args.seed, Path(tmp) / f"{c}-{t}-{k}"))
                r = rows[-1]
                print(
                    f"[bench-stack] {c}/{t} run {k}: goal {r['goal']}, CPU total {r['cpu'].get('total', 0):.2f}",
                    flush=True,
                )
    print(f"\nwhole stack in real time, scenario {args.scenario}, seed {args.seed}; load avg {os.getloadavg()[0]:.1f}")
    procs = sorted({p for r in rows for p in r["cpu"] if p != "total"}, key=lambda p: -rows[0]["cpu"].get(p, 0))
    head = "law/transport    goal  t_goal  falls | " + " ".join(f"{p[:8]:>8s}" for p in procs) + "    total |"
    print(head + " hdr p50  hdr p99 | sim p50  sim p99 | wbc run p50 (us)")
    for r in rows:
        cpu = " ".join(f"{r['cpu'].get(p, 0):8.2f}" for p in procs)
        t = f"{r['time_to_goal_s']:6.1f}" if r["time_to_goal_s"] is not None else "     -"
        print(
            f"{r['variant']:16s} {('yes' if r['goal'] else 'NO'):>4s} {t} {r['falls']:6d} | {cpu} "
            f"{r['cpu'].get('total', 0):8.2f} | {r['hdr_p50']:7.0f} {r['hdr_p99']:8.0f} | {r['sim_p50']:7.0f} "
            f"{r['sim_p99']:8.0f} | {r['wbc_runtime_p50']:7.0f}"
        )
        for why in r["degradation"]:
            print(f"    {why}")
    for field, values in (("controller", args.controller), ("transport", args.transport)):
        if len(values) != 2:
            continue
        a = [r for r in rows if r[field] == values[0]]
        b = [r for r in rows if r[field] == values[1]]
        for name in ("wbc", "sim", "recorder", "total"):
            ra = sum(r["cpu"].get(name, 0) for r in a) / len(a)
            rb = sum(r["cpu"].get(name, 0) for r in b) / len(b)
            print(f"CPU {name}: {values[0]}/{values[1]} = {ra / max(rb, 1e-9):.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

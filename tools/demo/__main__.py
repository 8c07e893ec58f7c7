"""The main job: the whole stack walks Digit through a crowd scenario to its goal.

    ./stack demo [--scenario head_on] [--planner stl|nostl] [--mode realtime|lockstep]
                 [--duration 60] [--dataset FILE [--dataset-start 40 | --replace-ped ID]] [--out logs/demo-...]

Launches router, recorder, sim, wbc, mpc, planner and goal (tools/demo/stack.toml),
records everything to MCAP under logs/, and ends with a summary (goal, time to goal,
closest pedestrian, collisions, falls, loop latency per service) and a PNG of the episode.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

from crowd_data.substitution import read_tracks, substitution
from services.sim.scenario import list_scenarios, load_scenario
from tools.demo.episode import EpisodeSpec, control_latency_us, latency_report, run_episode
from tools.demo.plot import plot_episode


def substituted(spec: EpisodeSpec, ped_id: int) -> EpisodeSpec:
    """``spec`` with Digit in pedestrian ``ped_id``'s place (paper Sec. IV-C): their start and goal,
    the replay from their start instant, without them."""
    if not spec.dataset:
        raise ValueError("needs --dataset")
    tracks = read_tracks(spec.dataset)
    index = next((i for i, t in enumerate(tracks) if t.ped_id == ped_id), None)
    if index is None:
        ids = [t.ped_id for t in tracks]
        raise ValueError(f"pedestrian {ped_id} not in {spec.dataset} (ids {min(ids)}..{max(ids)})")
    return spec.substituting(substitution(tracks, index))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="head_on", help=f"one of {list_scenarios()} or a scenario TOML path")
    ap.add_argument("--planner", default="stl", help="stl | nostl | path to a TorchScript planner")
    ap.add_argument("--planner-split", default="zara1", help="which split's trained model to use")
    ap.add_argument("--mode", choices=("realtime", "lockstep"), default="realtime")
    ap.add_argument("--duration", type=float, default=60.0, help="time limit in simulation seconds")
    ap.add_argument("--dataset", default="", help="ETH/UCY scene file: replay its pedestrians")
    ap.add_argument("--dataset-start", type=float, default=0.0)
    ap.add_argument(
        "--replace-ped",
        type=int,
        default=None,
        metavar="ID",
        help="with --dataset: Digit takes this pedestrian's place (their start, their goal; left out of the replay)",
    )
    ap.add_argument("--controller", choices=("passivity", "qp"), default="", help="WBC law (default: passivity)")
    ap.add_argument("--out", type=Path, default=None)
    args = ap.parse_args(argv)
    try:
        scen = load_scenario(args.scenario)
    except (ValueError, FileNotFoundError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    out = args.out or Path("logs") / f"demo-{time.strftime('%Y%m%d-%H%M%S')}"
    spec = EpisodeSpec(
        scenario=args.scenario,
        planner=args.planner,
        planner_split=args.planner_split,
        mode=args.mode,
        time_limit_s=args.duration,
        dataset=args.dataset,
        dataset_start_s=args.dataset_start,
        controller=args.controller,
    )
    if args.replace_ped is not None:
        try:
            spec = substituted(spec, args.replace_ped)
        except (ValueError, OSError) as exc:
            print(f"error: --replace-ped: {exc}", file=sys.stderr)
            return 2
    if not spec.model_path().is_file():
        print(f"error: planner model not found: {spec.model_path()}", file=sys.stderr)
        return 2
    goal = tuple(spec.robot().goal_m)
    print(f"[demo] scenario {args.scenario}: {scen.description}")
    print(f"[demo] planner {spec.model_path().name}, {args.mode} mode, logs in {out}")
    last = [0.0]

    def progress(mon) -> None:
        now = time.monotonic()
        if now - last[0] < 2.0 or not mon.robot_xy:
            return
        last[0] = now
        _, x, y = mon.robot_xy[-1]
        print(
            f"[demo] t={mon.elapsed():5.1f} s  robot ({x:5.2f}, {y:5.2f})  to goal "
            f"{math.hypot(goal[0] - x, goal[1] - y):4.1f} m  closest person {mon.min_dist:4.2f} m",
            flush=True,
        )

    t0 = time.monotonic()
    result, monitor = run_episode(spec, out, quiet=False, progress=progress)
    png = plot_episode(monitor, goal, out / "episode.png", f"{args.scenario} - {spec.model_path().stem}")
    lat = latency_report(result.mcap, out)
    print()
    print("=" * 72)
    print(
        f"goal reached     : {'yes' if result.goal_reached else 'NO'}"
        + (f" in {result.time_to_goal_s:.1f} s (sim)" if result.time_to_goal_s is not None else "")
    )
    print(f"success          : {'yes' if result.success else 'NO'}")
    print(f"closest person   : {result.min_distance_m:.2f} m (centre to centre)")
    print(f"collisions, falls: {result.collisions}, {result.falls}")
    print(f"path length ratio: {result.path_length_ratio:.2f}" if result.path_length_ratio else "path length ratio: -")
    print("loop latency per service (runtime p50 / p99, us; misses):")
    for name, s in result.loop.items():
        print(f"  {name:9s} {s['runtime_p50_us']:8.0f} {s['runtime_p99_us']:8.0f}   {s['missed']}")
    for chain in lat.get("chains", []):
        st = chain.get("end_to_end_us") or {}
        if st.get("n"):
            print(
                f"  chain {chain.get('name', '?')}: p50 {st.get('p50', 0):.0f} us, p99 {st.get('p99', 0):.0f} us"
                f" (n={st.get('n')})"
            )
    if "error" in lat:
        print(f"  latency tool: {lat['error']}")
    ctl = control_latency_us(result.mcap)
    if ctl:
        print(
            f"state->joint command (WBC publish - state publish, headers): p50 {ctl['p50']:.0f} us, "
            f"p99 {ctl['p99']:.0f} us, max {ctl['max']:.0f} us, {100 * ctl['over_1ms']:.2f}% over 1 ms (n={ctl['n']})"
        )
    sim_lat = result.loop.get("sim", {}).get("latency:state->cmd")
    if sim_lat:
        print(
            f"state->joint command as the sim sees it (command arrival - state stamp, last {sim_lat['window']}): "
            f"p50 {sim_lat['p50_us']:.0f} us, p99 {sim_lat['p99_us']:.0f} us, max {sim_lat['max_us']:.0f} us"
        )
    if result.cpu_vcpu:
        parts = ", ".join(f"{k} {v:.2f}" for k, v in result.cpu_vcpu.items() if k != "total")
        print(f"CPU (vCPU, first pose to end): total {result.cpu_vcpu['total']:.2f} = {parts}")
    for why in result.degradation:
        print(f"degraded         : {why}")
    print(f"episode plot     : {png}")
    print(f"MCAP log         : {result.mcap or '-'}")
    print(
        f"episode digest   : {result.digest or '-'}"
        + ("  (lockstep: the same seed and config give the same)" if args.mode == "lockstep" else "")
    )
    print(f"wall time        : {time.monotonic() - t0:.1f} s")
    if result.error:
        print(f"error            : {result.error}")
    return 0 if result.success else 1


if __name__ == "__main__":
    sys.exit(main())

"""Scenario evaluation: many lockstep episodes of the whole stack, both planners, same seeds.

    python -m tools.evaluate [--scenarios head_on,crossing,...] [--planners stl,nostl]
                                [--seeds 5] [--workers 2] [--time-limit 60] [--out logs/eval-...]
    python -m tools.evaluate --dataset $ETH_UCY [--splits eth,hotel,...]
                                [--episodes 2] [--planners stl,nostl] [--workers 2] [--time-limit 60]
    ... [--mpc-bounds conservative,relaxed,walkable]

Every (scenario, seed) runs once per planner, so the planners face the same episodes.
Episodes run in parallel worker processes (each one launches its own stack on its own
router port and namespace). Writes ``results.jsonl`` (one line per episode), ``summary.md``
(the table, metric definitions in the README) and ``fig4cd.png`` (CoM trajectory,
commanded velocity and heading change, STL vs no-STL, paper Fig. 4c/d style).

``--dataset``: ETH/UCY substitution episodes instead (paper Sec. IV-C, tools/evaluate/eth_ucy.py):
Digit replaces one pedestrian of a test recording (start and goal from that person's track,
the person removed from the replay), ``--episodes`` people per split, each episode once per
planner; ``--time-limit`` caps the per-episode limit. Writes ``results.jsonl``, ``eth_ucy.md``
and ``fig4cd_eth_ucy.png``.

``--mpc-bounds``: MPC bound arms of the paper's Remark 1 (tools/evaluate/arms.py; default
``conservative`` alone, the shipped MPC config). Every (episode, planner) runs once per arm; rows
carry ``mpc_bounds``, the tables group by planner x bounds, and with more than one arm the run also
writes ``remark1.md`` and ``remark1.png``. Every table cell is ``value [95 % CI]`` (bootstrap over
episodes); ``python -m tools.evaluate.report --rescore DIR`` re-tables an older run from its traces.
"""

from __future__ import annotations

import argparse
import concurrent.futures as cf
import json
import multiprocessing as mp
import os
import signal
import sys
import threading
import time
from pathlib import Path

from tqdm import tqdm

from services.sim.scenario import list_scenarios
from tools.demo.episode import EpisodeSpec
from tools.evaluate.arms import CONSERVATIVE, arm_overrides, parse_arms
from tools.evaluate.eth_ucy import episode_spec, substitution_episodes
from tools.evaluate.report import closest_pair, write_figures, write_tables
from tools.evaluate.runner import run_job, worker_init


def main(argv: list[str] | None = None) -> int:
    default_scenarios = [s for s in list_scenarios() if s != "ci_short"]
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenarios", default=",".join(default_scenarios))
    ap.add_argument("--planners", default="stl,nostl")
    ap.add_argument(
        "--planner-split",
        default=None,
        help="planner model <split>_<planner>.pt (default zara1; with an ETH/UCY root: each split's own)",
    )
    ap.add_argument("--seeds", type=int, default=5, help="episodes per scenario and planner")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument(
        "--time-limit",
        type=float,
        default=60.0,
        help="simulation seconds per episode (with --dataset: the cap of the per-episode limit)",
    )
    ap.add_argument(
        "--dataset",
        default="",
        help="ETH/UCY root (or one trajectory file): substitution episodes, Digit replaces one pedestrian",
    )
    ap.add_argument(
        "--episodes",
        "--episodes-per-split",
        "--episodes-per-scene",
        type=int,
        default=2,
        help="with --dataset: substituted people per split (per file when --dataset is a file)",
    )
    ap.add_argument("--splits", default="", help="with --dataset: comma-separated splits (default all five)")
    ap.add_argument("--seed", type=int, default=0, help="with --dataset: seed of the choice of people")
    ap.add_argument(
        "--mpc-bounds",
        default=CONSERVATIVE,
        help="MPC bound arms, comma-separated (conservative, relaxed, walkable: tools/evaluate/arms.py)",
    )
    ap.add_argument("--out", type=Path, default=None)
    args = ap.parse_args(argv)
    planners = [p for p in args.planners.split(",") if p]
    try:
        arms = parse_arms(args.mpc_bounds)
    except ValueError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    out = args.out or Path("logs") / f"eval-{time.strftime('%Y%m%d-%H%M%S')}"
    if args.dataset:
        try:
            episodes = substitution_episodes(
                args.dataset,
                args.episodes,
                [s for s in args.splits.split(",") if s] or None,
                seed=args.seed,
                cap_s=args.time_limit,
            )
        except (OSError, ValueError) as exc:
            print(f"error: {exc}", file=sys.stderr)
            return 2
        if not episodes:
            print(f"error: no eligible pedestrian in {args.dataset}", file=sys.stderr)
            return 2
        root = Path(args.dataset).is_dir()
        jobs = []
        # arm by arm, and within an arm round-robin over the splits: a sweep stopped early has whole
        # arms first and every split in what it has
        order = sorted(episodes, key=lambda e: (e.index, e.split))
        for arm in arms:
            for ep in order:
                for planner in planners:
                    split = args.planner_split or (ep.split if root else "zara1")
                    spec = episode_spec(
                        ep,
                        planner,
                        split,
                        wall_timeout_s=max(300.0, 10.0 * ep.time_limit_s),
                        overrides=arm_overrides(arm),
                    )
                    if not spec.model_path().is_file():
                        print(f"error: planner model not found: {spec.model_path()}", file=sys.stderr)
                        return 2
                    jobs.append((spec, str(out / f"{ep.name}-{planner}{_arm_suffix(arm)}"), ep.meta() | _arm_meta(arm)))
        out.mkdir(parents=True, exist_ok=True)
        results = _run(jobs, out, args.workers)
        text, tables = write_tables(out, results, dataset=True)
        figs = write_figures(out, results, name="fig4cd_eth_ucy.png", choose=closest_pair)
        print(text)
        print(f"results: {out / 'results.jsonl'}; tables and figures: {', '.join(str(f) for f in tables + figs)}")
        return _exit_code()
    scenarios = [s for s in args.scenarios.split(",") if s]
    unknown = [s for s in scenarios if s not in list_scenarios() and not Path(s).is_file()]
    if unknown:
        print(f"error: unknown scenarios {unknown}; shipped: {list_scenarios()}", file=sys.stderr)
        return 2
    jobs = []
    for scen in scenarios:
        for seed in range(args.seeds):
            for planner in planners:
                for arm in arms:
                    spec = EpisodeSpec(
                        scenario=scen,
                        planner=planner,
                        planner_split=args.planner_split or "zara1",
                        mode="lockstep",
                        time_limit_s=args.time_limit,
                        seed=seed,
                        overrides=arm_overrides(arm),
                    )
                    if not spec.model_path().is_file():
                        print(f"error: planner model not found: {spec.model_path()}", file=sys.stderr)
                        return 2
                    name = f"{Path(scen).stem}-{planner}-s{seed}{_arm_suffix(arm)}"
                    # scenario and seed too: a row of an episode that broke still lands in its group
                    jobs.append((spec, str(out / name), {"scenario": scen, "seed": seed, **_arm_meta(arm)}))
    out.mkdir(parents=True, exist_ok=True)
    results = _run(jobs, out, args.workers)
    table, tables = write_tables(out, results, dataset=False)
    figs = write_figures(out, results)
    print(table)
    print(f"results: {out / 'results.jsonl'}; tables and figures: {', '.join(str(f) for f in tables + figs)}")
    return _exit_code()


def _arm_suffix(arm: str) -> str:
    """Episode folder suffix: none for the shipped bounds (folders named as before), else the arm."""
    return "" if arm == CONSERVATIVE else f"-{arm}"


def _arm_meta(arm: str) -> dict:
    return {"mpc_bounds": arm}


_signalled: list[int] = []  # the signal that stopped the evaluation, if one did


def _exit_code() -> int:
    """0, or 128 + the signal that stopped the run (what a shell reports for a killed job)."""
    return 128 + _signalled[0] if _signalled else 0


STOP_GRACE_S = 4.0  # SIGINT/SIGTERM: workers get this long to stop their stacks, then SIGKILL


def _run(jobs: list[tuple], out: Path, workers: int) -> list[dict]:
    """All episodes in ``workers`` processes, one progress bar; results.jsonl written as they finish.

    SIGINT/SIGTERM stop the whole tree within 5 s: pending episodes are cancelled, each worker is
    told to stop (its running episode ends as ``interrupted`` and its stack is stopped; it then
    exits instead of taking the next job), and workers still there after ``STOP_GRACE_S`` are
    killed (their launchers' stacks follow through PDEATHSIG)."""
    results: list[dict] = []
    ctx = mp.get_context("spawn")
    stop = threading.Event()

    def on_signal(signum: int, _frame: object) -> None:
        _signalled.append(signum)
        stop.set()

    previous = {sig: signal.signal(sig, on_signal) for sig in (signal.SIGINT, signal.SIGTERM)}
    pool = cf.ProcessPoolExecutor(max_workers=workers, mp_context=ctx, initializer=worker_init)
    try:
        with (out / "results.jsonl").open("w") as fh:
            futures = {pool.submit(run_job, job): job for job in jobs}
            pending = set(futures)
            bar = tqdm(total=len(futures), desc="episodes", unit="ep")
            while pending and not stop.is_set():
                done, pending = cf.wait(pending, timeout=0.2, return_when=cf.FIRST_COMPLETED)
                for fut in done:
                    results.append(_row(fut, futures[fut]))
                    fh.write(json.dumps(results[-1], default=float) + "\n")
                    fh.flush()
                    bar.update(1)
                    ok = sum(1 for x in results if x.get("success"))
                    bar.set_postfix(success=f"{ok}/{len(results)}")
            bar.close()
    finally:
        if stop.is_set():
            _stop_workers(pool)
            print(f"evaluation stopped: {len(results)} of {len(jobs)} episodes done", file=sys.stderr)
        pool.shutdown(wait=not stop.is_set(), cancel_futures=True)
        for sig, handler in previous.items():
            signal.signal(sig, handler)
    return results


def _row(fut: cf.Future, job: tuple) -> dict:
    try:
        return fut.result()
    except Exception as exc:  # noqa: BLE001 - one broken episode must not lose the others
        r = {"error": f"{type(exc).__name__}: {exc}", "success": False, "planner": job[0].planner}
        r["end_reason"] = "error"
        if len(job) > 2:
            r.update(job[2])
        return r


def _stop_workers(pool: cf.ProcessPoolExecutor) -> None:
    procs = list(getattr(pool, "_processes", {}).values())
    for p in procs:
        if p.is_alive():
            os.kill(p.pid, signal.SIGTERM)
    end = time.monotonic() + STOP_GRACE_S
    for p in procs:
        p.join(max(0.0, end - time.monotonic()))
    for p in procs:
        if p.is_alive():
            p.kill()
            p.join(1.0)


if __name__ == "__main__":
    sys.exit(main())

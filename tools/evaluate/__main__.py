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

``--rerun DIR [--episode N] [--realtime]``: run episode N of the sweep in DIR again from its
stored spec and check it reproduces its digest (tools/evaluate/rerun.py; without ``--episode``:
list the sweep's episodes).

``--ray [ADDRESS]``: the episodes as Ray tasks instead of local processes, on a local Ray or on
the cluster at ADDRESS; same rows, same tables (tools/evaluate/backends.py).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

from services.sim.scenario import list_scenarios
from shared.machine import facts_line
from tools.demo.episode import EpisodeSpec
from tools.evaluate.arms import CONSERVATIVE, arm_overrides, parse_arms
from tools.evaluate.backends import PoolBackend, RayBackend, run_jobs, signalled
from tools.evaluate.eth_ucy import episode_spec, substitution_episodes
from tools.evaluate.report import closest_pair, provenance, write_figures, write_tables
from tools.evaluate.rerun import rerun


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
    ap.add_argument(
        "--ray",
        nargs="?",
        const="",
        default=None,
        metavar="ADDRESS",
        help="episodes as Ray tasks (pip install '.[ray]'): a local Ray with --workers CPUs, or the cluster "
        "at ADDRESS (tools/evaluate/backends.py)",
    )
    ap.add_argument("--rerun", type=Path, default=None, metavar="DIR", help="run an episode of the sweep in DIR again")
    ap.add_argument("--episode", type=int, default=None, metavar="N", help="with --rerun: which episode (see the list)")
    ap.add_argument(
        "--realtime", action="store_true", help="with --rerun: then run it in real time too, for comparison"
    )
    ap.add_argument("--out", type=Path, default=None)
    ap.add_argument(
        "--resume", action="store_true", help="with --out: keep the episodes its results.jsonl has, run the rest"
    )
    args = ap.parse_args(argv)
    if args.rerun is not None:
        return rerun(args.rerun, args.episode, args.realtime, args.out)
    facts = facts_line()  # the machine as the run starts, for its results files
    command = "python -m tools.evaluate " + " ".join(sys.argv[1:] if argv is None else argv)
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
        results = _run(jobs, out, args.workers, args.ray, args.resume)
        text, tables = write_tables(out, results, dataset=True, header=provenance(command, facts, results))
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
    results = _run(jobs, out, args.workers, args.ray, args.resume)
    table, tables = write_tables(out, results, dataset=False, header=provenance(command, facts, results))
    figs = write_figures(out, results)
    print(table)
    print(f"results: {out / 'results.jsonl'}; tables and figures: {', '.join(str(f) for f in tables + figs)}")
    return _exit_code()


def _arm_suffix(arm: str) -> str:
    """Episode folder suffix: none for the shipped bounds (folders named as before), else the arm."""
    return "" if arm == CONSERVATIVE else f"-{arm}"


def _arm_meta(arm: str) -> dict:
    return {"mpc_bounds": arm}


def _exit_code() -> int:
    """0, or 128 + the signal that stopped the run (what a shell reports for a killed job)."""
    return 128 + signalled[0] if signalled else 0


def _run(
    jobs: list[tuple], out: Path, workers: int, ray_address: str | None = None, resume: bool = False
) -> list[dict]:
    """All episodes in ``workers`` local processes, or as Ray tasks (``ray_address``: "" = a local Ray).
    ``resume``: keep the episodes ``out/results.jsonl`` already has (not the errored or
    interrupted ones), run only the others, and append them."""
    done: list[dict] = []
    if resume:
        done = finished_rows(out / "results.jsonl")
        have = {r.get("log_dir") for r in done}
        jobs = [j for j in jobs if j[1] not in have]
        print(f"resuming: {len(done)} episodes done, {len(jobs)} to run", file=sys.stderr)
    backend = PoolBackend(workers) if ray_address is None else RayBackend(ray_address, workers)
    return done + run_jobs(jobs, out, backend, append=resume)


def finished_rows(path: Path) -> list[dict]:
    """The rows of a results.jsonl whose episode ran to its end (a damaged line is skipped)."""
    rows = []
    if path.is_file():
        for line in path.read_text().splitlines():
            try:
                r = json.loads(line)
            except ValueError:
                continue
            if isinstance(r, dict) and r.get("end_reason") not in ("error", "interrupted", None) and r.get("log_dir"):
                rows.append(r)
    return rows


if __name__ == "__main__":
    sys.exit(main())

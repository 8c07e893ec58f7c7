"""Benchmark: how fast lockstep runs one demo episode: simulation seconds per wall second and per
CPU second, this checkout beside an earlier revision, in one run.

    ./stack bench-lockstep [--scenario head_on] [--duration 60] [--runs 1] [--baseline REV]

Each run is the demo's episode in lockstep (tools/demo/episode.py, the whole stack, recorded).
The span measured is from the first robot pose to the last one the recorder wrote (MCAP log
times, wall clock), so start-up and shutdown are left out and the same yardstick serves any
revision. CPU is the stack's, per process (the demo's own report, first pose to end).
``--baseline REV`` runs the same episode with REV's code (a temporary ``git worktree``), runs
alternating, so both see the same machine. Real time is 1.0 sim s per wall s.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(REPO))

from shared.machine import facts_line  # noqa: E402

#: runs one episode with the code of the current directory and prints its result as JSON
EPISODE = """
import dataclasses, json, sys
from pathlib import Path
from tools.demo.episode import EpisodeSpec, run_episode
spec = EpisodeSpec(scenario=sys.argv[1], mode="lockstep", time_limit_s=float(sys.argv[2]), wall_timeout_s=900.0)
r, _ = run_episode(spec, Path(sys.argv[3]))
print("RESULT " + json.dumps(dataclasses.asdict(r), default=float))
"""


def pose_span(mcaps: list[Path]) -> float:
    """Wall seconds between the first and the last recorded robot pose (recorder log times; the
    recorder rotates files, so over all of them)."""
    from mcap.reader import make_reader

    first = last = None
    for path in mcaps:
        with open(path, "rb") as fh:
            for _schema, channel, message in make_reader(fh).iter_messages(topics=None):
                if channel.topic.endswith("/state/pose"):
                    t = message.log_time
                    first = t if first is None else min(first, t)
                    last = t if last is None else max(last, t)
    return float("nan") if first is None else (last - first) * 1e-9


def one(repo: Path, scenario: str, duration: float, out: Path) -> dict:
    env = dict(os.environ, PYTHONPATH=str(repo), OMP_NUM_THREADS="1")
    done = subprocess.run(
        [sys.executable, "-c", EPISODE, scenario, str(duration), str(out)],
        cwd=repo,
        env=env,
        capture_output=True,
        text=True,
        timeout=1200,
    )
    line = next((x for x in done.stdout.splitlines() if x.startswith("RESULT ")), None)
    if line is None:
        raise RuntimeError(f"{repo}: episode failed: {done.stderr[-2000:]}")
    r = json.loads(line[len("RESULT ") :])
    mcaps = sorted(out.glob("*.mcap"))
    wall = pose_span(mcaps) if mcaps else float("nan")
    cpu = r.get("cpu_vcpu", {})
    cpu_s = cpu.get("total", float("nan")) * wall
    sim = r["sim_time_s"]
    return {
        "sim_s": sim,
        "wall_s": wall,
        "episode_wall_s": r["wall_time_s"],
        "cpu_s": cpu_s,
        "sim_per_wall": sim / wall if wall else float("nan"),
        "sim_per_cpu": sim / cpu_s if cpu_s else float("nan"),
        "vcpu": cpu.get("total", float("nan")),
        "cpu": cpu,
        "goal": r["goal_reached"],
        "time_to_goal_s": r["time_to_goal_s"],
        "digest": r.get("digest", ""),
        "error": r.get("error", ""),
    }


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="head_on", help="the demo's default")
    ap.add_argument("--duration", type=float, default=60.0, help="time limit, sim seconds")
    ap.add_argument("--runs", type=int, default=1, help="runs per revision (alternating)")
    ap.add_argument("--baseline", default="", metavar="REV", help="also run REV's code (git worktree)")
    ap.add_argument("--json", type=Path, default=None, help="write the rows here")
    args = ap.parse_args()
    print(f"machine: {facts_line()}")
    tmp = Path(tempfile.mkdtemp(prefix="bench-lockstep-"))
    variants = [("this checkout", REPO)]
    worktree = None
    if args.baseline:
        worktree = tmp / "baseline"
        subprocess.run(["git", "worktree", "add", "--detach", str(worktree), args.baseline], cwd=REPO, check=True)
        variants.insert(0, (f"baseline {args.baseline}", worktree))
    rows = []
    try:
        for run in range(args.runs):
            for label, repo in variants:
                print(f"[bench] run {run + 1}/{args.runs}: {label}, {args.scenario} in lockstep ...", flush=True)
                row = one(repo, args.scenario, args.duration, tmp / f"{run}-{len(rows)}")
                row["variant"] = label
                rows.append(row)
                print(
                    f"  sim {row['sim_s']:.1f} s in {row['wall_s']:.1f} s wall -> "
                    f"{row['sim_per_wall']:.2f} sim s/wall s, {row['sim_per_cpu']:.2f} sim s/CPU s "
                    f"({row['vcpu']:.2f} vCPU); goal {row['goal']}"
                    + (f", error {row['error']}" if row["error"] else ""),
                    flush=True,
                )
    finally:
        if worktree is not None:
            subprocess.run(["git", "worktree", "remove", "--force", str(worktree)], cwd=REPO, check=False)
    print()
    head = f"{'variant':28s} {'sim s':>6s} {'wall s':>7s} {'sim/wall':>9s} {'sim/CPU':>8s} {'vCPU':>5s}"
    print(head + "  per process (vCPU)")
    for r in rows:
        procs = ", ".join(f"{k} {v:.2f}" for k, v in r["cpu"].items() if k != "total")
        print(
            f"{r['variant']:28s} {r['sim_s']:6.1f} {r['wall_s']:7.1f} {r['sim_per_wall']:9.2f} "
            f"{r['sim_per_cpu']:8.2f} {r['vcpu']:5.2f}  {procs}"
        )
    print("(sim/wall: simulation seconds per wall second, 1.0 = real time; sim/CPU: per CPU second of the stack)")
    if args.json:
        args.json.write_text(json.dumps(rows, indent=2, default=float))
    return 0


if __name__ == "__main__":
    sys.exit(main())

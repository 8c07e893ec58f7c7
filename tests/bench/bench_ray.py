"""Ray vs the process pool: the same episodes both ways, wall time and per-episode agreement.

    ./stack setup-ray && .venv/bin/python tests/bench/bench_ray.py [--seeds 10] [--workers 2]

Runs ``python -m tools.evaluate`` on ci_short, ``--seeds`` seeds x {stl, nostl} (20 episodes by
default), once with the local process pool and once with ``--ray`` (a local Ray started inside a
network namespace with only loopback, as the test does; needs root). Prints the wall time of
each run and, per episode, whether outcome and end reason agree and how far the continuous
figures differ (the planning layers are not in the sim's lockstep loop, so two runs of one
episode differ by a little, whichever backend ran them).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(REPO))

from shared.machine import facts_line  # noqa: E402


def run(args: list[str], home: Path) -> float:
    cmd = f"ip link set lo up && exec {sys.executable} -m tools.evaluate " + " ".join(args)
    env = dict(os.environ, HOME=str(home), OMP_NUM_THREADS="1")
    t0 = time.monotonic()
    done = subprocess.run(["unshare", "--net", "sh", "-c", cmd], cwd=REPO, env=env, capture_output=True, text=True)
    if done.returncode != 0:
        sys.exit(f"evaluate failed ({done.returncode}): {done.stderr[-2000:]}")
    return time.monotonic() - t0


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=10)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--out", type=Path, default=None)
    a = ap.parse_args()
    out = a.out or Path(tempfile.mkdtemp(prefix="bench_ray_"))
    print(f"machine: {facts_line()}")
    common = ["--scenarios", "ci_short", "--seeds", str(a.seeds), "--planners", "stl,nostl"]
    common += ["--workers", str(a.workers), "--time-limit", "25"]
    rows, wall = {}, {}
    for name, extra in (("pool", []), ("ray", ["--ray"])):
        wall[name] = run([*common, *extra, "--out", str(out / name)], out / "home")
        lines = (out / name / "results.jsonl").read_text().splitlines()
        rows[name] = {(r["scenario"], r["seed"], r["planner"]): r for r in map(json.loads, lines)}
    n = len(rows["pool"])
    same = sum(
        all(rows["pool"][k].get(f) == rows["ray"][k].get(f) for f in ("success", "end_reason", "falls", "collisions"))
        for k in rows["pool"]
        if k in rows["ray"]
    )
    dt = [
        abs(rows["pool"][k]["time_to_goal_s"] - rows["ray"][k]["time_to_goal_s"])
        for k in rows["pool"]
        if k in rows["ray"] and rows["pool"][k].get("time_to_goal_s") and rows["ray"][k].get("time_to_goal_s")
    ]
    print(f"episodes: {n} (ci_short x {a.seeds} seeds x stl, nostl), {a.workers} workers, results in {out}")
    print(f"wall time: pool {wall['pool']:.0f} s, ray {wall['ray']:.0f} s (ray includes starting a local Ray)")
    print(f"same outcome and end reason: {same} / {n}")
    pool, ray = rows["pool"], rows["ray"]
    digests = sum(1 for k in pool if k in ray and pool[k].get("digest") == ray[k].get("digest") != "")
    print(f"same episode digest: {digests} / {n}")
    if dt:
        print(f"time to goal |pool - ray|: median {sorted(dt)[len(dt) // 2]:.2f} s, max {max(dt):.2f} s")
    for name in ("pool", "ray"):
        ep = sorted(r["wall_time_s"] for r in rows[name].values())
        killed = sum(1 for r in rows[name].values() if r.get("killed_on_stop"))
        p99 = ep[min(len(ep) - 1, round(0.99 * (len(ep) - 1)))]
        print(
            f"{name}: episode wall time median {ep[len(ep) // 2]:.1f} s, p99 {p99:.1f} s; "
            f"stacks that needed SIGKILL to stop: {killed}"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())

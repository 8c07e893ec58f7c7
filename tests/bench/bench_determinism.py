"""Experiment: does a lockstep episode reproduce to the byte on any load, worker count, backend
and host split? The episode digest (shared/digest.py) of each scenario, run seven ways.

    ./stack bench-determinism [--scenarios ci_short,head_on,dense_group] [--time-limit 60]
                              [--skip ray,two_hosts] [--report FILE]

Per scenario (seed 0, the STL planner, lockstep):
  (a) twice on a quiet machine, one after the other;
  (b) with two busy processes (``while True: pass``) beside it;
  (c) in the evaluation's process pool with 1 worker and with 2 (the scenarios run two at once);
  (d) as Ray tasks (a local Ray in a network namespace with only loopback, 2 CPUs);
  (e) across two hosts: the robot's part and the offboard part in two network namespaces with
      the delaying, stalling relay between them and the offboard clock 1000 s ahead
      (tests/multihost; needs root).
Prints the table and, with ``--report``, writes it as Markdown with the command, every digest in
full and the machine facts measured at the start and the end.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(REPO))

from shared.digest import episode_digest  # noqa: E402
from shared.machine import facts_line  # noqa: E402
from tools.demo.episode import EpisodeSpec, run_episode  # noqa: E402

WAYS = ("quiet 1", "quiet 2", "2 busy", "pool 1 worker", "pool 2 workers", "ray", "two hosts")
HOG = "while True: pass"


def cell(digest: str, time_to_goal: float | None, end: str, error: str = "") -> dict:
    return {"digest": digest, "time_to_goal_s": time_to_goal, "end": end, "error": error}


def single(spec: EpisodeSpec, out: Path, hogs: int = 0) -> dict:
    procs = [subprocess.Popen([sys.executable, "-c", HOG]) for _ in range(hogs)]
    try:
        r, _ = run_episode(spec, out)
    finally:
        for p in procs:
            p.kill()
            p.wait()
    return cell(r.digest, r.time_to_goal_s, r.end_reason, r.error)


def sweep(scenarios: list[str], limit: float, workers: int, out: Path, ray: bool) -> dict[str, dict]:
    """The evaluation CLI over all scenarios at once; its rows by scenario."""
    args = ["--scenarios", ",".join(scenarios), "--seeds", "1", "--planners", "stl"]
    args += ["--workers", str(workers), "--time-limit", str(limit), "--out", str(out)]
    env = dict(os.environ, OMP_NUM_THREADS="1")
    if ray:
        # a local Ray binds the host's own address and probes an outside one: keep it to loopback
        env["HOME"] = str(out.parent / "ray-home")
        cmd = ["unshare", "--net", "sh", "-c", f"ip link set lo up && exec {sys.executable} -m tools.evaluate "]
        cmd[-1] += " ".join([*args, "--ray"])
    else:
        cmd = [sys.executable, "-m", "tools.evaluate", *args]
    done = subprocess.run(cmd, cwd=REPO, env=env, capture_output=True, text=True, timeout=3600)
    rows = {}
    path = out / "results.jsonl"
    for line in path.read_text().splitlines() if path.is_file() else []:
        r = json.loads(line)
        rows[r["scenario"]] = cell(
            r.get("digest", ""), r.get("time_to_goal_s"), r.get("end_reason", ""), r.get("error", "")
        )
    for s in scenarios:
        rows.setdefault(s, cell("", None, "error", f"exit {done.returncode}: {done.stderr.strip()[-300:]}"))
    return rows


def two_hosts(spec: EpisodeSpec, out: Path) -> dict:
    from tests.multihost import netns
    from tests.multihost.harness import LinkSettings, TwoHostStack

    try:
        hosts = netns.create()
    except netns.UnavailableError as exc:
        return cell("", None, "skipped", str(exc))
    try:
        link = LinkSettings(delay_s=0.002, jitter_s=0.001, stall_every_s=5.0, stall_s=0.2)
        stack = TwoHostStack(hosts, spec, out, link)
        try:
            stack.start()
            ok = stack.run_until(lambda m: m.has_everything_from("sim"), timeout_s=900.0)
            m = stack.monitor
        finally:
            stack.stop()
    finally:
        netns.remove(hosts)
    t = None if m.t_goal is None else m.t_goal - (m.t_start or 0.0)
    end = "goal" if m.t_goal is not None else ("fall" if m.falls else "time_limit")
    if not ok:
        return cell("", t, "error", "the sim did not finish within 900 s")
    return cell(episode_digest(out / "recording").hex, t, end, m.lockstep_error)


def table(results: dict[str, dict[str, dict]], ways: list[str]) -> list[str]:
    lines = ["| scenario | " + " | ".join(ways) + " | all equal |", "|---" * (len(ways) + 2) + "|"]
    for scen, row in results.items():
        digests = {row[w]["digest"] for w in ways if row.get(w, {}).get("digest")}
        cells = []
        for w in ways:
            c = row.get(w)
            if c is None or not c["digest"]:
                cells.append(f"- ({c['end'] if c else 'not run'})")
            else:
                ttg = f"{c['time_to_goal_s']:.3f} s" if c["time_to_goal_s"] is not None else c["end"]
                cells.append(f"`{c['digest'][:12]}` {ttg}")
        ran = [w for w in ways if row.get(w, {}).get("digest")]
        verdict = "yes" if len(digests) == 1 and len(ran) == len(ways) else ("NO" if len(digests) > 1 else "incomplete")
        lines.append(f"| {scen} | " + " | ".join(cells) + f" | {verdict} |")
    return lines


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenarios", default="ci_short,head_on,dense_group")
    ap.add_argument("--time-limit", type=float, default=60.0)
    ap.add_argument("--skip", default="", help="comma-separated: ray, two_hosts")
    ap.add_argument("--report", type=Path, default=None, help="write the Markdown report here")
    args = ap.parse_args()
    scenarios = [s for s in args.scenarios.split(",") if s]
    skip = {s for s in args.skip.split(",") if s}
    if shutil.which("unshare") is None:
        skip |= {"ray", "two_hosts"}
    facts0 = facts_line()
    print(f"machine: {facts0}", flush=True)
    tmp = Path(tempfile.mkdtemp(prefix="determinism-"))
    results: dict[str, dict[str, dict]] = {s: {} for s in scenarios}
    t0 = time.monotonic()

    def spec(s: str) -> EpisodeSpec:
        return EpisodeSpec(scenario=s, mode="lockstep", time_limit_s=args.time_limit, wall_timeout_s=1200.0)

    def show(s: str, way: str) -> None:
        c = results[s][way]
        print(
            f"[{time.monotonic() - t0:6.0f} s] {s:12s} {way:15s} {c['digest'][:16] or '-':16s} {c['end']} {c['error']}"
        )

    for s in scenarios:
        for way, hogs in (("quiet 1", 0), ("quiet 2", 0), ("2 busy", 2)):
            results[s][way] = single(spec(s), tmp / s / way.replace(" ", "_"), hogs)
            show(s, way)
    for way, workers in (("pool 1 worker", 1), ("pool 2 workers", 2)):
        for s, c in sweep(scenarios, args.time_limit, workers, tmp / f"pool{workers}", ray=False).items():
            results[s][way] = c
            show(s, way)
    ways = [w for w in WAYS if not (w == "ray" and "ray" in skip) and not (w == "two hosts" and "two_hosts" in skip)]
    if "ray" not in skip:
        for s, c in sweep(scenarios, args.time_limit, 2, tmp / "ray", ray=True).items():
            results[s]["ray"] = c
            show(s, "ray")
    if "two_hosts" not in skip:
        for s in scenarios:
            results[s]["two hosts"] = two_hosts(spec(s), tmp / "two" / s)
            show(s, "two hosts")
    lines = table(results, ways)
    print("\n".join(lines))
    if args.report:
        write_report(args.report, results, ways, lines, facts0, facts_line(), time.monotonic() - t0)
        print(f"report: {args.report}")
    return 0


def write_report(path: Path, results, ways, lines, facts0: str, facts1: str, wall_s: float) -> None:
    cmd = "./stack bench-determinism " + " ".join(sys.argv[1:])
    out = [
        "# Deterministic lockstep: the same episode, seven ways",
        "",
        f"Command: `{cmd}` ({wall_s / 60:.0f} min).",
        "",
        "Each cell: the episode digest (first 12 hex digits; shared/digest.py: every recorded payload,",
        "wall-clock fields cleared) and the time to goal in simulation seconds. Seed 0, the STL planner,",
        "lockstep with the shipped latencies. What each column is: tests/bench/bench_determinism.py.",
        "",
        *lines,
        "",
        "Digests in full:",
        "",
    ]
    for scen, row in results.items():
        for w in ways:
            c = row.get(w)
            if c:
                err = f" ({c['error']})" if c["error"] else ""
                out.append(f"- {scen}, {w}: `{c['digest'] or '-'}` {c['end']}{err}")
    out += ["", f"Machine at the start: {facts0}", "", f"Machine at the end: {facts1}", ""]
    path.write_text("\n".join(out))


if __name__ == "__main__":
    sys.exit(main())

"""Evaluation backends: the shared run loop, and Ray against the process pool on the same seeds."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from mcap.reader import make_reader

from tools.demo.episode import EpisodeSpec
from tools.evaluate import backends
from tools.evaluate.backends import run_jobs

REPO = Path(__file__).resolve().parents[2]


class Handle:
    """Hashable by identity, as futures and Ray object refs are."""

    def __init__(self, job: tuple) -> None:
        self.job = job


class InlineBackend:
    """Runs each job's callable at once, in this process: exercises run_jobs' bookkeeping only."""

    def __init__(self) -> None:
        self.closed = False

    def submit(self, job: tuple) -> Handle:
        return Handle(job)

    def wait(self, pending: set, timeout: float) -> tuple[set, set]:
        return set(pending), set()

    def result(self, handle: Handle) -> dict:
        job = handle.job
        if job[2]["boom"]:
            raise RuntimeError("stack failed to start")
        return {"success": True, "planner": job[0].planner, **job[2]}

    def stop(self, pending) -> None:
        raise AssertionError("nothing was interrupted")

    def close(self, stopped: bool) -> None:
        self.closed = True


def test_run_jobs_keeps_every_row_and_a_failure_says_why(tmp_path: Path) -> None:
    jobs = [(EpisodeSpec(seed=i), str(tmp_path / f"e{i}"), {"seed": i, "boom": i == 1}) for i in range(3)]
    backend = InlineBackend()
    rows = run_jobs(jobs, tmp_path, backend)
    assert backend.closed and len(rows) == 3
    failed = [r for r in rows if r.get("error")]
    assert len(failed) == 1 and failed[0]["seed"] == 1 and failed[0]["end_reason"] == "error"
    assert "stack failed to start" in failed[0]["error"] and not failed[0]["success"]
    written = [json.loads(line) for line in (tmp_path / "results.jsonl").read_text().splitlines()]
    assert sorted(r["seed"] for r in written) == [0, 1, 2]


def test_ray_backend_without_ray_says_how_to_get_it(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setitem(sys.modules, "ray", None)  # as if the optional extra were not installed
    with pytest.raises(RuntimeError, match=r"pip install '\.\[ray\]'"):
        backends.RayBackend("", 1)


#: compared exactly: lockstep episodes are deterministic, so every field that comes from the log
#: is the same whichever backend or worker count ran it (the digest covers the log itself)
EXACT = (
    "scenario",
    "seed",
    "planner",
    "success",
    "goal_reached",
    "falls",
    "collisions",
    "end_reason",
    "error",
    "digest",
    "time_to_goal_s",
    "min_distance_m",
    "path_length_m",
)


def _evaluate_in_netns(args: list[str], home: Path) -> subprocess.CompletedProcess:
    """``python -m tools.evaluate ARGS`` in a fresh network namespace with only loopback: a local
    Ray binds the host's own address otherwise (and probes an outside one for it)."""
    cmd = f"ip link set lo up && exec {sys.executable} -m tools.evaluate " + " ".join(args)
    env = dict(os.environ, HOME=str(home), OMP_NUM_THREADS="1")  # Ray writes ~/.ray/auth_token
    return subprocess.run(
        ["unshare", "--net", "sh", "-c", cmd], cwd=REPO, env=env, capture_output=True, text=True, timeout=900
    )


@pytest.mark.slow
def test_ray_runs_the_same_episodes_as_the_pool(tmp_path: Path) -> None:
    pytest.importorskip("ray")
    if shutil.which("unshare") is None:
        pytest.skip("needs unshare(1) to sandbox Ray's network")
    probe = subprocess.run(["unshare", "--net", "true"], capture_output=True, text=True)
    if probe.returncode != 0:
        pytest.skip(f"cannot create a network namespace here: {probe.stderr.strip()}")
    common = ["--scenarios", "ci_short", "--seeds", "2", "--planners", "stl", "--time-limit", "25"]
    rows = {}
    runs = (("pool", ["--workers", "2"]), ("pool1", ["--workers", "1"]), ("ray", ["--workers", "2", "--ray"]))
    for name, extra in runs:
        done = _evaluate_in_netns([*common, *extra, "--out", str(tmp_path / name)], tmp_path / "home")
        assert done.returncode == 0, done.stderr[-3000:]
        lines = (tmp_path / name / "results.jsonl").read_text().splitlines()
        rows[name] = {(r["scenario"], r["seed"]): r for r in map(json.loads, lines)}
        assert (tmp_path / name / "summary.md").is_file()
    assert rows["pool"].keys() == rows["ray"].keys() == rows["pool1"].keys() and len(rows["pool"]) == 2
    for key, pool in rows["pool"].items():
        ray = rows["ray"][key]
        assert pool["digest"], key
        assert {k: pool.get(k) for k in EXACT} == {k: ray.get(k) for k in EXACT}, key
        assert {k: pool.get(k) for k in EXACT} == {k: rows["pool1"][key].get(k) for k in EXACT}, key
        assert pool["success"], f"{key}: the ci_short episode failed: {pool.get('end_reason')}"
        # each backend stopped its stack by signal: a SIGKILLed recorder would leave no summary
        assert pool["killed_on_stop"] == [] and ray["killed_on_stop"] == [], key
        for row in (pool, ray):
            with open(row["mcap"], "rb") as fh:
                assert make_reader(fh).get_summary() is not None, row["mcap"]
    seeds = {r["digest"] for r in rows["pool"].values()}
    assert len(seeds) == 2, "the two seeds gave the same episode: the seed does not reach the crowd"


@pytest.mark.slow
def test_rerun_reproduces_an_episode_of_a_sweep(tmp_path: Path) -> None:
    """``--rerun DIR --episode N`` runs the stored spec again and finds the stored digest."""
    sweep = tmp_path / "sweep"
    args = ["--scenarios", "ci_short", "--seeds", "1", "--planners", "stl", "--workers", "1", "--time-limit", "25"]
    env = dict(os.environ, OMP_NUM_THREADS="1")
    run = [sys.executable, "-m", "tools.evaluate"]
    done = subprocess.run([*run, *args, "--out", str(sweep)], cwd=REPO, env=env, capture_output=True, text=True)
    assert done.returncode == 0, done.stderr[-3000:]
    row = json.loads((sweep / "results.jsonl").read_text().splitlines()[0])
    assert row["digest"] and row["spec"]["seed"] == 0 and row["spec"]["mode"] == "lockstep"
    listing = subprocess.run([*run, "--rerun", str(sweep)], cwd=REPO, env=env, capture_output=True, text=True)
    assert listing.returncode == 0 and row["digest"][:16] in listing.stdout, listing.stdout
    again = subprocess.run(
        [*run, "--rerun", str(sweep), "--episode", "0"], cwd=REPO, env=env, capture_output=True, text=True
    )
    assert again.returncode == 0, again.stdout + again.stderr[-3000:]
    assert f"digest reproduced: {row['digest']}" in again.stdout
    bad = subprocess.run([*run, "--rerun", str(sweep), "--episode", "7"], cwd=REPO, capture_output=True, text=True)
    assert bad.returncode == 2 and "episodes 0..0" in bad.stderr


def test_a_resumed_sweep_keeps_what_finished_and_appends_the_rest(tmp_path: Path) -> None:
    from tools.evaluate.__main__ import finished_rows

    done = {"log_dir": str(tmp_path / "e0"), "end_reason": "goal", "seed": 0}
    lines = [json.dumps(done), json.dumps({"log_dir": str(tmp_path / "e1"), "end_reason": "error"}), "{garbage"]
    (tmp_path / "results.jsonl").write_text("\n".join(lines) + "\n")
    assert finished_rows(tmp_path / "results.jsonl") == [done]  # errored and damaged lines run again
    jobs = [(EpisodeSpec(seed=1), str(tmp_path / "e1"), {"seed": 1, "boom": False})]
    run_jobs(jobs, tmp_path, InlineBackend(), append=True)
    lines = (tmp_path / "results.jsonl").read_text().splitlines()
    assert len(lines) == 4 and json.loads(lines[-1])["seed"] == 1  # appended, nothing overwritten

"""Why each episode ended, and an evaluation that stops as a whole when told to."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import psutil
import pytest

from tests.conftest import wait_for
from tools.demo.episode import END_REASONS, EpisodeResult, end_reason
from tools.evaluate.report import summary_table

REPO = Path(__file__).resolve().parents[2]


def _result(**kw) -> EpisodeResult:
    return EpisodeResult(scenario="head_on", planner="stl", mode="lockstep", seed=0, **kw)


def test_every_episode_says_why_it_ended() -> None:
    assert end_reason(_result(goal_reached=True, success=True), "goal") == "goal"
    assert end_reason(_result(falls=1), "fall") == "fall"
    assert end_reason(_result(collisions=2), "time_limit") == "collision"
    assert end_reason(_result(), "time_limit") == "time_limit"
    # cut short by the wall clock or a signal: said so, whatever the robot was doing
    assert end_reason(_result(collisions=1), "wall_timeout") == "wall_timeout"
    assert end_reason(_result(goal_reached=True), "interrupted") == "interrupted"
    assert end_reason(_result(error="router did not start"), "") == "error"
    assert set(END_REASONS) >= {"goal", "fall", "collision", "time_limit", "wall_timeout", "interrupted", "error"}
    rows = [{"planner": "stl", "scenario": "a", "end_reason": r} for r in ("goal", "goal", "wall_timeout")]
    assert "Episodes ended by: goal 2, wall_timeout 1" in summary_table(rows)


def _cmd(p: psutil.Process) -> str:
    try:
        return " ".join(p.cmdline())
    except psutil.Error:  # gone, or a zombie waiting for its parent
        return ""


def _status(p: psutil.Process) -> str:
    try:
        return p.status()
    except psutil.Error:
        return psutil.STATUS_DEAD


def _sims(tree: list[psutil.Process]) -> int:
    return sum("services.sim" in _cmd(p) for p in tree)


def _tree(pid: int) -> list[psutil.Process]:
    try:
        root = psutil.Process(pid)
        return [root, *root.children(recursive=True)]
    except psutil.NoSuchProcess:
        return []


@pytest.mark.slow
@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT])
def test_a_signal_stops_the_whole_evaluation_tree_within_5_s(tmp_path: Path, sig: int) -> None:
    proc = subprocess.Popen(
        [sys.executable, "-m", "tools.evaluate", "--scenarios", "head_on", "--planners", "stl", "--seeds", "4",
         "--workers", "2", "--time-limit", "60", "--out", str(tmp_path / "eval")],
        cwd=REPO, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True, start_new_session=True,
    )  # fmt: skip
    try:
        # wait until both workers run a stack (launcher -> sim, wbc, ...)
        wait_for(lambda: _sims(_tree(proc.pid)) >= 2, timeout=120, poll_s=0.2)
        tree = _tree(proc.pid)
        # both workers run an episode. CI once saw 3 sims here (not reproduced in 12 runs beside a
        # busy process; which one the third was is not known): every process must go all the same
        assert _sims(tree) >= 2, "both episodes running"
        os.kill(proc.pid, sig)
        t0 = time.monotonic()
        rc = proc.wait(5.0)  # our child: reaped here, so its exit status is ours to read
        gone, alive = psutil.wait_procs(
            [p for p in tree if p.pid != proc.pid], timeout=max(0.1, 5.0 - (time.monotonic() - t0))
        )
        took = time.monotonic() - t0
        alive = [p for p in alive if _status(p) != psutil.STATUS_ZOMBIE]  # exited, not yet reaped
        assert alive == [], f"still running {took:.1f} s after the signal: {[_cmd(p)[:80] for p in alive]}"
        err = proc.stderr.read()
        assert "evaluation stopped" in err and rc == 128 + sig, (rc, err[-500:])
    finally:
        for p in _tree(proc.pid):
            p.kill()

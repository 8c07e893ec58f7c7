"""Deterministic lockstep, whole stack: the same episode gives the same digest on a quiet machine
and with a busy process beside it, and a changed gain gives another digest (so the check can
fail). Real processes, real Zenoh, real MuJoCo, real MCAP files."""

from __future__ import annotations

import dataclasses
import subprocess
import sys

import pytest

from shared.digest import episode_digest
from tools.demo.episode import EpisodeSpec, run_episode

pytestmark = pytest.mark.slow

SPEC = EpisodeSpec(scenario="ci_short", mode="lockstep", time_limit_s=25.0, wall_timeout_s=300.0)


def episode(spec: EpisodeSpec, out):
    result, _ = run_episode(spec, out)
    assert result.error == "", result.error
    assert result.digest, "no digest: nothing recorded"
    assert result.end_reason == "goal", result.end_reason
    return result


def test_same_episode_same_digest_quiet_and_beside_a_busy_process(tmp_path):
    quiet = episode(SPEC, tmp_path / "quiet")
    hog = subprocess.Popen([sys.executable, "-c", "while True: pass"])
    try:
        busy = episode(SPEC, tmp_path / "busy")
    finally:
        hog.kill()
        hog.wait()
    a, b = episode_digest(quiet.log_dir), episode_digest(busy.log_dir)
    assert a.hex == b.hex, "\n".join(a.diff(b))
    assert a.hex == quiet.digest == busy.digest
    # the figures follow from the log, so they agree to the last bit too
    assert quiet.time_to_goal_s == busy.time_to_goal_s
    assert quiet.min_distance_m == busy.min_distance_m
    # what the digest covers is the episode: state, commands, plans, crowd
    for topic in ("state/robot", "cmd/joint", "plan/step", "plan/path", "crowd/state", "gait/status"):
        assert a.topics.get(topic, (0, ""))[0] > 0, f"{topic} not in the digest"


def test_a_changed_gain_changes_the_digest(tmp_path):
    base = episode(SPEC, tmp_path / "base")
    changed = episode(dataclasses.replace(SPEC, overrides=(("mpc", "weights.heading_change=2.5"),)), tmp_path / "gain")
    assert base.digest != changed.digest
    diff = episode_digest(base.log_dir).diff(episode_digest(changed.log_dir))
    assert any(line.startswith("plan/step") for line in diff), diff

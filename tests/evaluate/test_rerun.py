"""Replaying a sweep's episode: the stored spec round-trips, and a sweep that cannot be replayed
says why (the whole-stack rerun is tests/evaluate/test_backends.py)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from tools.demo.episode import EpisodeSpec
from tools.evaluate.rerun import load_rows, rerun


def test_spec_round_trips_through_json() -> None:
    spec = EpisodeSpec(
        scenario="crossing",
        planner="nostl",
        mode="lockstep",
        seed=3,
        dataset_exclude_ids=(7, 9),
        robot_start_m=(1.0, -2.0),
        robot_goal_m=(5.0, 0.5),
        overrides=(("mpc", "weights.heading_change=2.5"),),
    )
    back = EpisodeSpec.from_dict(json.loads(json.dumps(spec.to_dict())))
    assert back == spec
    with pytest.raises(ValueError, match="unknown fields"):
        EpisodeSpec.from_dict({**spec.to_dict(), "bogus": 1})


def write_rows(folder: Path, rows: list) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "results.jsonl").write_text("".join(json.dumps(r) + "\n" for r in rows))
    return folder


def test_a_listing_names_each_episode_with_its_digest(tmp_path: Path, capsys) -> None:
    rows = [{"log_dir": str(tmp_path / f"e{i}"), "end_reason": "goal", "digest": f"{i:064x}"} for i in range(3)]
    assert rerun(write_rows(tmp_path / "sweep", rows), None, False, None) == 0
    out = capsys.readouterr().out
    assert "e2" in out and f"{2:064x}"[:16] in out


@pytest.mark.parametrize(
    "rows, episode, message",
    [
        ([{"log_dir": "e0"}], 0, "stores no spec"),  # a sweep from before specs were stored
        ([{"log_dir": "e0", "spec": {"scenario": "head_on", "warp": 9}}], 0, "does not load"),
        ([{"log_dir": "e0", "spec": {}}], 5, "episodes 0..0"),
    ],
)
def test_an_episode_that_cannot_be_replayed_is_a_usage_error(tmp_path: Path, capsys, rows, episode, message) -> None:
    assert rerun(write_rows(tmp_path / "sweep", rows), episode, False, None) == 2
    assert message in capsys.readouterr().err


def test_a_damaged_results_file_is_named(tmp_path: Path) -> None:
    (tmp_path / "results.jsonl").write_text('{"ok": 1}\n{garbage\n')
    with pytest.raises(ValueError, match=r"results.jsonl:2: not a JSON line"):
        load_rows(tmp_path)
    with pytest.raises(ValueError, match="no such file"):
        load_rows(tmp_path / "missing")

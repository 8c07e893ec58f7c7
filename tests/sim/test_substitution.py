"""Sim support for ETH/UCY substitution episodes: excluded pedestrians and the robot pose from config."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from services.sim.config import SimConfig
from services.sim.core import SimCore
from services.sim.crowd_replay import SAMPLE_PERIOD_S, ReplayCrowd
from shared.config import ConfigError, from_dict


def write_scene(path: Path) -> None:
    """Three people; person 1 appears first (frame 100), so excluding it must not shift the time base."""
    rows = []
    for k in range(12):
        frame = 100 + 10 * k
        if k < 6:
            rows.append((frame, 1, 0.5 * k, 1.0))
        if k >= 2:
            rows.append((frame, 2, 10.0 - 0.4 * k, -1.0))
        if k >= 3:
            rows.append((frame, 3, 2.0, 0.3 * k))
    path.write_text("".join(f"{f:.1f}\t{p:.1f}\t{x:.4f}\t{y:.4f}\n" for f, p, x, y in rows))


def positions(crowd: ReplayCrowd, t: float) -> dict[int, tuple[float, float]]:
    crowd.step(t, np.zeros(2), np.zeros(2))
    a = np.flatnonzero(crowd.active)
    return {int(crowd.ids[s]): tuple(crowd.pos[s]) for s in a}


def test_excluded_pedestrian_is_gone_and_the_rest_replays_unchanged(tmp_path: Path) -> None:
    path = tmp_path / "scene.txt"
    write_scene(path)
    full = ReplayCrowd.from_file(path, start_s=0.8)
    less = ReplayCrowd.from_file(path, start_s=0.8, exclude_ids=(1,))
    assert 1 not in less.ped_ids.tolist() and less.excluded_ids == (1,)
    for t in np.arange(0.0, 4.0, 0.1):
        with_all, without = positions(full, t), positions(less, t)
        assert 1 not in without
        with_all.pop(1, None)
        assert with_all.keys() == without.keys(), t
        for pid, xy in without.items():
            np.testing.assert_allclose(xy, with_all[pid], atol=1e-12)
    # sim time 0 = dataset sample 2 (frame 120): person 2 at its first sample
    np.testing.assert_allclose(positions(less, 0.0)[2], (10.0 - 0.8, -1.0))
    assert abs(positions(less, SAMPLE_PERIOD_S)[2][0] - (10.0 - 1.2)) < 1e-9


def test_excluding_everyone_leaves_an_empty_crowd(tmp_path: Path) -> None:
    path = tmp_path / "scene.txt"
    write_scene(path)
    crowd = ReplayCrowd.from_file(path, exclude_ids=[1, 2, 3])
    assert crowd.num_slots == 0 and positions(crowd, 1.0) == {}


def test_unknown_excluded_id_is_a_clear_error(tmp_path: Path) -> None:
    path = tmp_path / "scene.txt"
    write_scene(path)
    with pytest.raises(
        ValueError, match=r"dataset_exclude_ids: pedestrian id\(s\) \[7\] not in .*scene.txt.*ids 1, 2, 3"
    ):
        ReplayCrowd.from_file(path, exclude_ids=(2, 7))
    cfg = from_dict({"crowd": {"scenario": "", "dataset": str(path), "dataset_exclude_ids": [7]}}, SimConfig, "test")
    with pytest.raises(ValueError, match=r"\[7\] not in"):
        SimCore(cfg)


def test_exclude_ids_need_a_dataset_and_must_be_ints() -> None:
    with pytest.raises(ConfigError, match="dataset_exclude_ids needs crowd.dataset"):
        from_dict({"crowd": {"dataset_exclude_ids": [1]}}, SimConfig, "test")
    with pytest.raises(ConfigError, match=r"crowd.dataset_exclude_ids\[0\]': expected int"):
        from_dict({"crowd": {"dataset": "x.txt", "dataset_exclude_ids": ["p1"]}}, SimConfig, "test")
    with pytest.raises(ConfigError, match="robot.goal_tolerance_m': expected > 0"):
        from_dict({"robot": {"goal_tolerance_m": 0.0}}, SimConfig, "test")


def test_robot_start_and_goal_from_config(tmp_path: Path) -> None:
    path = tmp_path / "scene.txt"
    write_scene(path)
    cfg = from_dict(
        {
            "crowd": {"scenario": "", "dataset": str(path), "dataset_start_s": 0.8, "dataset_exclude_ids": [1]},
            "robot": {"start_m": [1.5, -2.0], "start_yaw_rad": np.pi / 2, "goal_m": [4.0, 3.0]},
        },
        SimConfig,
        "test",
    )
    core = SimCore(cfg)
    assert core.scenario.robot.start_m == (1.5, -2.0) and core.scenario.robot.goal_m == (4.0, 3.0)
    np.testing.assert_allclose(core.data.qpos[0:2], (1.5, -2.0))
    np.testing.assert_allclose(core.data.qpos[3:7], (np.cos(np.pi / 4), 0.0, 0.0, np.sin(np.pi / 4)), atol=1e-12)
    assert core.goal_enabled and tuple(core.goal) == (4.0, 3.0)
    assert 1 not in core.crowd.ped_ids.tolist()
    # a scenario keeps what the [robot] table leaves out
    partial = SimCore(from_dict({"crowd": {"scenario": "crossing"}, "robot": {"goal_m": [5.0, 1.0]}}, SimConfig, "t"))
    assert partial.scenario.robot.start_m == (0.0, 0.0) and partial.scenario.robot.goal_m == (5.0, 1.0)
    assert partial.crowd.num_slots == 3

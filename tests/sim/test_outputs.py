"""What the sim hands to the rest of the stack besides RobotState: pose, crowd, Foxglove scene, frames."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from services.sim.core import SimCore
from services.sim.crowd_replay import SAMPLE_PERIOD_S, ReplayCrowd
from services.sim.render import FrameRecorder
from services.sim.scenario import PedestrianSpec, RobotSpec, Scenario
from services.sim.viz import SceneBuilder
from shared import msgs
from shared.msgs.bounds import bounds_checker
from tests.sim.helpers import sim_config, stand_pd
from tests.sim.test_crowd import write_dataset


def test_base_pose_follows_the_scenario_start() -> None:
    scenario = Scenario(
        name="yawed", duration_s=5.0, robot=RobotSpec(start_m=(1.5, -2.0), goal_m=(5.0, 0.0), start_yaw_rad=0.7)
    )
    core = SimCore(sim_config(crowd={"scenario": ""}), scenario=scenario)
    pose = msgs.BasePose()
    core.fill_pose(pose)
    assert (pose.x_m, pose.y_m) == (1.5, -2.0) and pose.yaw_rad == pytest.approx(0.7)
    assert pose.ground_truth and pose.z_m > 0.9


def test_replay_dataset_drives_the_mujoco_scene(tmp_path: Path) -> None:
    # a deep dataset path: the crowd message must still fit its bounds, or every subscriber drops it
    path = tmp_path / ("long_dataset_folder_" * 4) / "scene.txt"
    path.parent.mkdir()
    rows = write_dataset(path)
    core = SimCore(sim_config(crowd={"scenario": "head_on", "dataset": str(path)}))
    assert isinstance(core.crowd, ReplayCrowd) and core.model.nmocap == core.crowd.num_slots
    crowd_msg = msgs.CrowdState()
    for _ in range(round(3 * SAMPLE_PERIOD_S / core.control_dt_s)):  # to dataset sample 3
        core.apply_command(stand_pd(core.data.qpos[7:], core.data.qvel[6:]))
        core.step_tick()
    core.fill_crowd(crowd_msg)
    here = rows[rows[:, 0] == rows[0, 0] + 30]
    assert sorted(crowd_msg.id) == sorted(here[:, 1].astype(int).tolist())
    assert crowd_msg.scenario == "replay:scene"
    assert bounds_checker(msgs.CrowdState.DESCRIPTOR)(crowd_msg) == ""  # what the transport checks
    for ped_id, x, y in zip(crowd_msg.id, crowd_msg.x_m, crowd_msg.y_m):
        row = here[here[:, 1] == ped_id][0]
        assert (x, y) == pytest.approx((row[2], row[3]), abs=1e-9)
        slot = np.flatnonzero(core.crowd.active & (core.crowd.ids == ped_id))[0]
        np.testing.assert_allclose(core.data.mocap_pos[slot], (row[2], row[3], 0.0), atol=1e-9)


def test_scene_update_has_a_cylinder_per_pedestrian() -> None:
    builder = SceneBuilder(0.3, (8.0, 0.0))
    pos = np.array([[1.0, 2.0], [3.0, 4.0], [5.0, 6.0]])
    radius = np.array([0.25, 0.3, 0.35])
    msg = builder.update(1.25, np.array([0.5, 0.0]), pos, radius, np.array([True, False, True]))
    entities = {e.id: e for e in msg.entities}
    assert set(entities) == {"crowd", "robot", "goal"}
    cyl = entities["crowd"].cylinders
    assert len(cyl) == 2 and (cyl[1].pose.position.x, cyl[1].pose.position.y) == (5.0, 6.0)
    assert cyl[1].size.x == pytest.approx(0.7) and cyl[0].size.z == pytest.approx(1.7)
    assert entities["crowd"].timestamp.seconds == 1 and entities["crowd"].timestamp.nanos == 250_000_000
    assert entities["robot"].cylinders[0].pose.position.x == 0.5
    msg = builder.update(1.35, np.zeros(2), pos, radius, np.array([False, False, True]))
    assert len({e.id: e for e in msg.entities}["crowd"].cylinders) == 1  # left pedestrians vanish


def test_frame_recorder_captures_at_the_frame_rate(tmp_path: Path) -> None:
    scenario = Scenario(
        name="one",
        duration_s=5.0,
        robot=RobotSpec(start_m=(0.0, 0.0), goal_m=(3.0, 0.0)),
        pedestrians=(PedestrianSpec(start_m=(3.0, 1.0), goal_m=(-3.0, 1.0), speed_mps=1.0),),
    )
    core = SimCore(sim_config(crowd={"scenario": ""}), scenario=scenario)
    rec = FrameRecorder(core.model, core.control_dt_s, fps=25.0, max_seconds=1.0)
    for _ in range(500):
        core.apply_command(stand_pd(core.data.qpos[7:], core.data.qvel[6:]))
        core.step_tick()
        rec.capture(core.tick, core.data)
    assert rec.count == 12 and math.isclose(rec.fps, 25.0)  # ticks 40, 80, ..., 480
    path = rec.save(tmp_path / "frames.npz", core.crowd.radius, False, (3.0, 0.0))
    z = np.load(path)
    assert z["qpos"].shape == (12, core.model.nq) and z["mocap"].shape == (12, core.model.nmocap, 3)
    assert z["mocap"][-1, 0, 0] < 3.0  # the pedestrian walked

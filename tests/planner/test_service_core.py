"""PlannerCore: a planned step, and the stale / invalid input fallbacks."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from offline.planner.export import export_planner
from offline.planner.model import ModelConfig, SocialCVAE
from services.planner.service_core import PlannerCore, PlannerCoreConfig
from shared.limits import load_limits

torch.set_num_threads(1)


@pytest.fixture(scope="module")
def core(tmp_path_factory: pytest.TempPathFactory) -> PlannerCore:
    torch.manual_seed(0)
    model = SocialCVAE(ModelConfig(decoder="safe"), load_limits()).eval()
    path = export_planner(model, tmp_path_factory.mktemp("m") / "safe.pt", {})
    return PlannerCore(PlannerCoreConfig(model_path=path))


ROBOT = np.stack([np.arange(8) * 0.3, np.zeros(8)], axis=1)


def test_step_plans(core: PlannerCore) -> None:
    crowd = [ROBOT + [1.0, 1.0], ROBOT + [-1.0, 2.0]]
    path, samples, scores = core.step(crowd, ROBOT, (6.0, 0.0), now_s=10.0, robot_stamp_s=9.9, crowd_stamp_s=9.9)
    # 20 samples + the mode decode (the goal is too far for the arrival candidates)
    assert path.shape == (8, 2) and samples.shape == (21, 8, 2) and scores.fallback == ""
    assert scores.num_neighbours == 2 and not scores.crowd_stale and 0 <= scores.selected < 21
    np.testing.assert_allclose(path, samples[scores.selected])


def test_stale_robot_holds_last_position(core: PlannerCore) -> None:
    core.step([], ROBOT, (6.0, 0.0))
    path, samples, scores = core.step([], ROBOT + 5.0, (6.0, 0.0), now_s=10.0, robot_stamp_s=8.0)
    assert scores.robot_stale and scores.fallback == "hold" and samples.shape[0] == 0
    np.testing.assert_allclose(path, np.repeat((ROBOT + 5.0)[-1:], 8, axis=0))
    path, _, scores = core.step([], None, (6.0, 0.0))
    assert scores.robot_stale and np.isfinite(path).all()


def test_goal_missing_stale_crowd_and_bad_people(core: PlannerCore) -> None:
    _, _, scores = core.step([], ROBOT, None)
    assert scores.goal_missing and scores.fallback == "hold"
    bad = ROBOT.copy()
    bad[-1] = np.nan
    _, _, scores = core.step([bad, ROBOT + 1.0], ROBOT, (6.0, 0.0), now_s=5.0, robot_stamp_s=5.0, crowd_stamp_s=3.0)
    assert scores.crowd_stale and scores.fallback == "" and scores.dropped_people == 1 and scores.num_neighbours == 1

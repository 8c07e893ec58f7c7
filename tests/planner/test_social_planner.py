"""The run-time wrapper answers synthetic crowds with valid paths (TorchScript only)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch

from offline.planner.export import export_planner
from offline.planner.model import ModelConfig, SocialCVAE
from services.planner.social_planner import SocialPlanner
from shared.limits import load_limits

torch.set_num_threads(1)
MODELS = Path(__file__).resolve().parents[2] / "services" / "planner" / "models"


@pytest.fixture(scope="module")
def planner_files(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    d = tmp_path_factory.mktemp("models")
    torch.manual_seed(0)
    out = {}
    for decoder in ("free", "safe"):
        model = SocialCVAE(ModelConfig(decoder=decoder), load_limits()).eval()
        out[decoder] = export_planner(model, d / f"{decoder}.pt", {"split": "synthetic"})
    return out


def walker(start: tuple[float, float], vel: tuple[float, float], steps: int = 8) -> np.ndarray:
    k = np.arange(steps)[:, None]
    return np.asarray(start) + k * 0.4 * np.asarray(vel)


def crowd(n: int, rng: np.random.Generator, spread: float = 6.0) -> np.ndarray:
    return np.stack([walker(tuple(rng.uniform(-spread, spread, 2)), tuple(rng.normal(0, 1, 2))) for _ in range(n)])


def check_valid(res, planner: SocialPlanner) -> None:
    assert res.path.shape == (8, 2) and np.isfinite(res.path).all()
    assert res.samples.shape[1:] == (8, 2) and res.samples.shape[0] >= planner.num_samples
    np.testing.assert_array_equal(res.path, res.samples[res.index])
    assert res.violation[res.index] == res.violation.min()
    best = np.flatnonzero(np.isclose(res.violation, res.violation.min(), atol=1e-9))
    if planner.selection == "goal":
        assert res.goal_distance_m[res.index] == pytest.approx(res.goal_distance_m[best].min())
        return
    assert planner.selection == "mode"
    mode = planner.num_samples  # the z = 0 decode follows the K samples
    if mode in best:
        assert res.index == mode
    else:  # the medoid of the least-violating candidates, by brute force
        spread = [np.mean([np.linalg.norm(res.samples[i] - res.samples[j], axis=1).mean() for j in best]) for i in best]
        assert res.index == best[int(np.argmin(spread))]


@pytest.mark.parametrize("decoder", ["free", "safe"])
def test_synthetic_crowd_gives_valid_path(planner_files: dict[str, Path], decoder: str) -> None:
    planner = SocialPlanner(planner_files[decoder], seed=1)
    robot = walker((10.0, 5.0), (0.8, 0.0))
    rng = np.random.default_rng(0)
    res = planner.plan(robot, crowd(20, rng) + robot[-1], goal_xy=(20.0, 5.0))
    check_valid(res, planner)
    assert 0 < res.num_neighbours <= 20
    if decoder == "safe":  # safe by construction: the selected path satisfies both specs
        assert res.rho_vel[res.index] > 0 and res.rho_dtheta[res.index] > 0


def test_no_neighbours_and_many_neighbours(planner_files: dict[str, Path]) -> None:
    planner = SocialPlanner(planner_files["safe"], max_neighbours=64)
    robot = walker((0.0, 0.0), (0.5, 0.5))
    check_valid(planner.plan(robot, np.zeros((0, 8, 2)), (5.0, 5.0)), planner)
    check_valid(planner.plan(robot, [], (5.0, 5.0)), planner)
    many = crowd(250, np.random.default_rng(1), spread=5.0) + robot[-1]
    res = planner.plan(robot, many, (5.0, 5.0))
    check_valid(res, planner)
    assert res.num_neighbours == 64  # capped to the nearest 64 within 4 m


def test_goal_closer_than_one_step(planner_files: dict[str, Path]) -> None:
    planner = SocialPlanner(planner_files["free"])
    robot = walker((2.0, 2.0), (0.5, 0.0))
    goal = robot[-1] + np.array([0.15, 0.0])  # ahead, closer than one 0.4 m step
    res = planner.plan(robot, np.zeros((0, 8, 2)), goal)
    check_valid(res, planner)
    assert np.linalg.norm(res.path[-1] - goal) <= 0.15 + 1e-6  # arrive (or at worst stay), never wander
    behind = robot[-1] + np.array([-0.2, 0.0])  # behind: stepping onto it needs a 180 deg turn
    res = planner.plan(robot, np.zeros((0, 8, 2)), behind)
    check_valid(res, planner)
    assert res.violation[res.index] == 0.0


def test_short_and_partial_histories(planner_files: dict[str, Path]) -> None:
    planner = SocialPlanner(planner_files["safe"])
    people = [walker((1.0, 0.0), (0.0, 1.0), steps=3), walker((0.0, 1.5), (1.0, 0.0))]
    nan_hist = walker((-1.0, 0.0), (0.5, 0.0))
    nan_hist[:5] = np.nan  # only seen for the last 3 steps
    res = planner.plan([[0.0, 0.0]], [*people, nan_hist], (3.0, 0.0))  # robot history of one point
    check_valid(res, planner)
    assert res.num_neighbours == 3
    with pytest.raises(ValueError):
        planner.plan([[0.0, np.nan]], [], (1.0, 0.0))


def test_deterministic_for_a_seed(planner_files: dict[str, Path]) -> None:
    robot = walker((0.0, 0.0), (0.7, 0.1))
    a = SocialPlanner(planner_files["free"], seed=3).plan(robot, [], (4.0, 1.0))
    b = SocialPlanner(planner_files["free"], seed=3).plan(robot, [], (4.0, 1.0))
    np.testing.assert_array_equal(a.samples, b.samples)


@pytest.mark.parametrize("name", sorted(p.name for p in MODELS.glob("*.pt")) or ["none"])
def test_committed_models_load_and_plan(name: str) -> None:
    if name == "none":
        pytest.skip("no committed planner files yet")
    path = MODELS / name
    assert path.stat().st_size <= 5 * 1024 * 1024
    planner = SocialPlanner(path)
    robot = walker((0.0, 0.0), (0.9, 0.0))
    res = planner.plan(robot, crowd(10, np.random.default_rng(2), spread=3.0), (6.0, 1.0))
    check_valid(res, planner)

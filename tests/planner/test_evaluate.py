"""Evaluation CLI end to end on a generated split with untrained exported planners."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import torch

from offline.planner.baselines import constant_velocity, constant_velocity_sampled_feasible, goal_directed
from offline.planner.evaluate import main as evaluate_main
from offline.planner.export import export_planner
from offline.planner.metrics import robustness
from offline.planner.model import ModelConfig, SocialCVAE
from services.planner.stl import biped_specs
from shared.limits import load_limits
from tests.planner.test_model import write_split

torch.set_num_threads(1)


def test_baselines_known_answers() -> None:
    past = np.stack([np.arange(-7, 1) * 0.4, np.zeros(8)], axis=1)[None].astype(np.float32)  # 1 m/s along +x
    cv = constant_velocity(past)
    np.testing.assert_allclose(cv[0, 0, -1], [3.2, 0.0], atol=1e-6)
    goal = goal_directed(past, np.array([[0.0, 1.0]], dtype=np.float32))
    np.testing.assert_allclose(goal[0, 0, -1], [0.0, 1.0], atol=1e-6)  # stops on a goal 1 m away
    feas = torch.from_numpy(
        constant_velocity_sampled_feasible(past, np.zeros((1, 2), np.float32), load_limits(), num_samples=50)
    )
    rho_v, rho_t = robustness(feas, torch.from_numpy(past), torch.zeros(1, 2), biped_specs())
    assert (rho_v >= 0).all() and (rho_t >= 0).all()


def test_evaluate_cli_writes_tables_and_figure(tmp_path: Path) -> None:
    for split in ("univ", "zara1"):
        write_split(tmp_path / "data", split)
        for variant, decoder in (("nostl", "free"), ("stl", "free"), ("safe", "safe")):
            model = SocialCVAE(ModelConfig(decoder=decoder), load_limits()).eval()
            export_planner(model, tmp_path / "models" / f"{split}_{variant}.pt", {"train_seconds": 1.0})
    evaluate_main(
        [
            "--data",
            str(tmp_path / "data"),
            "--models",
            str(tmp_path / "models"),
            "--out",
            str(tmp_path / "out"),
            "--splits",
            "univ",
            "zara1",
            "--cache-dir",
            str(tmp_path / "c"),
        ]
    )
    res = json.loads((tmp_path / "out" / "results.json").read_text())
    methods = res["splits"][0]["methods"]
    assert {"gt", "cv", "cv_sampled", "goal_cs", "oracle", "nostl", "stl", "safe"} <= set(methods)
    assert methods["gt"]["ade_best"] == 0.0
    assert methods["safe"]["vel_rate"] == 0.0 and methods["safe"]["dtheta_rate"] == 0.0
    assert methods["oracle"]["vel_rate"] == 0.0 and methods["oracle"]["dtheta_rate"] == 0.0
    md = (tmp_path / "out" / "results.md").read_text()
    assert "Must-show" in md and "| zara1 |" in md
    assert (tmp_path / "out" / "fig4a.png").stat().st_size > 10_000

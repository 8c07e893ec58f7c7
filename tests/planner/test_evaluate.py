"""Evaluation CLI end to end on a generated split with untrained exported planners."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import torch

from offline.planner.baselines import constant_velocity, constant_velocity_sampled_feasible, goal_directed
from offline.planner.evaluate import main as evaluate_main
from offline.planner.export import export_planner
from offline.planner.metrics import robustness
from offline.planner.model import ModelConfig, SocialCVAE
from services.planner.selection import SELECTION_RULES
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
    assert {
        "gt",
        "cv",
        "cv_sampled",
        "goal_cs",
        "goal_sampled",
        "social_force",
        "oracle",
        "nostl",
        "stl",
        "safe",
    } <= set(methods)
    split = res["splits"][0]
    # the deployed path: every rule for every predictor, none for the references; safe never violates
    assert set(split["deployed"]) == set(methods) - {"gt", "oracle"}
    for name, per_rule in split["deployed"].items():
        assert set(per_rule) == set(SELECTION_RULES), name
        for d in per_rule.values():
            assert d["ade"]["lo"] <= d["ade"]["value"] <= d["ade"]["hi"]
    assert all(d["any_rate"]["value"] == 0.0 for d in split["deployed"]["safe"].values())
    # a deterministic method's deployed path is its only path
    assert split["deployed"]["cv"]["mode"]["ade"]["value"] == pytest.approx(methods["cv"]["ade_best"], abs=1e-6)
    assert set(split["val_rules"]) == {"nostl", "stl", "safe"}
    assert split["tuning"]["goal_sampled"]["best"]["val_ade_best"] > 0
    assert methods["gt"]["ade_best"] == 0.0
    assert methods["safe"]["vel_rate"] == 0.0 and methods["safe"]["dtheta_rate"] == 0.0
    assert methods["oracle"]["vel_rate"] == 0.0 and methods["oracle"]["dtheta_rate"] == 0.0
    md = (tmp_path / "out" / "results.md").read_text()
    assert "Must-show" in md and "| zara1 |" in md
    assert "Deployed path vs best-of-20" in md and "chosen on val" in md
    assert (tmp_path / "out" / "fig4a.png").stat().st_size > 10_000

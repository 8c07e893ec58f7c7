"""Noise of the goal-aware sampled baselines, tuned on each split's val part (never on test).

Criterion: best-of-K ADE on up to ``MAX_WINDOWS`` val windows (seeded subset), the protocol the
baselines are then compared under; the grid and the winner are written into the results.
"""

from __future__ import annotations

import dataclasses
import itertools
from pathlib import Path
from typing import Any

import numpy as np
import torch

from crowd_data.eth_ucy import EgoSamples, load_split
from offline.planner.baselines import SocialForceParams, goal_directed_sampled, social_force
from offline.planner.metrics import displacement_errors

MAX_WINDOWS = 3000
#: the social force sums the nearest people only (they dominate the exponential repulsion; the cap
#: bounds the cost of tuning and evaluation)
FORCE_NEIGHBOURS = 8
GOAL_GRID = {"sigma_heading_deg": (2.0, 5.0, 10.0, 15.0, 20.0, 30.0), "sigma_speed": (0.05, 0.1, 0.2, 0.3)}
FORCE_GRID = {
    "sigma_heading_deg": (10.0, 20.0, 30.0),
    "sigma_speed": (0.2, 0.3, 0.4),
    "relaxation_s": (0.15, 0.25, 0.5, 1.0),
}


def _best_of_k(samples: np.ndarray, data: EgoSamples) -> float:
    ade, _ = displacement_errors(torch.from_numpy(samples), torch.from_numpy(data.future))
    return float(ade.min(dim=1).values.mean())


def val_subset(data_root: Path, split: str, cache_dir: Path | None, seed: int) -> EgoSamples:
    val = load_split(data_root, split, "val", cache_dir=cache_dir)
    if len(val) > MAX_WINDOWS:
        val = val.select(np.sort(np.random.default_rng(seed).choice(len(val), MAX_WINDOWS, replace=False)))
    return val


def tune_goal_directed(val: EgoSamples, num_samples: int, seed: int) -> dict[str, Any]:
    grid = []
    for sh, ss in itertools.product(*GOAL_GRID.values()):
        s = goal_directed_sampled(val.ego_past, val.goal, num_samples, sh, ss, seed=seed)
        grid.append({"sigma_heading_deg": sh, "sigma_speed": ss, "val_ade_best": _best_of_k(s, val)})
    best = min(grid, key=lambda g: g["val_ade_best"])
    return {"best": best, "grid": grid, "val_windows": len(val)}


def tune_social_force(val: EgoSamples, num_samples: int, seed: int, step_time_s: float) -> dict[str, Any]:
    b = val.padded_batch(np.arange(len(val)), max_neighbours=FORCE_NEIGHBOURS)
    grid = []
    for sh, ss, tau in itertools.product(*FORCE_GRID.values()):
        p = SocialForceParams(sigma_heading_deg=sh, sigma_speed=ss, relaxation_s=tau)
        s = social_force(val.ego_past, val.goal, b["neigh_past"], b["neigh_mask"], p, step_time_s, num_samples, seed)
        grid.append({**dataclasses.asdict(p), "val_ade_best": _best_of_k(s, val)})
    best = min(grid, key=lambda g: g["val_ade_best"])
    return {"best": best, "grid": grid, "val_windows": len(val)}


def force_params(tuned: dict[str, Any]) -> SocialForceParams:
    fields = {f.name for f in dataclasses.fields(SocialForceParams)}
    return SocialForceParams(**{k: v for k, v in tuned["best"].items() if k in fields})

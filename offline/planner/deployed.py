"""The deployed path: the one sample the run-time wrapper hands the MPC, scored like best-of-K.

Best-of-20 picks the sample closest to the ground truth, which a robot never knows. The
deployed path is chosen the way services/planner/social_planner.py chooses it at run time
(services/planner/selection.py: least STL violation, then the rule; the method's mode path joins
the K samples, and the two arrival candidates when the goal is within one step), so the same
rules are compared here on every window.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from crowd_data.eth_ucy import EgoSamples
from offline.planner.metrics import robustness
from offline.stats import bootstrap_mean, bootstrap_rate
from services.planner.selection import arrival_candidates, crowd_clearance, normalised_violation, select
from services.planner.stl import BipedSpecs

BATCH = 1024


@dataclass(frozen=True)
class Deployed:
    """Per-window outcome of one rule: errors of the chosen path and which specs it breaks."""

    ade: np.ndarray  # [N] m
    fde: np.ndarray  # [N] m
    vel_violated: np.ndarray  # [N] bool
    dtheta_violated: np.ndarray  # [N] bool
    index: np.ndarray  # [N] chosen candidate (K: the mode path if given; then the arrival ones)

    def summary(self, groups: np.ndarray) -> dict[str, dict[str, float]]:
        """Means and rates with cluster-bootstrap 95 % intervals (one cluster = one person's windows)."""
        any_v = self.vel_violated | self.dtheta_violated
        return {
            "ade": bootstrap_mean(self.ade, groups).as_dict(),
            "fde": bootstrap_mean(self.fde, groups).as_dict(),
            "vel_rate": bootstrap_rate(self.vel_violated, groups).as_dict(),
            "dtheta_rate": bootstrap_rate(self.dtheta_violated, groups).as_dict(),
            "any_rate": bootstrap_rate(any_v, groups).as_dict(),
        }


def person_groups(data: EgoSamples) -> np.ndarray:
    """One bootstrap cluster per pedestrian track (its windows overlap, so they are not independent)."""
    return np.char.add(np.char.add(data.file_index.astype(str), ":"), data.ped.astype(str))


def deploy(
    samples: torch.Tensor,
    data: EgoSamples,
    specs: BipedSpecs,
    rules: tuple[str, ...],
    mode_paths: np.ndarray | None = None,
) -> dict[str, Deployed]:
    """Apply every rule in ``rules`` to ``samples`` ``[N, K, T, 2]`` (ego frame) of ``data``'s windows;
    ``mode_paths`` ``[N, T, 2]``: the method's mode path (a candidate too; none: rule ``mode`` = medoid)."""
    lim = specs.limits
    n, k, horizon = samples.shape[:3]
    if mode_paths is not None:  # candidate K, as in the run-time wrapper
        samples = torch.cat([samples, torch.as_tensor(mode_paths, dtype=samples.dtype)[:, None]], dim=1)
    is_mode = np.zeros((1, samples.shape[1] + 2), dtype=bool)
    is_mode[0, k] = mode_paths is not None
    k = samples.shape[1]
    fut = data.future.astype(np.float64)
    chosen = {r: np.zeros(n, dtype=np.int64) for r in rules}
    paths_all = np.zeros((n, k + 2, horizon, 2))
    rho_v_all = np.zeros((n, k + 2))
    rho_t_all = np.zeros((n, k + 2))
    for start in range(0, n, BATCH):
        idx = np.arange(start, min(start + BATCH, n))
        goal = data.goal[idx].astype(np.float64)
        extra, extra_ok = arrival_candidates(goal, lim, horizon)
        paths = np.concatenate([samples[idx].numpy().astype(np.float64), extra], axis=1)
        valid = np.concatenate([np.ones((len(idx), k), dtype=bool), extra_ok], axis=1)
        rho_v, rho_t = robustness(
            torch.from_numpy(paths.astype(np.float32)),
            torch.from_numpy(data.ego_past[idx]),
            torch.from_numpy(data.goal[idx]),
            specs,
        )
        rho_v, rho_t = rho_v.numpy().astype(np.float64), rho_t.numpy().astype(np.float64)
        viol = normalised_violation(rho_v, rho_t, lim)
        clearance = None
        if "crowd" in rules:
            b = data.padded_batch(idx)
            neigh = np.nan_to_num(b["neigh_past"].astype(np.float64))
            clearance = crowd_clearance(paths, neigh[:, :, -1], neigh[:, :, -1] - neigh[:, :, -2], b["neigh_mask"])
        for r in rules:
            chosen[r][idx] = select(
                r,
                paths,
                viol,
                goal,
                valid=valid,
                is_mode=np.repeat(is_mode, len(idx), axis=0),
                clearance=clearance,
                clearance_m=lim.robot_radius_m + lim.pedestrian_radius_m,
            )
        paths_all[idx], rho_v_all[idx], rho_t_all[idx] = paths, rho_v, rho_t
    out = {}
    rows = np.arange(n)
    for r, ix in chosen.items():
        path = paths_all[rows, ix]
        dist = np.linalg.norm(path - fut, axis=-1)
        out[r] = Deployed(
            ade=dist.mean(-1),
            fde=dist[:, -1],
            vel_violated=rho_v_all[rows, ix] < 0,
            dtheta_violated=rho_t_all[rows, ix] < 0,
            index=ix,
        )
    return out

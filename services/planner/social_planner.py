"""Run-time wrapper around a TorchScript planner file (no model classes imported).

Used by the planner service and by the MPC / scenario evaluations::

    planner = SocialPlanner("services/planner/models/zara1_stl.pt")
    result = planner.plan(robot_xy_history, crowd_xy_histories, goal_xy)
    result.path          # [8, 2] world-frame waypoints, 0.4 s apart

Inputs are world-frame meters. ``robot_xy_history`` is the robot's last <= 8
positions (oldest first, the last one is "now"); ``crowd_xy_histories`` is
``[n, 8, 2]`` (NaN where a person was not seen yet: filled with the next seen
position, as in training) or a list of ``[t_i, 2]`` arrays (t_i <= 8, newest last).

Input building (paper Sec. II-B, as in crowd_data/eth_ucy.py): everything relative to
the robot's current position; neighbours = people within 4 m now, nearest first,
at most ``max_neighbours`` (training never saw more than ~33; the cap bounds the
latency with 200+ people around).

Selection (documented for the MPC; services/planner/selection.py): among the K samples
  1. lowest total STL violation ``ReLU(-rho_vel)/v_sag_max + ReLU(-rho_dtheta)/dtheta_max``
     (normalised so m/s and rad add up; 0 for every path that satisfies both specs),
  2. then the ``selection`` rule's choice among those (``goal``: the endpoint closest to the
     goal; ``medoid`` (the default, docs/PLANNER.md), ``density``, ``mode``, ``crowd``: see
     selection.py),
  3. then the lowest sample index (deterministic).
The decode of the prior's mode (z = 0) joins the K samples as candidate K. When the goal is
closer than one maximum-speed step, two more candidates join: "step onto the goal and stay" and
"stay in place" (scored by the same rule, so a goal behind the robot, which would need a large
heading change, yields "stay").
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from services.planner.selection import (
    SELECTION_RULES,
    arrival_candidates,
    crowd_clearance,
    normalised_violation,
    select,
)
from services.planner.stl import biped_specs, path_signals, reference_heading
from shared.limits import LocomotionLimits, load_limits

OBS_LEN = 8
NEIGHBOUR_RADIUS_M = 4.0


@dataclass(frozen=True)
class PlanResult:
    path: np.ndarray  # [T, 2] world frame, the selected candidate
    samples: np.ndarray  # [C, T, 2] world frame, every candidate: K samples, the mode decode, arrival ones
    violation: np.ndarray  # [C] normalised STL violation (selection key 1)
    goal_distance_m: np.ndarray  # [C] endpoint-to-goal distance (selection key 2)
    rho_vel: np.ndarray  # [C] robustness of phi_vel (m/s)
    rho_dtheta: np.ndarray  # [C] robustness of phi_dtheta (rad)
    index: int  # selected candidate
    num_neighbours: int  # neighbours fed to the network
    rule: str = "mode"  # the selection rule that chose ``index``


def _as_history(xy: np.ndarray | Sequence[Sequence[float]], what: str) -> np.ndarray:
    """Any ``[t, 2]`` (t >= 1) history -> ``[8, 2]`` float64: newest last, front-padded by the oldest seen."""
    h = np.asarray(xy, dtype=np.float64)
    if h.ndim != 2 or h.shape[1] != 2 or h.shape[0] == 0:
        raise ValueError(f"{what}: expected an [t, 2] history with t >= 1, got shape {h.shape}")
    h = h[-OBS_LEN:]
    if h.shape[0] < OBS_LEN:
        h = np.concatenate([np.repeat(h[:1], OBS_LEN - h.shape[0], axis=0), h])
    return h


def _fill_leading_nan(h: np.ndarray) -> np.ndarray:
    """Fill NaN steps with the next seen one (crowd_data/eth_ucy.py does the same for training)."""
    h = h.copy()
    for k in range(h.shape[-2] - 2, -1, -1):
        missing = np.isnan(h[..., k, 0])
        h[missing, k] = h[missing, k + 1]
    return h


class SocialPlanner:
    """Load a TorchScript planner once; :meth:`plan` answers one query (robot, crowd, goal)."""

    def __init__(
        self,
        model_path: str | Path,
        num_samples: int = 20,
        seed: int = 0,
        max_neighbours: int = 64,
        radius_m: float = NEIGHBOUR_RADIUS_M,
        limits: LocomotionLimits | None = None,
        selection: str = "mode",
    ) -> None:
        if selection not in SELECTION_RULES:
            raise ValueError(f"unknown selection rule {selection!r}; known: {', '.join(SELECTION_RULES)}")
        extra = {"meta.json": ""}
        self.module = torch.jit.load(str(model_path), map_location="cpu", _extra_files=extra)
        self.module.eval()
        self.meta = json.loads(extra["meta.json"] or "{}")
        self.zdim = int(self.module.zdim)
        self.sigma = float(self.module.sample_sigma)
        self.horizon = int(self.module.horizon_steps)
        self.num_samples = num_samples
        self.max_neighbours = max_neighbours
        self.radius_m = radius_m
        self.limits = limits or load_limits()
        self.specs = biped_specs(self.limits)
        self.rng = np.random.default_rng(seed)
        self.selection = selection
        # the robot's and a person's radius: what "crowd" keeps clear of
        self.clearance_m = self.limits.robot_radius_m + self.limits.pedestrian_radius_m

    def plan(
        self,
        robot_xy_history: np.ndarray | Sequence[Sequence[float]],
        crowd_xy_histories: np.ndarray | Sequence[np.ndarray],
        goal_xy: np.ndarray | Sequence[float],
    ) -> PlanResult:
        ego = _as_history(robot_xy_history, "robot_xy_history")
        goal = np.asarray(goal_xy, dtype=np.float64).reshape(-1)
        if goal.shape != (2,) or not np.all(np.isfinite(goal)) or not np.all(np.isfinite(ego)):
            raise ValueError("plan: robot history and goal must be finite, goal shaped [2]")
        origin = ego[-1].copy()
        neigh = self._neighbours(crowd_xy_histories, origin)
        ego_t = torch.from_numpy((ego - origin)[None].astype(np.float32))
        goal_rel = goal - origin
        goal_t = torch.from_numpy(goal_rel[None].astype(np.float32))
        n = neigh.shape[0]
        neigh_t = torch.from_numpy(neigh[None].astype(np.float32)).reshape(1, n, OBS_LEN, 2)
        mask_t = torch.ones(1, n)
        z = torch.from_numpy(self.sigma * self.rng.standard_normal((1, self.num_samples, self.zdim), np.float32))
        z = torch.cat([z, torch.zeros(1, 1, self.zdim)], dim=1)  # + the prior's mode (rule "mode")
        with torch.no_grad():
            cand = self.module(ego_t, neigh_t, mask_t, goal_t, z)[0]  # [K + 1, T, 2]
        arrival = self._arrival_candidates(goal_rel)
        cand = torch.cat([cand, arrival], dim=0)
        heading0 = reference_heading(ego_t, goal_t).expand(cand.shape[0])
        sig = path_signals(cand, heading0, self.limits.step_time_s)
        rho_v = self.specs.phi_vel.robustness(sig).numpy()
        rho_t = self.specs.phi_dtheta.robustness(sig).numpy()
        violation = normalised_violation(rho_v, rho_t, self.limits)
        cand_np = cand.numpy().astype(np.float64)
        dist = np.linalg.norm(cand_np[:, -1] - goal_rel, axis=-1)
        index = self._select(cand_np, violation, goal_rel, neigh)
        world = cand_np + origin
        return PlanResult(world[index], world, violation, dist, rho_v, rho_t, index, n, self.selection)

    def _select(self, cand: np.ndarray, violation: np.ndarray, goal_rel: np.ndarray, neigh: np.ndarray) -> int:
        """The configured rule on one query (a batch of 1); candidate K is the mode decode."""
        is_mode = np.zeros((1, len(cand)), dtype=bool)
        is_mode[0, self.num_samples] = True
        clearance = None
        if self.selection == "crowd":
            now, vel = neigh[:, -1], neigh[:, -1] - neigh[:, -2]
            clearance = crowd_clearance(cand[None], now[None], vel[None], np.ones((1, len(neigh))))
        return int(
            select(
                self.selection,
                cand[None],
                violation[None],
                goal_rel[None],
                is_mode=is_mode,
                clearance=clearance,
                clearance_m=self.clearance_m,
            )[0]
        )

    def _neighbours(self, crowd: np.ndarray | Sequence[np.ndarray], origin: np.ndarray) -> np.ndarray:
        """``[n, 8, 2]`` ego-centred histories of the people within radius, nearest first, capped."""
        if isinstance(crowd, np.ndarray) and crowd.ndim == 3:
            hist = crowd.astype(np.float64)
        else:
            hist = (
                np.stack([_as_history(h, f"crowd_xy_histories[{i}]") for i, h in enumerate(crowd)])
                if len(crowd)
                else np.zeros((0, OBS_LEN, 2))
            )
        if hist.shape[0] == 0:
            return np.zeros((0, OBS_LEN, 2))
        if hist.shape[1:] != (OBS_LEN, 2):
            hist = np.stack([_as_history(h, f"crowd_xy_histories[{i}]") for i, h in enumerate(hist)])
        hist = _fill_leading_nan(hist)
        now = hist[:, -1]
        ok = np.all(np.isfinite(hist.reshape(len(hist), -1)), axis=1)  # a person not seen now is dropped
        d = np.where(ok, np.linalg.norm(now - origin, axis=-1), np.inf)
        keep = np.flatnonzero(d <= self.radius_m)
        keep = keep[np.argsort(d[keep], kind="stable")][: self.max_neighbours]
        return hist[keep] - origin

    def _arrival_candidates(self, goal_rel: np.ndarray) -> torch.Tensor:
        """For a goal within one max-speed step: "onto the goal and stay" and "stay"; else none."""
        paths, valid = arrival_candidates(goal_rel[None], self.limits, self.horizon)
        return torch.from_numpy(paths[0][valid[0]].astype(np.float32))

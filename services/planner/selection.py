"""Which of the K sampled paths the robot walks: the selection rules (docs/PLANNER.md "Selection").

Every rule first keeps the candidates with the least STL violation (0 for every path that
satisfies both specs), so no rule ever trades a spec for accuracy; the rules differ in how they
pick among those:

- ``goal``: the endpoint closest to the goal (the first rule; it favours the sample that rushes
  at the goal, not the likely one);
- ``medoid``: the sample with the least mean distance to the other kept samples, i.e. the centre
  of the sample cloud (mode-seeking without a density model);
- ``density``: the sample with the highest Gaussian kernel density over the kept samples
  (bandwidth ``DENSITY_BANDWIDTH_M``), i.e. the centre of the largest cluster when the samples
  split into several (left and right of a person);
- ``mode``: the method's mode path (a CVAE's decode of the prior's mode z = 0, an extra candidate
  next to the K samples; a sampled baseline's noiseless path) when it is among the kept ones, else
  the medoid;
- ``crowd``: among the kept samples, those that keep ``clearance_m`` from every neighbour's
  constant-velocity prediction, then their medoid (all kept samples if none does).

Ties go to the lowest candidate index, so a choice is deterministic. Arrays carry a leading
batch axis ``N`` (windows in the offline evaluation; 1 in the run-time wrapper).
"""

from __future__ import annotations

import numpy as np

from shared.limits import LocomotionLimits

SELECTION_RULES = ("goal", "medoid", "density", "mode", "crowd")
DENSITY_BANDWIDTH_M = 0.3
VIOLATION_TIE = 1e-9


def normalised_violation(rho_vel: np.ndarray, rho_dtheta: np.ndarray, limits: LocomotionLimits) -> np.ndarray:
    """``ReLU(-rho_vel)/v_sag_max + ReLU(-rho_dtheta)/dtheta_max``: m/s and rad on one scale, 0 = both hold."""
    return np.maximum(-rho_vel, 0) / limits.v_sag_max_mps + np.maximum(-rho_dtheta, 0) / limits.dtheta_max_rad


def arrival_candidates(goal_rel: np.ndarray, limits: LocomotionLimits, horizon: int) -> tuple[np.ndarray, np.ndarray]:
    """``"onto the goal and stay"`` and ``"stay"`` per query (``[N, 2, T, 2]``) and whether they
    count (``[N, 2]``): only for a goal closer than one maximum-speed step."""
    n = goal_rel.shape[0]
    onto = np.repeat(goal_rel[:, None], horizon, axis=1)
    paths = np.stack([onto, np.zeros_like(onto)], axis=1)
    near = np.linalg.norm(goal_rel, axis=-1) < limits.v_sag_max_mps * limits.step_time_s
    return paths, np.repeat(near[:, None], 2, axis=1).reshape(n, 2)


def mean_path_distance(paths: np.ndarray) -> np.ndarray:
    """``[N, C, C]``: mean over time of the point distance between every pair of candidates."""
    d = paths[:, :, None] - paths[:, None]  # [N, C, C, T, 2]
    return np.sqrt((d * d).sum(-1)).mean(-1)


def crowd_clearance(paths: np.ndarray, neigh_now: np.ndarray, neigh_vel: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """``[N, C]``: closest centre distance of each candidate to the neighbours' constant-velocity
    predictions (``neigh_now``/``neigh_vel`` ``[N, M, 2]`` per step, ``mask`` ``[N, M]``); inf alone."""
    steps = np.arange(1, paths.shape[2] + 1, dtype=np.float64)
    pred = neigh_now[:, :, None] + neigh_vel[:, :, None] * steps[None, None, :, None]  # [N, M, T, 2]
    d = paths[:, :, None] - pred[:, None]  # [N, C, M, T, 2]
    dist = np.sqrt((d * d).sum(-1)).min(-1)  # [N, C, M]
    dist = np.where(mask[:, None, :] > 0, dist, np.inf)
    return dist.min(-1) if dist.shape[-1] else np.full(paths.shape[:2], np.inf)


def select(
    rule: str,
    paths: np.ndarray,
    violation: np.ndarray,
    goal_rel: np.ndarray,
    valid: np.ndarray | None = None,
    is_mode: np.ndarray | None = None,
    clearance: np.ndarray | None = None,
    clearance_m: float = 0.55,
) -> np.ndarray:
    """Index ``[N]`` of the chosen candidate.

    ``paths`` ``[N, C, T, 2]`` (any frame shared with ``goal_rel`` ``[N, 2]``), ``violation``
    ``[N, C]`` (normalised STL violation, 0 = both specs hold), ``valid`` ``[N, C]`` (False: not a
    candidate in that window), ``is_mode`` ``[N, C]`` (``mode``: True for the mode path; none: the
    medoid), ``clearance`` ``[N, C]`` (``crowd``, from :func:`crowd_clearance`).
    """
    if rule not in SELECTION_RULES:
        raise ValueError(f"unknown selection rule {rule!r}; known: {', '.join(SELECTION_RULES)}")
    n, c = violation.shape
    valid = np.ones((n, c), dtype=bool) if valid is None else valid.astype(bool)
    viol = np.where(valid, np.round(violation, 9), np.inf)
    keep = viol <= viol.min(axis=1, keepdims=True) + VIOLATION_TIE
    if rule == "goal":
        score = np.linalg.norm(paths[:, :, -1] - goal_rel[:, None], axis=-1)
    else:
        if rule == "crowd":
            if clearance is None:
                raise ValueError("selection rule 'crowd' needs the crowd clearance")
            clear = keep & (clearance >= clearance_m)
            keep = np.where(clear.any(axis=1, keepdims=True), clear, keep)
        pair = mean_path_distance(paths)  # medoid, density, crowd, and mode's fallback
        if rule == "density":
            weight = np.exp(-0.5 * (pair / DENSITY_BANDWIDTH_M) ** 2)
            score = -(weight * keep[:, None, :]).sum(-1)
        else:  # medoid (crowd's choice among the clear ones, mode's without a kept mode path)
            score = (pair * keep[:, None, :]).sum(-1) / np.maximum(keep.sum(-1, keepdims=True), 1)
    score = np.where(keep, score, np.inf)
    if rule == "mode" and is_mode is not None:
        score = np.where(keep & is_mode.astype(bool), -np.inf, score)
    # lowest score, then lowest index (argmin returns the first minimum)
    return np.argmin(score, axis=1)

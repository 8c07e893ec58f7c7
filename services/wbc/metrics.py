"""Pass/fail figures of the walking scenarios (shared by tests/wbc and walk_report.py)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from services.wbc.controller import LEFT
from services.wbc.scenarios import ScenarioResult


@dataclass(frozen=True)
class StraightFigures:
    speed_mps: float  # average CoM speed over the evaluation window
    left_offset_m: float  # mean lateral offset of left/right footholds from the CoM path
    right_offset_m: float
    n_steps: int


def drift_m(result: ScenarioResult, window_s: float = 0.8) -> float:
    """Horizontal distance between the initial CoM and the CoM averaged over the last ``window_s``."""
    i0 = np.searchsorted(result.t, result.t[-1] - window_s)
    end = result.com[i0:, :2].mean(axis=0)
    return float(np.linalg.norm(end - result.com[0, :2]))


def max_excursion_m(result: ScenarioResult) -> float:
    return float(np.max(np.linalg.norm(result.com[:, :2] - result.com[0, :2], axis=1)))


def straight_figures(result: ScenarioResult, n_eval_steps: int = 12) -> StraightFigures:
    """Speed and step-width figures over the last ``n_eval_steps`` steps of a straight walk."""
    steps = result.steps[-n_eval_steps:]
    t0, t1 = steps[0].t_touchdown, steps[-1].t_touchdown
    speed = result.speed_over(t0, t1)
    i0, i1 = np.searchsorted(result.t, [t0, t1])
    # CoM path: least-squares line through the CoM over the window, in the walking direction
    com = result.com[i0:i1, :2]
    yaw = float(np.mean(result.pelvis_yaw[i0:i1]))
    lateral = np.array((-math.sin(yaw), math.cos(yaw)))
    path_lat = float(np.mean(com @ lateral))
    left = [np.dot(s.landed_xy, lateral) - path_lat for s in steps if s.foot == LEFT]
    right = [np.dot(s.landed_xy, lateral) - path_lat for s in steps if s.foot != LEFT]
    return StraightFigures(speed, float(np.mean(left)), float(np.mean(right)), len(steps))


def final_heading_error_rad(result: ScenarioResult, target_rad: float, window_s: float = 0.8) -> float:
    i0 = np.searchsorted(result.t, result.t[-1] - window_s)
    return float(math.remainder(float(np.mean(result.pelvis_yaw[i0:])) - target_rad, 2 * math.pi))


def placement_error_m(result: ScenarioResult) -> np.ndarray:
    """Distance between each landed foothold and its (frozen) ALIP target."""
    return np.array([math.dist(s.landed_xy, s.target_xy) for s in result.steps[1:]])


def saturation_percent(result: ScenarioResult) -> float:
    """Mean percentage of saturated joints over the run."""
    return 100.0 * float(np.mean(result.saturation))


def slip_p99_mps(result: ScenarioResult) -> float:
    """99th percentile of the stance-sole horizontal speed (docs/WALKING.md sec. 5: log foot slip).

    Dominated by the ~30 ms after each touchdown (impact slide); mid-stance it is a few mm/s.
    """
    return float(np.percentile(result.stance_slip_mps, 99)) if len(result.stance_slip_mps) else 0.0


def slip_median_mps(result: ScenarioResult) -> float:
    return float(np.median(result.stance_slip_mps)) if len(result.stance_slip_mps) else 0.0

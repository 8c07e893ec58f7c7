"""Locomotion limits shared by planner (STL), MPC (boxes) and evaluation.

One source: ``shared/limits.toml``. Everything that bounds what the biped can
walk reads it through :func:`load_limits`, so the STL specs the planner is
trained with and the constraints the MPC enforces can never disagree.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np

from shared.config import load_dataclass

LIMITS_PATH = Path(__file__).with_name("limits.toml")


@dataclasses.dataclass(frozen=True)
class LocomotionLimits:
    step_time_s: float
    horizon_steps: int
    lip_com_height_m: float
    v_sag_min_mps: float
    v_sag_max_mps: float
    v_lat_max_mps: float
    dtheta_max_rad: float
    turn_full_below_mps: float
    turn_max_speed_mps: float
    turn_ratio_at_max_speed: float
    foot_x_min_m: float
    foot_x_max_m: float
    com_x_rel_max_m: float
    robot_radius_m: float
    pedestrian_radius_m: float
    personal_space_m: float


def load_limits(path: str | Path = LIMITS_PATH) -> LocomotionLimits:
    """Load and validate the limits file (clear error naming file/key/type)."""
    return load_dataclass(path, LocomotionLimits)


def turn_ratio(speed_mps: float | np.ndarray, full_below_mps: float, max_speed_mps: float, ratio_at_max: float):
    """Share of the full heading change per step the walking controller allows at this speed
    (the turn envelope, shared/limits.toml): 1 up to ``full_below_mps``, then linearly down to
    ``ratio_at_max`` at ``max_speed_mps`` and above. Scalars or arrays (the MPC's horizon)."""
    x = np.clip((np.abs(speed_mps) - full_below_mps) / max(max_speed_mps - full_below_mps, 1e-9), 0.0, 1.0)
    return 1.0 - x * (1.0 - ratio_at_max)

"""MPC service configuration (``services/mpc/config.toml``).

Locomotion limits (step time, horizon, velocity / foot / heading boxes, radii)
are NOT here: they come from ``shared/limits.toml`` so the planner's STL specs
and the MPC constraints cannot disagree. This file holds only what is private
to the step planner: model height, weights, barrier tuning, SQP and service
behaviour.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

from shared.config import ANY, NON_NEGATIVE, POSITIVE, Range, load_dataclass

CONFIG_PATH = Path(__file__).with_name("config.toml")


@dataclasses.dataclass(frozen=True)
class CostWeights:
    """Weights of paper eqs. (6)-(7)."""

    RANGES = {
        "track_waypoint": NON_NEGATIVE,
        "sagittal_velocity": NON_NEGATIVE,
        "heading_change": NON_NEGATIVE,
        "foot_rate": NON_NEGATIVE,
        "velocity_rate": NON_NEGATIVE,
        "terminal_goal": NON_NEGATIVE,
        "stop_velocity": NON_NEGATIVE,
    }

    track_waypoint: float = 10.0  # per waypoint, on |p_k - w_k|^2 (1/m^2)
    sagittal_velocity: float = 1.0  # on (v_k - v_ref_k)^2, v_ref from the path spacing
    heading_change: float = 2.0  # on dtheta_k^2
    foot_rate: float = 0.5  # on (p_k - p_{k-1})^2: smooth foot placements
    velocity_rate: float = 2.0  # on (v_{k+1} - v_k)^2, k from the plan start: gradual speed changes
    terminal_goal: float = 5.0  # on |p_N - g|^2, paper eq. (7)
    stop_velocity: float = 20.0  # replaces sagittal_velocity in stop mode (v_ref = 0)


@dataclasses.dataclass(frozen=True)
class BarrierConfig:
    """Discrete control barrier h(x_{k+1}) >= (1 - gamma) h(x_k), paper eq. (8).

    h = |p_robot - p_ped| - (robot_radius + pedestrian_radius + margin_m): the
    clearance (centre distance minus both radii) in excess of ``margin_m``.
    """

    RANGES = {
        "gamma": Range(gt=0, le=1),
        "margin_m": NON_NEGATIVE,
        "range_m": POSITIVE,
        "max_pedestrians": Range(ge=0),  # 0 = no barrier rows
        "slack_linear_penalty": NON_NEGATIVE,
        "slack_quadratic_penalty": NON_NEGATIVE,
        "slack_tolerance_m": NON_NEGATIVE,
        "prediction_error_mps": NON_NEGATIVE,
        "prediction_error_cap_m": NON_NEGATIVE,
        "row_activation_m": NON_NEGATIVE,
    }

    gamma: float = 0.5
    margin_m: float = 0.2
    range_m: float = 4.0  # consider pedestrians whose predicted distance gets below this
    max_pedestrians: int = 8  # closest first; more are dropped and flagged
    slack_linear_penalty: float = 1.0e4  # exact penalty: slack stays 0 while feasible
    slack_quadratic_penalty: float = 1.0e4
    slack_tolerance_m: float = 1.0e-3  # slack above this marks the plan infeasible
    prediction_error_mps: float = 0.3  # barrier radius grows by this x prediction time ...
    prediction_error_cap_m: float = 0.15  # ... up to this (constant-velocity prediction error)
    row_activation_m: float = 1.0  # QP keeps barrier rows with residual below this (others checked only)


@dataclasses.dataclass(frozen=True)
class SqpConfig:
    RANGES = {
        "max_iterations": Range(ge=1),
        "trust_region_dtheta_rad": POSITIVE,
        "step_tolerance": NON_NEGATIVE,
        "merit_tolerance": NON_NEGATIVE,
        "qp_max_iter": Range(ge=1),
        "qp_eps_abs": POSITIVE,
        "qp_eps_rel": NON_NEGATIVE,
    }
    max_iterations: int = 4  # QP solves per MPC call, hard cap (real time)
    trust_region_dtheta_rad: float = 0.25  # |dtheta - dtheta_lin| per iteration
    step_tolerance: float = 1.0e-2  # stop when max |du| (m, rad) is below this
    merit_tolerance: float = 1.0e-3  # ... or when a full step lowered the merit by less than this (relative)
    qp_max_iter: int = 40
    qp_eps_abs: float = 1.0e-6
    qp_eps_rel: float = 1.0e-7


@dataclasses.dataclass(frozen=True)
class ServiceConfig:
    RANGES = {
        "replan_rate_hz": POSITIVE,
        "goal_tolerance_m": POSITIVE,
        "path_timeout_s": POSITIVE,
        "fallback_speed_mps": POSITIVE,
        "touchdown_guard_s": NON_NEGATIVE,
        "min_reference_speed_mps": NON_NEGATIVE,
        "max_reference_speed_mps": POSITIVE,
        "max_touchdown_speed_mps": POSITIVE,
        # signed (a negative floor allows backing away); MpcCore raises it to shared v_sag_min_mps,
        # so any finite value is safe
        "min_touchdown_speed_mps": ANY,
        "yield_range_m": NON_NEGATIVE,
        "yield_approach_speed_mps": NON_NEGATIVE,
    }
    replan_rate_hz: float = 10.0  # re-solve rate between steps
    goal_tolerance_m: float = 0.3  # stop in place within this distance of the goal
    path_timeout_s: float = 1.0  # older paths are stale -> goal_fallback
    fallback_speed_mps: float = 0.6  # mean speed of the straight walk to the goal
    touchdown_guard_s: float = 0.03  # no mid-step re-plan this close to the touchdown (core.due)
    # mean-speed band of the references along the planner's path (core._path_waypoints): the
    # floor keeps the robot from freezing behind its own slowed-down predictions; the cap leaves
    # the walking controller room below v_sag_max (its speed loop overshoots by ~0.2 m/s while
    # accelerating)
    min_reference_speed_mps: float = 0.3
    max_reference_speed_mps: float = 0.65
    # MpcCore's upper velocity box (touchdown CoM velocity), below the shared v_sag_max (1.0):
    # the WBC fell at ~1.1 m/s combined with 15 deg heading changes (dense_group replay), and its
    # per-step speed loop overshoots the command by up to ~0.2 m/s while accelerating
    max_touchdown_speed_mps: float = 0.8
    # ... and its lower bound, above the shared v_sag_min (-0.1): backing away at 0.1 m/s is no
    # defence, but it is a local optimum of the heading-linearised SQP once the robot faces away
    # from its route (heading gradient zero at 180 deg): the robot walked backwards to its goal
    # for 40 s after dodging round (dense_group, eval seed 4). Forward-only, it turns round.
    min_touchdown_speed_mps: float = 0.0
    # plan heading changes within the walking controller's turn envelope (shared/limits.toml
    # turn_*: 15 deg per step up to 0.5 m/s, 5 deg from 1.0 m/s), not only the flat dtheta_max:
    # the WBC clips what exceeds it, so an unaware plan turns less than it predicts. Off in the
    # shipped config (today's behaviour at the 0.8 m/s box); the Remark 1 "walkable" arm turns it on
    model_turn_envelope: bool = False
    # infeasible plan along the path -> plan a stop in place instead (MpcCore._yield); only for
    # crowds that react to the robot (config.toml)
    yield_when_infeasible: bool = False
    yield_range_m: float = 3.0  # ... when a pedestrian this close to the plan start ...
    yield_approach_speed_mps: float = 0.3  # ... walks towards it faster than this

    def validate(self) -> None:
        if not self.min_reference_speed_mps <= self.max_reference_speed_mps:
            raise ValueError(
                f"service.min_reference_speed_mps: must be <= service.max_reference_speed_mps "
                f"({self.max_reference_speed_mps}), got {self.min_reference_speed_mps}"
            )


@dataclasses.dataclass(frozen=True)
class MpcConfig:
    RANGES = {"gravity_mps2": POSITIVE}
    # The LIP height H is not here: shared/limits.toml lip_com_height_m, the height the walking
    # controller's ALIP holds, so the MPC predicts the dynamics the WBC produces.
    gravity_mps2: float = 9.81
    weights: CostWeights = dataclasses.field(default_factory=CostWeights)
    barrier: BarrierConfig = dataclasses.field(default_factory=BarrierConfig)
    sqp: SqpConfig = dataclasses.field(default_factory=SqpConfig)
    service: ServiceConfig = dataclasses.field(default_factory=ServiceConfig)


def load_mpc_config(path: str | Path = CONFIG_PATH, overrides: dict | None = None) -> MpcConfig:
    """Load the MPC config strictly (unknown / missing / mistyped keys raise ConfigError)."""
    return load_dataclass(path, MpcConfig, overrides)

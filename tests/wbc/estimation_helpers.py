"""Shared by the estimator and touchdown tests: a lockstep walk that logs what those tests judge.

``walk`` drives the real WalkingController on the real MuJoCo model (LockstepSim, optional
terrain and hardware model) with one step command per step, as scenarios.run_scenario does, and
records per tick the estimate's error against ground truth (when the estimator is on) and per step
when the swing sole first touched the ground (from the simulator's contact forces, which the
controller does not read in "kinematic" touchdown mode) and when the gait switched.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

import numpy as np

from robot_model.hardware import HardwareConfig
from robot_model.terrain import Terrain
from services.wbc.config import WalkingConfig
from services.wbc.controller import WalkingController
from services.wbc.estimator import EstimateError
from services.wbc.gait import GaitMode
from services.wbc.lockstep import LockstepSim, walking_tick

#: a swing-sole ground force above this (N) is a contact (the sim's, for judging only)
CONTACT_N = 5.0


@dataclass
class StepLog:
    index: int  # gait step count after the switch
    foot: int  # the foot that landed
    t_switch: float  # sim time of the tick on which the gait switched
    phase_before: float  # the gait phase on the tick before the switch
    t_contact: float  # first tick in s >= min_switch_phase with the swing sole's force > CONTACT_N (nan: none)
    phase_contact: float
    t_force: float  # first such tick with the force above touchdown_force_n (the force rule's), nan: none
    x_landed: float  # estimated x of the landed sole


@dataclass
class WalkLog:
    steps: list[StepLog] = field(default_factory=list)
    error: EstimateError = field(default_factory=EstimateError)
    max_abs_pos_err: np.ndarray = field(default_factory=lambda: np.zeros(3))  # m, per axis
    final_pos_err: np.ndarray = field(default_factory=lambda: np.zeros(3))
    fell: bool = False
    fall_reason: str = ""
    t_end: float = 0.0
    ctrl: WalkingController | None = None
    sim: LockstepSim | None = None


def config(estimator: bool = True, touchdown: str = "kinematic", controller: str = "passivity") -> WalkingConfig:
    """The default walking config with the estimator and the touchdown mode chosen."""
    cfg = WalkingConfig()
    return dataclasses.replace(
        cfg,
        controller=controller,
        estimator=dataclasses.replace(cfg.estimator, enabled=estimator),
        gait=dataclasses.replace(cfg.gait, touchdown=dataclasses.replace(cfg.gait.touchdown, mode=touchdown)),
    )


def walk(
    cfg: WalkingConfig,
    v_mps: float | None,
    duration_s: float,
    terrain: Terrain | None = None,
    hardware: HardwareConfig | None = None,
    start_s: float = 0.5,
) -> WalkLog:
    """Stand ``start_s``, then command ``v_mps`` every step (None: never, the robot stands)."""
    sim = LockstepSim(terrain=terrain, hardware=hardware)
    ctrl = WalkingController(cfg)
    ctrl.configure()
    log = WalkLog(ctrl=ctrl, sim=sim)
    s = sim.state
    sent = -1
    contact = force = (math.nan, math.nan)
    min_phase = cfg.gait.min_switch_phase
    for _ in range(int(round(duration_s / sim.control_dt))):
        t = sim.time
        gait = ctrl.gait
        if v_mps is not None and t >= start_s and ctrl.status.step_count != sent:
            ctrl.set_step_command(v_mps, 0.0)
            sent = ctrl.status.step_count
        walking = gait.mode == GaitMode.WALK
        if walking and gait.phase >= min_phase:
            f = s.foot_forces[gait.swing]
            if f > CONTACT_N and math.isnan(contact[0]):
                contact = (t, gait.phase)
            if f > cfg.gait.touchdown_force_n and math.isnan(force[0]):
                force = (t, gait.phase)
        count, phase, swing = gait.step_count, gait.phase, gait.swing
        tau = walking_tick(ctrl, sim)
        if cfg.estimator.enabled:
            est = ctrl.estimator
            log.error.add(
                est.base_linvel_world.tolist(), s.base_linvel_world.tolist(),
                est.base_quat_wxyz.tolist(), s.base_quat_wxyz.tolist(),
            )  # fmt: skip
            err = np.abs(est.base_pos - s.base_pos)
            np.maximum(log.max_abs_pos_err, err, out=log.max_abs_pos_err)
            log.final_pos_err[:] = est.base_pos - s.base_pos
        if ctrl.gait.step_count != count and walking:
            log.steps.append(
                StepLog(
                    ctrl.gait.step_count,
                    swing,
                    t,
                    phase,
                    contact[0],
                    contact[1],
                    force[0],
                    float(ctrl.dyn.foot_pos[swing, 0]),
                )  # fmt: skip
            )
            contact = force = (math.nan, math.nan)
        sim.step(tau)
        status = sim.fall_status()
        if status.fallen:
            log.fell, log.fall_reason = True, status.reason
            break
    log.t_end = sim.time
    return log

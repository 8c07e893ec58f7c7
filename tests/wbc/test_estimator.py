"""The base state estimator (services/wbc/estimator.py) on the real model and controller.

The controller runs closed loop on the estimate (IMU + encoders + leg kinematics: the default
config), in lockstep MuJoCo; ground truth is read only to score the estimate. Bounds are about 3x
what was measured (docs/WALKING.md sec. 7): ideal sensors standing 0.3 mm/s / 0.004 mrad, at
0.3 m/s 1.0 mm/s / 0.14 mrad, at 0.6 m/s 1.6 mm/s / 0.38 mrad; the sim's hardware model (sensor
noise, friction, latency) at 0.6 m/s 4.3 mm/s / 1.2 mrad.
"""

from __future__ import annotations

import math
import time

import numpy as np
import pytest

from robot_model.hardware import HardwareConfig
from services.sim.core import SimCore
from services.wbc.config import WalkingConfig, WbcConfig
from services.wbc.controller import WalkingController
from services.wbc.estimator import BaseStateEstimator, EstimateError
from services.wbc.lockstep import LockstepSim, walking_tick
from services.wbc.service import ADMITTED, REJECTED_SHAPE, WbcService
from shared import msgs, topics
from shared.config import ConfigError, from_dict
from tests.sim.helpers import sim_config
from tests.wbc.estimation_helpers import config, walk
from tests.wbc.helpers import assert_standing

STEPS_20 = 0.5 + 0.2 + 0.4 * 20 + 0.3  # stand, the half step, 20 steps, a margin (scenarios.straight)


def test_defaults_run_the_controller_on_the_estimate_with_kinematic_touchdown():
    cfg = WalkingConfig()
    assert cfg.estimator.enabled and cfg.gait.touchdown.mode == "kinematic"


def test_standing_estimate_matches_ground_truth():
    log = walk(config(), None, 3.0)
    assert not log.fell
    assert log.error.velocity_rms_mps < 0.002, log.error.velocity_rms_mps
    assert log.error.orientation_rms_rad < 1e-4, log.error.orientation_rms_rad
    assert np.all(log.max_abs_pos_err < 0.002), log.max_abs_pos_err


def test_walking_0p3_mps_estimate_error_and_drift():
    log = walk(config(), 0.3, 0.5 + 0.2 + 0.4 * 8 + 0.3)
    assert not log.fell, log.fall_reason
    assert len(log.steps) >= 8
    assert log.error.velocity_rms_mps < 0.005, log.error.velocity_rms_mps
    assert log.error.orientation_rms_rad < 1e-3, log.error.orientation_rms_rad
    # leg odometry: world x, y drift with foot slip; z is held on the ground's level
    assert np.all(log.max_abs_pos_err < (0.02, 0.02, 0.003)), log.max_abs_pos_err
    est = log.ctrl.estimator
    assert est.reinits == 0 and est.bad_imu_samples == 0 and est.healthy


@pytest.mark.slow
def test_closed_loop_walks_20_steps_at_0p6_mps_on_the_estimate():
    log = walk(config(), 0.6, STEPS_20)
    assert not log.fell, f"fell at {log.t_end:.2f} s: {log.fall_reason}"
    assert len(log.steps) >= 20
    assert log.error.velocity_rms_mps < 0.006, log.error.velocity_rms_mps
    assert log.error.orientation_rms_rad < 1.5e-3, log.error.orientation_rms_rad
    assert np.all(log.max_abs_pos_err < (0.05, 0.02, 0.003)), log.max_abs_pos_err
    speed = (log.sim.com()[0]) / (log.t_end - 0.7)
    assert speed == pytest.approx(0.6, rel=0.15)


@pytest.mark.slow
def test_closed_loop_with_sensor_noise_friction_and_latency():
    """The sim's hardware model (robot_model/hardware.py): noisy encoders and IMU, joint friction,
    1 ms more command latency."""
    log = walk(config(), 0.6, 0.5 + 0.2 + 0.4 * 12 + 0.3, hardware=HardwareConfig())
    assert not log.fell, f"fell at {log.t_end:.2f} s: {log.fall_reason}"
    assert len(log.steps) >= 12
    assert log.error.velocity_rms_mps < 0.012, log.error.velocity_rms_mps
    assert log.error.orientation_rms_rad < 3e-3, log.error.orientation_rms_rad
    assert abs(log.final_pos_err[2]) < 0.003


def _stand(ctrl: WalkingController, sim: LockstepSim, seconds: float) -> None:
    for _ in range(int(round(seconds / sim.control_dt))):
        sim.step(walking_tick(ctrl, sim))
        assert_standing(sim)


def test_bad_imu_samples_are_counted_held_and_flagged():
    """Non-finite or non-unit IMU samples: counted, replaced by the last good sample (orientation
    on the gyro alone), ``healthy`` False after max_bad_imu_ticks in a row; no exception, finite
    outputs, the robot keeps standing, and the estimate is back on ground truth afterwards."""
    cfg = config()
    sim = LockstepSim()
    ctrl = WalkingController(cfg)
    ctrl.configure()
    _stand(ctrl, sim, 0.5)
    est = ctrl.estimator
    limit = cfg.estimator.max_bad_imu_ticks
    s = sim.state
    bad_samples = [
        ("quat", np.array([math.nan, 0.0, 0.0, 0.0])),
        ("quat", np.zeros(4)),  # not a rotation
        ("quat", np.array([2.0, 0.0, 0.0, 0.0])),
        ("gyro", np.array([0.0, math.inf, 0.0])),
        ("acc", np.array([0.0, 0.0, -math.inf])),
    ]
    n_bad = 0
    for i in range(2 * limit):
        which, value = bad_samples[i % len(bad_samples)]
        quat = value if which == "quat" else s.imu_quat_wxyz
        gyro = value if which == "gyro" else s.imu_gyro_radps
        acc = value if which == "acc" else s.imu_acc_mps2
        tau = ctrl.step_sensors(sim.time, s.q_joint, s.dq_joint, quat, gyro, acc, s.foot_forces)
        n_bad += 1
        assert np.all(np.isfinite(tau))
        for out in (est.base_pos, est.base_quat_wxyz, est.base_linvel_world, est.base_angvel_body):
            assert np.all(np.isfinite(out))
        assert est.healthy == (i < limit), i
        sim.step(tau)
        assert_standing(sim)
    assert est.bad_imu_samples == n_bad
    _stand(ctrl, sim, 0.5)  # good samples again
    assert est.healthy and est.bad_imu_samples == n_bad
    assert est.counters()["estimator_bad_imu"] == n_bad
    err = EstimateError()
    err.add(est.base_linvel_world, s.base_linvel_world, est.base_quat_wxyz, s.base_quat_wxyz)
    assert err.velocity_rms_mps < 0.01 and err.orientation_rms_rad < 1e-3


def test_reset_starts_on_both_soles_at_the_given_xy():
    sim = LockstepSim()
    ctrl = WalkingController(config())
    ctrl.configure()
    est = BaseStateEstimator(ctrl.config.estimator, ctrl.dyn)
    est.reset((1.5, -2.0))
    s = sim.state
    est.update(0.0, s.q_joint, s.dq_joint, s.imu_quat_wxyz, s.imu_gyro_radps, s.imu_acc_mps2, -1)
    assert est.base_pos[0:2] == pytest.approx([1.5, -2.0])
    assert est.base_pos[2] == pytest.approx(s.base_pos[2], abs=1e-3)  # the keyframe's soles are on z = 0
    assert np.all(est.base_linvel_world == 0.0)


def test_estimator_update_costs_a_few_tens_of_microseconds():
    """Per tick cost while walking (single and double support), timed here; the target is < 30 us
    median on an idle machine (measured 8-16 us); this shared one only checks a loose bound."""
    sim = LockstepSim()
    ctrl = WalkingController(config())
    ctrl.configure()
    est = ctrl.estimator if hasattr(ctrl, "estimator") else None
    costs = []
    sent = -1
    s = sim.state
    for _ in range(1500):
        if sim.time > 0.3 and ctrl.status.step_count != sent:
            ctrl.set_step_command(0.4, 0.0)
            sent = ctrl.status.step_count
        tau = walking_tick(ctrl, sim)
        est = ctrl.estimator
        stance = ctrl.gait.stance if ctrl.gait.mode == 1 else -1
        # time a repeat of this tick's update on a copy of its state: the same work the tick did
        t0 = time.perf_counter_ns()
        est.update(sim.time, s.q_joint, s.dq_joint, s.imu_quat_wxyz, s.imu_gyro_radps, s.imu_acc_mps2, stance)
        costs.append(time.perf_counter_ns() - t0)
        sim.step(tau)
    us = np.array(costs[100:]) / 1e3
    median, p99 = float(np.median(us)), float(np.percentile(us, 99))
    print(f"estimator update: median {median:.1f} us, p99 {p99:.1f} us")
    assert median < 60.0, (median, p99)


def test_unknown_touchdown_mode_is_a_config_error_naming_the_key():
    with pytest.raises(ConfigError, match=r"walking\.gait\.touchdown\.mode: expected one of force, kinematic"):
        from_dict({"walking": {"gait": {"touchdown": {"mode": "sonar"}}}}, WbcConfig, "test")
    with pytest.raises(ConfigError, match=r"walking\.estimator\.orientation_gain"):
        from_dict({"walking": {"estimator": {"orientation_gain": 0.0}}}, WbcConfig, "test")
    from_dict({"walking": {"estimator": {"enabled": False}, "gait": {"touchdown": {"mode": "force"}}}}, WbcConfig, "t")


# ---------------------------------------------------------------------------- the service


def _state(core: SimCore) -> msgs.RobotState:
    m = msgs.RobotState()
    core.fill_state(m)
    m.header.sim_time_s = core.time_s
    m.tick = core.tick
    return m


def _service(estimator: bool, touchdown: str) -> WbcService:
    walking = from_dict(
        {"estimator": {"enabled": estimator}, "gait": {"touchdown": {"mode": touchdown}}}, WalkingConfig, "test"
    )
    return WbcService(None, WbcConfig(walking=walking), realtime=False)


@pytest.mark.parametrize(
    "estimator, touchdown, cleared, verdict",
    [
        (True, "kinematic", "imu_quat_wxyz", REJECTED_SHAPE),  # the estimator reads the IMU
        (True, "kinematic", "imu_linear_accel_mps2", REJECTED_SHAPE),
        (True, "kinematic", "gt_base_linvel_world_mps", ADMITTED),  # ground truth only scores it
        (True, "kinematic", "left_foot_force_n", ADMITTED),  # no force sensing needed
        (True, "force", "left_foot_force_n", REJECTED_SHAPE),
        (False, "force", "gt_base_quat_wxyz", REJECTED_SHAPE),  # ground truth is the base state
        (False, "force", "imu_gyro_radps", ADMITTED),
    ],
)
def test_admit_state_checks_the_fields_the_mode_reads(estimator: bool, touchdown: str, cleared: str, verdict: str):
    svc = _service(estimator, touchdown)
    core = SimCore(sim_config(crowd={"scenario": ""}))
    assert svc.admit_state(_state(core), 0) == ADMITTED
    core.step_tick()
    m = _state(core)
    m.ClearField(cleared)
    assert svc.admit_state(m, 0) == verdict


def test_service_on_the_estimator_reports_its_error_against_ground_truth():
    """The live path: the sim core's messages (its default hardware model: noisy sensors), the
    service on the IMU and encoder fields; ground truth only in the diagnostics counters."""
    svc = _service(True, "kinematic")
    core = SimCore(sim_config(crowd={"scenario": ""}, hardware={}))
    for _ in range(400):
        state = _state(core)
        assert svc.admit_state(state, 0) == ADMITTED
        outs = svc.update({topics.ROBOT_STATE: state}, state.header.sim_time_s)
        assert core.apply_command(outs[0].msg.torque_nm)
        core.step_tick()
    assert not core.fallen
    c = svc.extra_counters()
    assert c["estimator_error_samples"] == 40  # every 10th tick
    assert c["estimator_velocity_rms_mmps"] < 10, c
    assert c["estimator_orientation_rms_urad"] < 5000, c
    assert c["estimator_bad_imu"] == 0 and c["estimator_unhealthy"] == 0

"""SimCore with the hardware model (robot_model/hardware.py): friction, torque-speed limit,
command latency and sensor noise in the live sim's tick and state message."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

import robot_model as rm
from robot_model.hardware import HardwareConfig
from services.sim.config import CrowdConfig, SimConfig, load_sim_config
from services.sim.core import SimCore
from services.sim.scene import build_model
from shared import msgs
from shared.config import ConfigError
from shared.transport import Bus
from tests.sim.helpers import HARDWARE_OFF, PdResponder, running_service, sim_config, stand_pd, state_content, wait_for

TAU_MAX = np.asarray(rm.TORQUE_LIMITS_NM)
W0 = np.asarray(rm.VELOCITY_LIMITS_RADPS)
ELBOW = rm.JOINT_NAMES.index("left_elbow")


def core_with(**hardware) -> SimCore:
    """Empty world; the hardware model off except the given keys (a dict as in the TOML)."""
    return SimCore(sim_config(crowd={"scenario": ""}, hardware={**HARDWARE_OFF, **hardware}))


def floating(core: SimCore) -> SimCore:
    """Zero gravity, robot lifted clear of the floor: a joint's motion is its actuator's alone."""
    core.model.opt.gravity[:] = 0.0
    core.data.qpos[2] += 1.0
    mujoco.mj_forward(core.model, core.data)
    return core


def test_the_live_sim_defaults_to_every_part_on() -> None:
    assert SimConfig().hardware == HardwareConfig()
    assert load_sim_config().hardware == HardwareConfig()  # config.toml documents the defaults
    core = SimCore(SimConfig(crowd=CrowdConfig(scenario="")))
    hw = core.hardware
    assert hw.delay is not None and hw.delay.ticks == 1
    assert hw.actuator is not None and hw.actuator.corner_fraction == 0.5
    assert hw.noise is not None
    assert core.model.dof_frictionloss[6:].min() == 0.5 and core.model.dof_frictionloss[6:].max() == 2.0


@pytest.mark.parametrize(
    ("key", "value", "part"),
    [
        ("friction", {"enabled": False}, "friction"),
        ("torque_speed", {"enabled": False}, "actuator"),
        ("latency_ms", 0.0, "delay"),
        ("noise", {"enabled": False}, "noise"),
    ],
)
def test_each_part_switches_off_by_its_set_key(key: str, value: object, part: str) -> None:
    cfg = load_sim_config(overrides={"crowd": {"scenario": ""}, "hardware": {key: value}})
    core = SimCore(cfg)
    if part == "friction":
        assert not core.model.dof_frictionloss.any()
        assert core.hardware.noise is not None
    else:
        assert getattr(core.hardware, part) is None
        assert core.model.dof_frictionloss.any()


def test_bad_hardware_settings_fail_at_load_naming_the_key() -> None:
    with pytest.raises(ConfigError, match=r"--set: hardware.latency_ms: 1.5 ms is not a whole number of 1 ms"):
        load_sim_config(overrides={"hardware": {"latency_ms": 1.5}})
    with pytest.raises(ConfigError, match=r"--set hardware.noise.joint_position_rad: expected >= 0"):
        load_sim_config(overrides={"hardware": {"noise": {"joint_position_rad": -1.0}}})
    with pytest.raises(ConfigError, match=r"--set hardware.torque_speed.corner_fraction: expected >= 0 and < 1"):
        load_sim_config(overrides={"hardware": {"torque_speed": {"corner_fraction": 1.2}}})


def test_latency_applies_each_command_n_ticks_later() -> None:
    core = core_with(latency_ms=2.0)
    msg = msgs.RobotState()
    cmds = [np.full(rm.NUM_JOINTS, 0.5 * (k + 1)) for k in range(10)]
    for k, cmd in enumerate(cmds):
        assert core.apply_command(cmd)
        core.step_tick()
        expected = cmds[k - 2] if k >= 2 else np.zeros(rm.NUM_JOINTS)
        np.testing.assert_array_equal(core.data.ctrl, expected)
        np.testing.assert_array_equal(core.tau_applied, expected)  # the message reports the delivered torque
        core.fill_state(msg)
        assert list(msg.joint_torque_nm) == expected.tolist()
    core.reset()  # a new world: nothing left in the pipe
    assert core.apply_command(cmds[5])
    core.step_tick()
    assert not core.data.ctrl.any()


def test_torque_speed_limit_cuts_at_speed_counts_and_never_cuts_braking() -> None:
    peaks = {}
    for on in (False, True):
        core = floating(core_with(torque_speed={"enabled": on}))
        tau = np.zeros(rm.NUM_JOINTS)
        tau[ELBOW] = TAU_MAX[ELBOW]
        peak = 0.0
        for _ in range(150):
            core.apply_command(tau)
            core.step_tick()
            peak = max(peak, float(core._dq_joint[ELBOW]))
        peaks[on] = peak
        if not on:
            assert core.emf_limited_ticks == 0
            continue
        assert core.emf_limited_ticks > 100  # most of the run is past the corner speed
        assert core.tau_applied[ELBOW] < 0.2 * TAU_MAX[ELBOW]  # near no-load speed: little torque left
        # Reverse: full braking torque against the motion, not cut.
        before = core.emf_limited_ticks
        core.apply_command(-tau)
        core.step_tick()
        assert core.tau_applied[ELBOW] == -TAU_MAX[ELBOW]
        assert core.emf_limited_ticks == before
    assert peaks[False] > 2.0 * W0[ELBOW]
    assert W0[ELBOW] * 0.9 < peaks[True] <= W0[ELBOW] * 1.01


def _run_noisy(seed: int, ticks: int) -> tuple[SimCore, list[msgs.RobotState]]:
    core = core_with(noise={"enabled": True, "seed": seed})
    out = []
    for _ in range(ticks):
        msg = msgs.RobotState()
        core.fill_state(msg)
        out.append(msg)
        core.apply_command(stand_pd(np.asarray(msg.joint_position_rad), np.asarray(msg.joint_velocity_radps)))
        core.step_tick()
    return core, out


def test_noise_on_joint_and_imu_fields_with_the_configured_std_and_none_on_ground_truth() -> None:
    core = core_with(noise={"enabled": True, "seed": 4})
    d, msg = core.data, msgs.RobotState()
    err = {k: [] for k in ("q", "dq", "gyro", "acc")}
    for _ in range(2000):
        core.fill_state(msg)
        err["q"].append(np.asarray(msg.joint_position_rad) - d.qpos[7:])
        err["dq"].append(np.asarray(msg.joint_velocity_radps) - d.qvel[6:])
        err["gyro"].append(np.asarray(msg.imu_gyro_radps) - core._imu_gyro)
        err["acc"].append(np.asarray(msg.imu_linear_accel_mps2) - core._imu_acc)
        # ground truth is exact, and a resent state repeats its noise
        assert list(msg.gt_base_position_m) == d.qpos[0:3].tolist()
        assert list(msg.gt_base_quat_wxyz) == d.qpos[3:7].tolist()
        assert list(msg.gt_base_linvel_world_mps) == d.qvel[0:3].tolist()
        assert list(msg.gt_base_angvel_body_radps) == d.qvel[3:6].tolist()
        again = msgs.RobotState()
        core.fill_state(again)
        assert state_content(again) == state_content(msg)
        core.apply_command(stand_pd(np.asarray(msg.joint_position_rad), np.asarray(msg.joint_velocity_radps)))
        core.step_tick()
    assert not core.fallen
    for key, std in (("q", 0.001), ("dq", 0.05), ("gyro", 0.01), ("acc", 0.1)):
        assert np.std(err[key]) == pytest.approx(std, rel=0.05), key
    quat = np.asarray(msg.imu_quat_wxyz)
    assert np.linalg.norm(quat) == pytest.approx(1.0, abs=1e-12)
    angle = 2.0 * np.arccos(min(1.0, abs(float(np.dot(quat, core._imu_quat)))))
    assert 0.0 < angle < 0.05  # a small rotation of the true orientation


def test_noise_is_reproducible_by_seed_and_after_reset() -> None:
    _, a = _run_noisy(9, 300)
    core_b, b = _run_noisy(9, 300)
    _, c = _run_noisy(10, 300)
    assert [state_content(m) for m in a] == [state_content(m) for m in b]
    assert state_content(a[100]) != state_content(c[100])
    core_b.reset()
    first = msgs.RobotState()
    core_b.fill_state(first)
    assert state_content(first) == state_content(a[0])


def test_all_off_is_plain_mujoco_bit_for_bit() -> None:
    """Hardware off: each tick is ctrl = clamped command, one mj_step, state = MjData, as before."""
    core = core_with()
    model = build_model(core.crowd.radius, False, core.scenario.robot.goal_m)
    data = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, data, mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_KEY, rm.STAND_KEYFRAME))
    data.qpos[0:2] = core.scenario.robot.start_m
    data.qpos[3:7] = core.data.qpos[3:7]
    mujoco.mj_forward(model, data)
    msg = msgs.RobotState()
    for k in range(300):
        q, dq = data.qpos[7:].copy(), data.qvel[6:].copy()
        tau = stand_pd(q, dq) + (400.0 if k == 50 else 0.0)  # and one tick of clamping
        core.apply_command(tau)
        core.step_tick()
        data.ctrl[:] = np.clip(tau, -TAU_MAX, TAU_MAX)
        mujoco.mj_step(model, data)
        assert np.array_equal(core.data.qpos, data.qpos) and np.array_equal(core.data.qvel, data.qvel)
        core.fill_state(msg)
        assert list(msg.joint_position_rad) == data.qpos[7:].tolist()
        assert list(msg.joint_velocity_radps) == data.qvel[6:].tolist()
        assert list(msg.imu_quat_wxyz) == data.sensordata[0:4].tolist()
        assert list(msg.imu_gyro_radps) == data.sensordata[4:7].tolist()
        assert list(msg.imu_linear_accel_mps2) == data.sensordata[7:10].tolist()
    assert core.emf_limited_ticks == 0


def test_the_service_exports_the_torque_speed_counter(router_endpoint: str, namespace: str) -> None:
    """Defaults on, over Zenoh in lockstep: the robot stands on noisy joints, the counter is exported."""
    ticks = 300
    cfg = sim_config(mode="lockstep", max_sim_time_s=ticks / 1000.0, crowd={"scenario": ""}, hardware={})
    assert cfg.hardware == HardwareConfig()
    with Bus("sim", namespace=namespace) as sim_bus, Bus("wbc", namespace=namespace) as ctrl_bus:
        responder = PdResponder(ctrl_bus)
        with running_service(sim_bus, cfg) as svc:
            assert wait_for(lambda: svc.stopping, 30.0), f"lockstep stalled at tick {svc.core.tick}"
            counters = svc.extra_counters()
    assert counters["ticks"] == ticks and "emf_limited_ticks" in counters
    assert counters["emf_limited_ticks"] == svc.core.emf_limited_ticks
    assert ticks in responder.contents and not svc.core.fallen

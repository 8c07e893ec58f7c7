"""The hardware model (robot_model/hardware.py) on the real MuJoCo model and on its own."""

from __future__ import annotations

import dataclasses

import mujoco
import numpy as np
import pytest

import robot_model as rm
from robot_model.hardware import (
    ActuatorModel,
    CommandDelay,
    FrictionConfig,
    HardwareConfig,
    NoiseConfig,
    SensorNoise,
    TorqueSpeedConfig,
    apply_to_model,
)
from services.wbc.lockstep import LockstepSim
from shared.config import ConfigError, from_dict

TAU_MAX = np.asarray(rm.TORQUE_LIMITS_NM)
W0 = np.asarray(rm.VELOCITY_LIMITS_RADPS)
OFF = HardwareConfig.off()
ELBOW = rm.JOINT_NAMES.index("left_elbow")


def only(**parts) -> HardwareConfig:
    """Everything off but the given parts."""
    return dataclasses.replace(OFF, **parts)


# ------------------------------------------------------------------ friction


def test_friction_figures_per_joint() -> None:
    model, _ = rm.load_mujoco()
    assert not model.dof_frictionloss.any()  # digit.xml has none: the hardware model adds it
    apply_to_model(model, HardwareConfig())
    expected = {"hip_roll": 1.0, "hip_yaw": 1.0, "hip_pitch": 0.5, "knee": 0.5, "ankle_pitch": 1.0}
    expected |= {"ankle_roll": 1.0, "shoulder_roll": 2.0, "shoulder_pitch": 2.0, "shoulder_yaw": 2.0, "elbow": 2.0}
    for name in rm.JOINT_NAMES:
        dof = model.jnt_dofadr[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, name)]
        assert model.dof_frictionloss[dof] == expected[name.split("_", 1)[1]], name
    assert not model.dof_frictionloss[0:6].any()  # never on the free joint


def _elbow_travel(friction: bool, torque_nm: float, seconds: float = 0.5) -> float:
    """Elbow travel (rad) under a constant torque, robot floating in zero gravity (no contacts)."""
    model, data = rm.load_mujoco()
    apply_to_model(model, HardwareConfig() if friction else OFF)
    model.opt.gravity[:] = 0.0
    data.qpos[2] += 1.0
    mujoco.mj_forward(model, data)
    q0 = float(data.qpos[7 + ELBOW])
    data.ctrl[ELBOW] = torque_nm
    for _ in range(round(seconds / model.opt.timestep)):
        mujoco.mj_step(model, data)
    return abs(float(data.qpos[7 + ELBOW]) - q0)


def test_friction_holds_a_joint_below_its_breakaway_torque() -> None:
    # 1.5 N m on the elbow (friction 2 N m): it swings freely without friction, stays put with it
    # (MuJoCo's friction is a soft constraint: what is left is a creep of ~2 mrad/s).
    free, held = _elbow_travel(False, 1.5), _elbow_travel(True, 1.5)
    assert free > 0.2
    assert held < 0.01 * free
    # Above the friction it moves, driven by the excess only (3 - 2 = 1 N m ~ 1.5 N m free / 1.5).
    moving = _elbow_travel(True, 3.0)
    assert moving == pytest.approx(_elbow_travel(False, 1.0), rel=0.05)


def test_friction_off_leaves_the_model_as_compiled() -> None:
    model, _ = rm.load_mujoco()
    ref, _ = rm.load_mujoco()
    apply_to_model(model, OFF)
    assert np.array_equal(model.dof_frictionloss, ref.dof_frictionloss)
    assert np.array_equal(model.dof_solref, ref.dof_solref) and np.array_equal(model.dof_solimp, ref.dof_solimp)


# ------------------------------------------------------------------ torque-speed envelope


def test_envelope_motoring_falls_linearly_from_the_corner_to_the_no_load_speed() -> None:
    act = ActuatorModel(corner_fraction=0.5)
    for frac, expected in ((0.0, 1.0), (0.3, 1.0), (0.5, 1.0), (0.75, 0.5), (0.9, 0.2), (1.0, 0.0), (1.3, 0.0)):
        for sign in (1.0, -1.0):
            dq = sign * frac * W0
            tau = sign * TAU_MAX.copy()  # full torque along the motion
            cut = act.limit(tau, dq)
            np.testing.assert_allclose(np.abs(tau), expected * TAU_MAX, atol=1e-9)
            assert cut == (expected < 1.0)


@pytest.mark.parametrize("corner", [0.0, 0.5, 0.8])
def test_envelope_one_fast_joint_among_still_ones(corner: float) -> None:
    """The still-robot shortcut (no joint above its corner speed) must not hide one fast joint."""
    act = ActuatorModel(corner_fraction=corner)
    for frac in (0.0, 0.5 * corner, 0.999 * corner, 0.5 * (1.0 + corner), 0.999):
        dq = np.zeros(rm.NUM_JOINTS)
        dq[ELBOW] = frac * W0[ELBOW]
        tau = TAU_MAX.copy()
        cut = act.limit(tau, dq)
        expected = TAU_MAX[ELBOW] * min(1.0, (1.0 - frac) / (1.0 - corner))
        assert tau[ELBOW] == pytest.approx(expected, rel=1e-12)
        assert cut == (frac > corner)
        np.testing.assert_array_equal(np.delete(tau, ELBOW), np.delete(TAU_MAX, ELBOW))


def test_envelope_leaves_braking_torque_at_the_full_limit() -> None:
    act = ActuatorModel(corner_fraction=0.5)
    for frac in (0.0, 0.6, 1.0, 1.5):
        for sign in (1.0, -1.0):
            tau = -sign * TAU_MAX.copy()  # against the motion
            assert not act.limit(tau, sign * frac * W0)
            np.testing.assert_array_equal(tau, -sign * TAU_MAX)


def test_envelope_is_a_clip_per_joint_with_mixed_signs() -> None:
    act = ActuatorModel(corner_fraction=0.3)
    rng = np.random.default_rng(7)
    for _ in range(500):
        dq = rng.uniform(-1.2, 1.2, rm.NUM_JOINTS) * W0
        tau0 = rng.uniform(-1.0, 1.0, rm.NUM_JOINTS) * TAU_MAX
        tau = tau0.copy()
        cut = act.limit(tau, dq)
        hi = act.available(dq, np.ones(rm.NUM_JOINTS))
        lo = -act.available(dq, -np.ones(rm.NUM_JOINTS))
        np.testing.assert_allclose(tau, np.clip(tau0, lo, hi), atol=1e-9)
        assert cut == (not np.array_equal(tau, tau0))


def test_envelope_caps_joint_speed_in_the_physics() -> None:
    """Full torque on a floating elbow: without the envelope it overshoots its no-load speed."""
    peaks = {}
    for on in (False, True):
        sim = LockstepSim(hardware=only(torque_speed=TorqueSpeedConfig()) if on else OFF)
        sim.model.opt.gravity[:] = 0.0
        sim.data.qpos[2] += 1.0
        mujoco.mj_forward(sim.model, sim.data)
        tau = np.zeros(rm.NUM_JOINTS)
        tau[ELBOW] = TAU_MAX[ELBOW]
        peak = 0.0
        for _ in range(200):  # 0.2 s: stays clear of the elbow's joint limit
            peak = max(peak, float(sim.step(tau).dq_joint[ELBOW]))
        peaks[on] = peak
        if on:
            assert sim.emf_limited_ticks > 0
    assert peaks[False] > 2.0 * W0[ELBOW]
    assert W0[ELBOW] * 0.9 < peaks[True] <= W0[ELBOW] * 1.01


# ------------------------------------------------------------------ latency


@pytest.mark.parametrize("ticks", [1, 2, 5])
def test_delay_ring_returns_each_vector_exactly_n_ticks_later(ticks: int) -> None:
    delay = CommandDelay(ticks, 3)
    rng = np.random.default_rng(ticks)
    sent = rng.normal(size=(40, 3))
    for k in range(40):
        tau = sent[k].copy()
        delay.apply(tau)
        np.testing.assert_array_equal(tau, sent[k - ticks] if k >= ticks else np.zeros(3))
    delay.reset()
    tau = sent[0].copy()
    delay.apply(tau)
    assert not tau.any()


def test_lockstep_latency_delays_the_actuator_torque_by_whole_ticks() -> None:
    sim = LockstepSim(hardware=only(latency_ms=3.0))
    assert sim.hardware.delay is not None and sim.hardware.delay.ticks == 3
    cmds = [np.full(rm.NUM_JOINTS, float(k + 1)) for k in range(8)]
    for k, cmd in enumerate(cmds):
        sim.step(cmd)
        np.testing.assert_array_equal(sim.data.ctrl, cmds[k - 3] if k >= 3 else np.zeros(rm.NUM_JOINTS))


def test_latency_must_be_whole_control_ticks() -> None:
    assert CommandDelay.ticks_for(2.0, 0.001) == 2
    with pytest.raises(ValueError, match=r"hardware.latency_ms: 1.5 ms is not a whole number of 1 ms"):
        CommandDelay.ticks_for(1.5, 0.001)
    with pytest.raises(ValueError, match="not a whole number"):
        LockstepSim(hardware=only(latency_ms=0.5))


# ------------------------------------------------------------------ noise

QUAT = np.array([np.cos(0.3), 0.0, np.sin(0.3) * 0.6, np.sin(0.3) * 0.8])  # some unit quaternion


def _samples(noise: SensorNoise, n: int) -> dict[str, np.ndarray]:
    q, dq = np.linspace(-1, 1, rm.NUM_JOINTS), np.linspace(2, -2, rm.NUM_JOINTS)
    gyro, acc = np.array([0.1, -0.2, 0.3]), np.array([0.0, 0.0, 9.81])
    out = {k: np.empty((n, s)) for k, s in (("q", 20), ("dq", 20), ("gyro", 3), ("acc", 3), ("quat", 4))}
    for i in range(n):
        noise.apply(q, dq, QUAT, gyro, acc)
        out["q"][i] = noise.q - q
        out["dq"][i] = noise.dq - dq
        out["gyro"][i] = noise.gyro - gyro
        out["acc"][i] = noise.acc - acc
        out["quat"][i] = noise.quat
    return out


def _rotvec_body(q_true: np.ndarray, q_meas: np.ndarray) -> np.ndarray:
    """Small body-frame rotation vectors v with q_meas = q_true (x) exp(v / 2)."""
    w, x, y, z = q_true
    conj = np.array([w, -x, -y, -z])
    # conj (x) q_meas, row by row
    a0, a1, a2, a3 = conj
    b0, b1, b2, b3 = q_meas.T
    d = np.stack(
        (
            a0 * b0 - a1 * b1 - a2 * b2 - a3 * b3,
            a0 * b1 + a1 * b0 + a2 * b3 - a3 * b2,
            a0 * b2 - a1 * b3 + a2 * b0 + a3 * b1,
            a0 * b3 + a1 * b2 - a2 * b1 + a3 * b0,
        ),
        axis=1,
    )
    return 2.0 * d[:, 1:4] * np.sign(d[:, 0:1])  # small angles: v ~ 2 * vector part


def test_noise_has_the_configured_std_per_channel() -> None:
    cfg = NoiseConfig(
        seed=3,
        joint_position_rad=0.001,
        joint_velocity_radps=0.05,
        gyro_radps=0.01,
        accel_mps2=0.1,
        orientation_rad=0.005,
    )
    n = 6000  # 6000 x (20 or 3) samples: the std of the estimate is < 1 % per channel
    s = _samples(SensorNoise(cfg, block=256), n)
    for key, std in (("q", 0.001), ("dq", 0.05), ("gyro", 0.01), ("acc", 0.1)):
        assert np.std(s[key]) == pytest.approx(std, rel=0.03), key
        assert abs(np.mean(s[key])) < 4 * std / np.sqrt(s[key].size), key
        assert np.all(np.std(s[key], axis=0) == pytest.approx(std, rel=0.1)), key  # every component
    np.testing.assert_allclose(np.linalg.norm(s["quat"], axis=1), 1.0, atol=1e-12)
    v = _rotvec_body(QUAT, s["quat"])
    np.testing.assert_allclose(np.std(v, axis=0), 0.005, rtol=0.05)
    assert np.all(np.abs(np.mean(v, axis=0)) < 4 * 0.005 / np.sqrt(n))
    # independent channels and ticks (one block refill in between, too)
    assert abs(np.corrcoef(s["q"][:, 0], s["dq"][:, 0])[0, 1]) < 0.05
    assert abs(np.corrcoef(s["q"][:-1, 0], s["q"][1:, 0])[0, 1]) < 0.05


def test_noise_is_reproducible_by_seed_and_reset() -> None:
    a = _samples(SensorNoise(NoiseConfig(seed=11), block=16), 50)
    b_noise = SensorNoise(NoiseConfig(seed=11), block=16)
    b = _samples(b_noise, 50)
    c = _samples(SensorNoise(NoiseConfig(seed=12), block=16), 50)
    for k in a:
        np.testing.assert_array_equal(a[k], b[k])
        assert not np.array_equal(a[k], c[k])
    b_noise.reset()
    again = _samples(b_noise, 50)
    for k in a:
        np.testing.assert_array_equal(a[k], again[k])


def test_noise_never_writes_its_inputs() -> None:
    noise = SensorNoise(NoiseConfig())
    q, dq, quat, gyro, acc = np.ones(20), np.ones(20), QUAT.copy(), np.ones(3), np.ones(3)
    for _ in range(300):
        noise.apply(q, dq, quat, gyro, acc)
    assert (q == 1).all() and (dq == 1).all() and (gyro == 1).all() and (acc == 1).all()
    np.testing.assert_array_equal(quat, QUAT)


def test_lockstep_noise_on_measurements_not_on_ground_truth() -> None:
    sim = LockstepSim(hardware=only(noise=NoiseConfig(seed=5)))
    ref = LockstepSim()
    tau = np.zeros(rm.NUM_JOINTS)
    for _ in range(50):
        s, r = sim.step(tau), ref.step(tau)
    d = sim.data
    assert not np.array_equal(s.q_joint, d.qpos[7:]) and not np.array_equal(s.dq_joint, d.qvel[6:])
    assert not np.array_equal(s.imu_gyro_radps, r.imu_gyro_radps)
    # Noise does not feed back into the physics (zero torque: nothing reads the measurements).
    for name in ("base_pos", "base_quat_wxyz", "base_linvel_world", "base_angvel_body", "foot_forces"):
        np.testing.assert_array_equal(getattr(s, name), getattr(r, name), err_msg=name)
    assert s.base_pos.base is d.qpos  # ground truth: a view into MjData
    np.testing.assert_allclose(s.q_joint, d.qpos[7:], atol=0.006)


def test_lockstep_imu_fields_are_the_sensors_without_noise() -> None:
    sim = LockstepSim()
    stand = np.asarray(rm.STAND_JOINT_Q)
    for _ in range(300):  # a stiff joint PD holds the stand: the IMU then reads gravity's reaction
        s = sim.step(900.0 * (stand - sim.state.q_joint) - 15.0 * sim.state.dq_joint)
    m, d = sim.model, sim.data
    for field, sensor in (("imu_quat_wxyz", "imu_quat"), ("imu_gyro_radps", "imu_gyro"), ("imu_acc_mps2", "imu_acc")):
        sid = m.sensor(sensor)
        np.testing.assert_array_equal(getattr(s, field), d.sensordata[sid.adr[0] : sid.adr[0] + sid.dim[0]])
    assert np.linalg.norm(s.imu_acc_mps2) == pytest.approx(9.81, abs=0.5)


# ------------------------------------------------------------------ config


@pytest.mark.parametrize(
    ("table", "message"),
    [
        ({"latency_ms": -1.0}, r"key 'latency_ms': expected >= 0 and <= 100, got -1.0"),
        ({"latency_ms": 1e9}, r"key 'latency_ms': expected >= 0 and <= 100, got 1000000000.0"),
        ({"friction": {"knee_nm": -0.5}}, r"key 'friction.knee_nm': expected >= 0, got -0.5"),
        ({"torque_speed": {"corner_fraction": 1.0}}, r"'torque_speed.corner_fraction': expected >= 0 and < 1"),
        ({"noise": {"gyro_radps": -0.01}}, r"'noise.gyro_radps': expected >= 0, got -0.01"),
        ({"noise": {"seed": -1}}, r"'noise.seed': expected >= 0, got -1"),
        ({"noise": {"sigma": 1.0}}, r"'noise.sigma': unknown key"),
        ({"friction": {"enabled": 1}}, r"'friction.enabled': expected bool"),
    ],
)
def test_config_rejects_bad_values_with_a_clear_error(table: dict, message: str) -> None:
    with pytest.raises(ConfigError, match=message):
        from_dict(table, HardwareConfig, "hw.toml")


def test_config_built_in_code_is_checked_before_use() -> None:
    bad = only(friction=FrictionConfig(arm_nm=-2.0))
    with pytest.raises(ValueError, match=r"friction.arm_nm: expected >= 0, got -2.0"):
        LockstepSim(hardware=bad)
    with pytest.raises(ValueError, match="corner_fraction"):
        ActuatorModel(corner_fraction=1.0)
    with pytest.raises(ValueError, match=r"noise.accel_mps2: expected >= 0"):
        SensorNoise(NoiseConfig(accel_mps2=-0.1))


def test_defaults_are_all_on_and_off_is_all_off() -> None:
    on = HardwareConfig()
    assert on.friction.enabled and on.torque_speed.enabled and on.latency_ms == 1.0 and on.noise.enabled
    assert on.torque_speed.corner_fraction == 0.5
    n = on.noise
    assert (n.joint_position_rad, n.joint_velocity_radps, n.gyro_radps, n.accel_mps2, n.orientation_rad) == (
        0.001,
        0.05,
        0.01,
        0.1,
        0.005,
    )
    assert OFF.all_off and not on.all_off
    hw = LockstepSim().hardware
    assert hw.delay is None and hw.actuator is None and hw.noise is None


# ------------------------------------------------------------------ all off = before


def test_lockstep_all_off_is_the_plain_mujoco_loop_bit_for_bit() -> None:
    """LockstepSim() and LockstepSim(hardware=off) step exactly like MuJoCo with ctrl = torques."""
    sims = [LockstepSim(), LockstepSim(hardware=HardwareConfig.off())]
    model, data = rm.load_mujoco()
    stand = np.asarray(rm.STAND_JOINT_Q)
    for k in range(300):
        q, dq = data.qpos[7:], data.qvel[6:]
        tau = 900.0 * (stand - q) - 15.0 * dq + (250.0 if k == 100 else 0.0)  # a kick past some limits too
        for sim in sims:
            sim.step(tau)
        data.ctrl[:] = tau
        mujoco.mj_step(model, data)
        for sim in sims:
            assert np.array_equal(sim.data.qpos, data.qpos) and np.array_equal(sim.data.qvel, data.qvel)
            assert np.array_equal(sim.state.q_joint, data.qpos[7:])
            assert np.array_equal(sim.state.imu_acc_mps2, data.sensordata[-3:])

"""MuJoCo and Pinocchio load the same robot_model/digit.xml and must agree on it."""

from __future__ import annotations

import mujoco
import numpy as np
import pinocchio as pin
import pytest

import robot_model as rm


@pytest.fixture(scope="module")
def models():
    mj_model, mj_data = rm.load_mujoco()
    pin_model = rm.load_pinocchio()
    return mj_model, mj_data, pin_model, pin_model.createData()


def _random_qpos(mj_model: mujoco.MjModel, rng: np.random.Generator) -> np.ndarray:
    qpos = rm.stand_qpos()
    qpos[0:3] += rng.uniform(-0.5, 0.5, 3)
    quat = rng.normal(size=4)
    qpos[3:7] = quat / np.linalg.norm(quat)
    lo, hi = mj_model.jnt_range[1:, 0], mj_model.jnt_range[1:, 1]
    qpos[7:] = rng.uniform(lo, hi)
    return qpos


def test_structure_and_names(models):
    mj_model, _, pin_model, _ = models
    assert mj_model.nq == pin_model.nq == 7 + rm.NUM_JOINTS
    assert mj_model.nv == pin_model.nv == 6 + rm.NUM_JOINTS
    assert mj_model.nu == rm.NUM_JOINTS
    assert mj_model.neq == 0
    mj_joints = tuple(mj_model.joint(i).name for i in range(1, mj_model.njnt))
    assert mj_joints == rm.JOINT_NAMES
    assert tuple(pin_model.names[2:]) == rm.JOINT_NAMES
    for a in range(mj_model.nu):
        # actuator order == joint order, gear 1, limit == TORQUE_LIMITS_NM
        assert mj_model.actuator_trnid[a, 0] == a + 1
        assert mj_model.actuator(a).name == rm.JOINT_NAMES[a]
        assert mj_model.actuator_gear[a, 0] == 1.0
        assert mj_model.actuator_ctrlrange[a, 1] == pytest.approx(rm.TORQUE_LIMITS_NM[a])
    np.testing.assert_allclose(pin_model.effortLimit[6:], rm.TORQUE_LIMITS_NM)
    np.testing.assert_allclose(pin_model.velocityLimit[6:], rm.VELOCITY_LIMITS_RADPS)
    np.testing.assert_allclose(pin_model.armature, mj_model.dof_armature)
    for frame in rm.FOOT_FRAMES + (rm.IMU_SITE,):
        assert pin_model.existFrame(frame)
        assert mujoco.mj_name2id(mj_model, mujoco.mjtObj.mjOBJ_SITE, frame) >= 0


def test_mass_and_com_in_facts_range(models):
    mj_model, mj_data, pin_model, pin_data = models
    total = float(mj_model.body_subtreemass[1])
    assert 47.0 < total < 49.0  # docs/ROBOT.md "Masses": 47.93 kg
    assert pin.computeTotalMass(pin_model) == pytest.approx(total, abs=1e-9)
    com_height = float(mj_data.subtree_com[1][2])  # stand keyframe, soles at z = 0
    assert 0.90 <= com_height <= 0.96


def test_stand_keyframe_feet_flat_on_ground(models):
    mj_model, mj_data, _, _ = models
    mujoco.mj_resetDataKeyframe(mj_model, mj_data, 0)
    mujoco.mj_forward(mj_model, mj_data)
    for frame in rm.FOOT_FRAMES:
        site = mj_data.site(frame)
        assert abs(site.xpos[2]) < 1e-3
        np.testing.assert_allclose(site.xmat.reshape(3, 3), np.eye(3), atol=1e-9)  # flat and straight
    assert mj_data.site(rm.LEFT_SOLE_FRAME).xpos[1] == pytest.approx(-mj_data.site(rm.RIGHT_SOLE_FRAME).xpos[1])
    # no contact except the feet (none penetrating more than 1 mm)
    for i in range(mj_data.ncon):
        c = mj_data.contact[i]
        names = {mj_model.geom(c.geom1).name, mj_model.geom(c.geom2).name}
        assert names & set(rm.FOOT_GEOMS)
        assert c.dist > -1e-3
    np.testing.assert_allclose(rm.STAND_JOINT_Q, mj_data.qpos[7:])


def test_quat_and_velocity_conversion_roundtrip():
    rng = np.random.default_rng(1)
    mj_model, _ = rm.load_mujoco()
    for _ in range(10):
        qpos = _random_qpos(mj_model, rng)
        qvel = rng.normal(size=mj_model.nv)
        q = rm.mj_to_pin_q(qpos)
        v = rm.mj_to_pin_v(qpos, qvel)
        np.testing.assert_allclose(rm.pin_to_mj_q(q), qpos)
        np.testing.assert_allclose(rm.pin_to_mj_v(q, v), qvel, atol=1e-12)
        rot = pin.Quaternion(q[3:7]).toRotationMatrix()  # Pinocchio reads xyzw
        np.testing.assert_allclose(rot, rm.quat_wxyz_to_rotation(qpos[3:7]), atol=1e-12)
        q_out, v_out = np.empty(mj_model.nq), np.empty(mj_model.nv)
        rm.state_to_pin(qpos[:3], qpos[3:7], qvel[:3], qvel[3:6], qpos[7:], qvel[6:], q_out, v_out)
        np.testing.assert_allclose(q_out, q)
        np.testing.assert_allclose(v_out, v)


def test_mujoco_and_pinocchio_agree_at_random_configurations(models):
    mj_model, mj_data, pin_model, pin_data = models
    rng = np.random.default_rng(0)
    mj_mass = np.zeros((mj_model.nv, mj_model.nv))
    site_ids = [mujoco.mj_name2id(mj_model, mujoco.mjtObj.mjOBJ_SITE, f) for f in rm.FOOT_FRAMES]
    frame_ids = [pin_model.getFrameId(f) for f in rm.FOOT_FRAMES]
    for _ in range(20):
        qpos = _random_qpos(mj_model, rng)
        qvel = rng.normal(size=mj_model.nv)
        mj_data.qpos[:] = qpos
        mj_data.qvel[:] = qvel
        mujoco.mj_forward(mj_model, mj_data)
        q = rm.mj_to_pin_q(qpos)
        v = rm.mj_to_pin_v(qpos, qvel)
        pin.forwardKinematics(pin_model, pin_data, q, v)
        pin.updateFramePlacements(pin_model, pin_data)

        np.testing.assert_allclose(pin.centerOfMass(pin_model, pin_data, q), mj_data.subtree_com[1], atol=1e-10)
        for sid, fid in zip(site_ids, frame_ids):
            np.testing.assert_allclose(pin_data.oMf[fid].translation, mj_data.site_xpos[sid], atol=1e-10)
            np.testing.assert_allclose(pin_data.oMf[fid].rotation, mj_data.site_xmat[sid].reshape(3, 3), atol=1e-10)

        # Mass matrix: MuJoCo's is in qvel coordinates, Pinocchio's in v = T qvel with
        # T = diag(R^T, I, I), so M_mj = T^T M_pin T (equal kinetic energy).
        mujoco.mj_fullM(mj_model, mj_data, mj_mass)  # MuJoCo 4: (m, d, dst)
        m_pin = pin.crba(pin_model, pin_data, q)
        m_pin = np.triu(m_pin) + np.triu(m_pin, 1).T  # Pinocchio fills the upper triangle only
        t = np.eye(mj_model.nv)
        t[0:3, 0:3] = rm.quat_wxyz_to_rotation(qpos[3:7]).T
        np.testing.assert_allclose(t.T @ m_pin @ t, mj_mass, atol=1e-9)
        # Same kinetic energy from both, as a cross-check of the velocity conversion.
        assert 0.5 * v @ m_pin @ v == pytest.approx(0.5 * qvel @ mj_mass @ qvel, rel=1e-9)


def test_gravity_torque_matches(models):
    """Pinocchio's generalized gravity equals MuJoCo's bias force at zero velocity (joint part)."""
    mj_model, mj_data, pin_model, pin_data = models
    rng = np.random.default_rng(2)
    for _ in range(5):
        qpos = _random_qpos(mj_model, rng)
        mj_data.qpos[:] = qpos
        mj_data.qvel[:] = 0.0
        mujoco.mj_forward(mj_model, mj_data)
        g = pin.computeGeneralizedGravity(pin_model, pin_data, rm.mj_to_pin_q(qpos))
        np.testing.assert_allclose(g[6:], mj_data.qfrc_bias[6:], atol=1e-8)
        np.testing.assert_allclose(g[3:6], mj_data.qfrc_bias[3:6], atol=1e-8)

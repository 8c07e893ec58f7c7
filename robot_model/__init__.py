"""The Digit-like robot description: one MJCF file for both MuJoCo and Pinocchio.

``digit.xml`` is our own serial-chain model (see its header comment). This module loads it for
both libraries, exposes the robot constants derived from it, and holds the one place where
state is converted between the two libraries' conventions:

* MuJoCo free joint: ``qpos = [p_world(3), quat_wxyz(4), joints]``,
  ``qvel = [v_world(3), omega_body(3), joints]`` (linear velocity in the world frame,
  angular velocity in the body frame).
* Pinocchio free flyer: ``q = [p_world(3), quat_xyzw(4), joints]``,
  ``v = [v_body(3), omega_body(3), joints]`` (both in the body frame, docs/WALKING.md sec. 5 pitfall 1).

The joint order (and so the order of q, v and torques after the base) is the same in both
libraries and equals the actuator order.
"""

from __future__ import annotations

from pathlib import Path

import mujoco
import numpy as np
import pinocchio as pin

MODEL_PATH: Path = Path(__file__).with_name("digit.xml")

#: Actuated joints, in MJCF (== actuator == Pinocchio) order.
JOINT_NAMES: tuple[str, ...] = (
    "left_hip_roll",
    "left_hip_yaw",
    "left_hip_pitch",
    "left_knee",
    "left_ankle_pitch",
    "left_ankle_roll",
    "right_hip_roll",
    "right_hip_yaw",
    "right_hip_pitch",
    "right_knee",
    "right_ankle_pitch",
    "right_ankle_roll",
    "left_shoulder_roll",
    "left_shoulder_pitch",
    "left_shoulder_yaw",
    "left_elbow",
    "right_shoulder_roll",
    "right_shoulder_pitch",
    "right_shoulder_yaw",
    "right_elbow",
)
NUM_JOINTS: int = len(JOINT_NAMES)
LEFT_LEG: tuple[int, ...] = tuple(range(0, 6))  # indices into JOINT_NAMES
RIGHT_LEG: tuple[int, ...] = tuple(range(6, 12))
ARMS: tuple[int, ...] = tuple(range(12, 20))

#: Joint torque limits (Nm), docs/ROBOT.md "Actuators" (gear x motor ctrlrange); the ankle box keeps the
#: toe-motor limit |1.66 tau_roll| + |0.52 tau_pitch| <= 42 Nm (docs/WALKING.md sec. 6). Must equal
#: the actuator ctrlrange in digit.xml (checked by tests/robot_model).
_LEG_TORQUE = (113.0, 79.2, 216.9, 231.3, 40.0, 12.5)
_ARM_TORQUE = (113.0, 113.0, 79.2, 113.0)
TORQUE_LIMITS_NM: tuple[float, ...] = _LEG_TORQUE * 2 + _ARM_TORQUE * 2

#: Joint speed limits (rad/s) = max no-load motor speed / gear, docs/ROBOT.md "Actuators".
_LEG_SPEED = (4.58, 7.33, 8.51, 8.51, 11.5, 11.5)
_ARM_SPEED = (4.58, 4.58, 7.33, 4.58)
VELOCITY_LIMITS_RADPS: tuple[float, ...] = _LEG_SPEED * 2 + _ARM_SPEED * 2

#: Frames/sites at the centre of each sole (same name in MuJoCo (site) and Pinocchio (frame)).
LEFT_SOLE_FRAME: str = "left_sole"
RIGHT_SOLE_FRAME: str = "right_sole"
FOOT_FRAMES: tuple[str, str] = (LEFT_SOLE_FRAME, RIGHT_SOLE_FRAME)
#: Foot collision geoms (the only geoms allowed to touch the floor while the robot is up).
FOOT_GEOMS: tuple[str, str] = ("left_foot", "right_foot")
FLOOR_GEOM: str = "floor"
#: Geoms whose name starts with this are ground too (terrain added by robot_model.terrain): the feet
#: stand on them and any other robot geom touching them is a fall, as on the floor.
GROUND_GEOM_PREFIX: str = "ground_"
IMU_SITE: str = "imu"
BASE_BODY: str = "pelvis"
STAND_KEYFRAME: str = "stand"

#: Sole box, for CoP limits: half-length (x) and half-width (y), m.
FOOT_HALF_LENGTH_M: float = 0.1175
FOOT_HALF_WIDTH_M: float = 0.04


def load_mujoco() -> tuple[mujoco.MjModel, mujoco.MjData]:
    """Load the MJCF into MuJoCo; the data is reset to the ``stand`` keyframe (forward computed)."""
    model = mujoco.MjModel.from_xml_path(str(MODEL_PATH))
    data = mujoco.MjData(model)
    key = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_KEY, STAND_KEYFRAME)
    mujoco.mj_resetDataKeyframe(model, data, key)
    mujoco.mj_forward(model, data)
    return model, data


def load_pinocchio() -> pin.Model:
    """Build the Pinocchio model from the same MJCF; torque/speed limits are filled in.

    ``buildModelFromMJCF`` imports inertias, armature and damping but leaves ``effortLimit`` at
    inf (docs/ROBOT.md "Pinocchio"), so the actuator ctrlrange is read back from MuJoCo here.
    """
    model = pin.buildModelFromMJCF(str(MODEL_PATH))
    mj_model = mujoco.MjModel.from_xml_path(str(MODEL_PATH))
    effort = np.zeros(model.nv)
    for a in range(mj_model.nu):
        jid = int(mj_model.actuator_trnid[a, 0])
        jname = mujoco.mj_id2name(mj_model, mujoco.mjtObj.mjOBJ_JOINT, jid)
        pin_jid = model.getJointId(jname)
        gear = float(mj_model.actuator_gear[a, 0])
        effort[model.joints[pin_jid].idx_v] = gear * float(np.max(np.abs(mj_model.actuator_ctrlrange[a])))
    model.effortLimit = effort
    vel = np.full(model.nv, np.inf)
    vel[6:] = VELOCITY_LIMITS_RADPS
    model.velocityLimit = vel
    return model


def stand_qpos() -> np.ndarray:
    """Nominal standing MuJoCo qpos (the ``stand`` keyframe), a fresh copy."""
    model = mujoco.MjModel.from_xml_path(str(MODEL_PATH))
    key = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_KEY, STAND_KEYFRAME)
    return model.key_qpos[key].copy()


def _stand_joint_q() -> tuple[float, ...]:
    return tuple(float(x) for x in stand_qpos()[7:])


#: Nominal standing joint angles (rad), JOINT_NAMES order (from the ``stand`` keyframe).
STAND_JOINT_Q: tuple[float, ...] = _stand_joint_q()


# --------------------------------------------------------------------------------------------
# MuJoCo <-> Pinocchio state conversion (the only place it is done; docs/WALKING.md sec. 5 pitfall 1)
# --------------------------------------------------------------------------------------------


def quat_wxyz_to_rotation(quat_wxyz: np.ndarray) -> np.ndarray:
    """Rotation matrix (body -> world) of a unit quaternion given w-first."""
    w, x, y, z = float(quat_wxyz[0]), float(quat_wxyz[1]), float(quat_wxyz[2]), float(quat_wxyz[3])
    return np.array(
        (
            (1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)),
            (2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)),
            (2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)),
        )
    )


def mj_to_pin_q(qpos: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
    """MuJoCo qpos (quat wxyz) -> Pinocchio q (quat xyzw). ``out`` may be preallocated."""
    q = np.empty_like(qpos) if out is None else out
    q[0:3] = qpos[0:3]
    q[3:6] = qpos[4:7]
    q[6] = qpos[3]
    q[7:] = qpos[7:]
    return q


def pin_to_mj_q(q: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
    """Pinocchio q (quat xyzw) -> MuJoCo qpos (quat wxyz)."""
    qpos = np.empty_like(q) if out is None else out
    qpos[0:3] = q[0:3]
    qpos[3] = q[6]
    qpos[4:7] = q[3:6]
    qpos[7:] = q[7:]
    return qpos


def mj_to_pin_v(qpos: np.ndarray, qvel: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
    """MuJoCo qvel (linear world, angular body) -> Pinocchio v (both body frame)."""
    v = np.empty_like(qvel) if out is None else out
    rot = quat_wxyz_to_rotation(qpos[3:7])
    v[0:3] = rot.T @ qvel[0:3]
    v[3:] = qvel[3:]
    return v


def pin_to_mj_v(q: np.ndarray, v: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
    """Pinocchio v (body frame) -> MuJoCo qvel (linear world, angular body); ``q`` is Pinocchio's."""
    qvel = np.empty_like(v) if out is None else out
    rot = quat_wxyz_to_rotation(np.array((q[6], q[3], q[4], q[5])))
    qvel[0:3] = rot @ v[0:3]
    qvel[3:] = v[3:]
    return qvel


def state_to_pin(
    base_pos: np.ndarray,
    base_quat_wxyz: np.ndarray,
    base_linvel_world: np.ndarray,
    base_angvel_body: np.ndarray,
    q_joint: np.ndarray,
    dq_joint: np.ndarray,
    q_out: np.ndarray,
    v_out: np.ndarray,
) -> None:
    """Fill preallocated Pinocchio ``q_out``/``v_out`` from a robot-state message's fields."""
    q_out[0:3] = base_pos
    q_out[3:6] = base_quat_wxyz[1:4]
    q_out[6] = base_quat_wxyz[0]
    q_out[7:] = q_joint
    # v_lin(body) = R' v_lin(world), written out in scalars: at 1 kHz a rotation matrix built as an
    # array costs more than the arithmetic (robot_model.quat_wxyz_to_rotation is the same R)
    w, x, y, z = base_quat_wxyz.tolist()
    a, b, c = base_linvel_world.tolist()
    v_out[0] = (1 - 2 * (y * y + z * z)) * a + 2 * (x * y + w * z) * b + 2 * (x * z - w * y) * c
    v_out[1] = 2 * (x * y - w * z) * a + (1 - 2 * (x * x + z * z)) * b + 2 * (y * z + w * x) * c
    v_out[2] = 2 * (x * z + w * y) * a + 2 * (y * z - w * x) * b + (1 - 2 * (x * x + y * y)) * c
    v_out[3:6] = base_angvel_body
    v_out[6:] = dq_joint

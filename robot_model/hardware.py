"""Hardware-honest stand-in: what the ideal MuJoCo robot lacks compared to a real Digit.

One model, used by both the live sim (services/sim/core.py) and the lockstep harness
(services/wbc/lockstep.py), so a controller is tested against the same imperfections in both:

* joint dry friction (MuJoCo ``dof_frictionloss``), set on the MjModel at load (``apply_to_model``);
* a torque-speed (back-EMF) envelope on the torque an actuator can deliver (``ActuatorModel``);
* command latency: the torque applied is the one in force N control ticks earlier (``CommandDelay``);
* seeded gaussian noise on the joint and IMU measurements (``SensorNoise``), never on ground truth.

The controller's Pinocchio model is built from digit.xml and sees none of this: that is the point.
Figures and defaults: docs/ROBOT.md "Hardware model in the sim".

Everything that runs per tick works on buffers made at construction: no allocation beyond the
array views numpy makes when indexing, no Python loop over joints.
"""

from __future__ import annotations

import dataclasses

import mujoco
import numpy as np

import robot_model as rm
from shared.config import NON_NEGATIVE, Range, check_ranges

#: Joint-side dry friction per joint, N m (real-Digit figures): hip roll / hip yaw 1.0, hip pitch 0.5,
#: knee 0.5, the two toe-motor ankle joints 1.0, every arm joint 2.0.
_FRICTION_GROUP = {
    "hip_roll": "hip_roll_nm",
    "hip_yaw": "hip_yaw_nm",
    "hip_pitch": "hip_pitch_nm",
    "knee": "knee_nm",
    "ankle_pitch": "ankle_nm",
    "ankle_roll": "ankle_nm",
    "shoulder_roll": "arm_nm",
    "shoulder_pitch": "arm_nm",
    "shoulder_yaw": "arm_nm",
    "elbow": "arm_nm",
}


@dataclasses.dataclass(frozen=True)
class FrictionConfig:
    RANGES = {
        "hip_roll_nm": NON_NEGATIVE,
        "hip_yaw_nm": NON_NEGATIVE,
        "hip_pitch_nm": NON_NEGATIVE,
        "knee_nm": NON_NEGATIVE,
        "ankle_nm": NON_NEGATIVE,
        "arm_nm": NON_NEGATIVE,
    }
    enabled: bool = True
    hip_roll_nm: float = 1.0
    hip_yaw_nm: float = 1.0
    hip_pitch_nm: float = 0.5
    knee_nm: float = 0.5
    ankle_nm: float = 1.0  # ankle pitch and roll (the toe motors)
    arm_nm: float = 2.0

    def per_joint(self) -> np.ndarray:
        """Friction (N m) per actuated joint, robot_model.JOINT_NAMES order."""
        return np.array([getattr(self, _FRICTION_GROUP[n.split("_", 1)[1]]) for n in rm.JOINT_NAMES])


@dataclasses.dataclass(frozen=True)
class TorqueSpeedConfig:
    # < 1: at 1 the envelope would drop from the full limit to zero at one speed (a division by zero).
    RANGES = {"corner_fraction": Range(ge=0.0, lt=1.0)}
    enabled: bool = True
    # Corner speed / no-load speed. A motor on a voltage-limited drive can give at most
    # stall_torque * (1 - w / w_no_load); the drive's current limit caps that at the rated peak, so
    # the envelope is flat up to where the two meet. A peak limit of about half the stall torque
    # (typical of robot joint motors; Digit's motor data are not in this repository) puts that
    # corner at 0.5 of the no-load speed, and the falling part then has the motor's own slope.
    corner_fraction: float = 0.5


@dataclasses.dataclass(frozen=True)
class NoiseConfig:
    RANGES = {
        "seed": Range(ge=0),  # numpy's default_rng needs >= 0
        "joint_position_rad": NON_NEGATIVE,
        "joint_velocity_radps": NON_NEGATIVE,
        "gyro_radps": NON_NEGATIVE,
        "accel_mps2": NON_NEGATIVE,
        "orientation_rad": NON_NEGATIVE,
    }
    enabled: bool = True
    seed: int = 0
    # Standard deviations, per component (0 = none on that channel).
    joint_position_rad: float = 0.001
    joint_velocity_radps: float = 0.05
    gyro_radps: float = 0.01
    accel_mps2: float = 0.1
    orientation_rad: float = 0.005  # per axis of a small body-frame rotation applied to the IMU quaternion


@dataclasses.dataclass(frozen=True)
class HardwareConfig:
    """Which non-idealities the sim adds; every part on by default. ``off()``: the ideal sim."""

    # <= 100 ms: far past any motor bus, and the ring buffer (one row per tick) stays small.
    RANGES = {"latency_ms": Range(ge=0.0, le=100.0)}
    friction: FrictionConfig = dataclasses.field(default_factory=FrictionConfig)
    torque_speed: TorqueSpeedConfig = dataclasses.field(default_factory=TorqueSpeedConfig)
    # Command -> motor delay on top of the link's own (a command made from the state of tick k
    # is applied from tick k + 1 in the ideal sim). 1 ms = one 1 kHz bus cycle of a motor drive.
    # Must be a whole number of control ticks; 0 = off.
    latency_ms: float = 1.0
    noise: NoiseConfig = dataclasses.field(default_factory=NoiseConfig)

    @classmethod
    def off(cls) -> HardwareConfig:
        """Every part off: ideal torque sources, perfect sensors, no friction (the behaviour before)."""
        return cls(
            friction=FrictionConfig(enabled=False),
            torque_speed=TorqueSpeedConfig(enabled=False),
            latency_ms=0.0,
            noise=NoiseConfig(enabled=False),
        )

    def validate(self) -> None:
        for name in ("friction", "torque_speed", "noise"):
            check_ranges(getattr(self, name), f"{name}.")
        check_ranges(self)

    @property
    def all_off(self) -> bool:
        return not (self.friction.enabled or self.torque_speed.enabled or self.latency_ms > 0 or self.noise.enabled)


#: Time constant of the friction-loss constraint (MuJoCo's solreffriction, per dof). MuJoCo's
#: friction is soft: with its default 0.02 s an elbow held at 75 % of its friction creeps at
#: 8 mrad/s; 5 ms (five timesteps, as the feet's contact) cuts that to 2 mrad/s. Stiffer still
#: (solimp 0.99-0.999: 0.4 mrad/s) doubles the solver's iterations under a noisy controller's
#: jittering torque (4 -> 8, +30 us a tick), so the impedance stays at MuJoCo's default.
FRICTION_SOLREF: tuple[float, float] = (0.005, 1.0)


def apply_to_model(model: mujoco.MjModel, config: HardwareConfig) -> None:
    """Set the actuated joints' dry friction (``dof_frictionloss``) from ``config``.

    Friction off leaves the model as compiled (digit.xml has none). Call before stepping; the
    change needs no recompile (frictionloss is a per-step constraint bound).
    """
    if not config.friction.enabled:
        return
    check_ranges(config.friction, "hardware.friction.")
    dofs = _joint_dofs(model)
    model.dof_frictionloss[dofs] = config.friction.per_joint()
    model.dof_solref[dofs] = FRICTION_SOLREF


def _joint_dofs(model: mujoco.MjModel) -> np.ndarray:
    return np.array(
        [int(model.jnt_dofadr[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, n)]) for n in rm.JOINT_NAMES]
    )


class ActuatorModel:
    """Torque-speed envelope of a DC motor, applied in place to a joint-torque vector.

    Motoring (torque along the motion): the full limit up to the corner speed ``c * w0``, then
    linear down to zero at the no-load speed ``w0`` (rm.VELOCITY_LIMITS_RADPS). Braking (torque
    against the motion): the full limit at any speed, since back-EMF then helps the current.

    Written as per-side bounds ``upper = max(s * (w0 - dq), 0)`` and ``lower = min(-s * (w0 + dq), 0)``
    with slope ``s = tau_max / ((1 - c) w0)``: below the corner speed, and whenever the torque
    opposes the motion, the bound is at or beyond tau_max and so never binds (the actuator's
    ctrlrange and the sim's command clamp hold tau_max). No sign test: seven ufunc calls for the
    clip, three to tell whether it cut. Before them, three calls decide whether any joint is
    above its corner speed at all (the largest |speed| / corner speed): a robot standing or
    walking at a normal pace runs nothing more on ~98 % of the ticks.
    """

    def __init__(
        self,
        corner_fraction: float = 0.5,
        torque_limit: np.ndarray | None = None,
        no_load_speed: np.ndarray | None = None,
    ) -> None:
        if not 0.0 <= corner_fraction < 1.0:
            raise ValueError(f"corner_fraction: expected >= 0 and < 1, got {corner_fraction!r}")
        tau_max = np.asarray(rm.TORQUE_LIMITS_NM if torque_limit is None else torque_limit, dtype=float)
        w0 = np.asarray(rm.VELOCITY_LIMITS_RADPS if no_load_speed is None else no_load_speed, dtype=float)
        self.corner_fraction = corner_fraction
        self.tau_max = tau_max
        self.no_load_speed = w0
        self._slope = tau_max / ((1.0 - corner_fraction) * w0)
        self._sw0 = self._slope * w0
        self._neg_sw0 = -self._sw0
        # corner_fraction 0: the envelope falls from zero speed, so there is no fast path
        self._inv_corner = 1.0 / (corner_fraction * w0) if corner_fraction > 0 else None
        n = tau_max.size
        self._t, self._upper, self._lower, self._before = (np.zeros(n) for _ in range(4))
        self._cut = np.zeros(n, dtype=bool)

    def limit(self, tau: np.ndarray, dq: np.ndarray) -> bool:
        """Clip ``tau`` (in place) to the envelope at joint speeds ``dq``; True if any value was cut."""
        t = self._t
        if self._inv_corner is not None:
            # every |dq| <= its corner speed: the full limit holds everywhere. The exact test (max),
            # not a sum of squares: walking at 0.6 m/s that sum passes 1 on 24 % of the ticks, the
            # largest ratio on 2 %, and each miss costs the ten calls below
            np.multiply(dq, self._inv_corner, out=t)
            np.abs(t, out=t)
            if t.max() <= 1.0:
                return False
        upper, lower = self._upper, self._lower
        np.multiply(dq, self._slope, out=t)
        np.subtract(self._sw0, t, out=upper)
        np.subtract(self._neg_sw0, t, out=lower)
        np.maximum(upper, 0.0, out=upper)  # past the no-load speed: no motoring torque at all
        np.minimum(lower, 0.0, out=lower)
        np.copyto(self._before, tau)
        np.minimum(tau, upper, out=tau)
        np.maximum(tau, lower, out=tau)
        np.not_equal(tau, self._before, out=self._cut)
        return np.count_nonzero(self._cut) > 0

    def available(self, dq: np.ndarray, direction: np.ndarray) -> np.ndarray:
        """Largest torque magnitude deliverable at ``dq`` in the sign of ``direction`` (tests, plots)."""
        along = np.sign(direction) * np.asarray(dq, dtype=float)  # > 0: motoring
        falling = (self.no_load_speed - along) / ((1.0 - self.corner_fraction) * self.no_load_speed)
        return self.tau_max * np.clip(falling, 0.0, 1.0)


class CommandDelay:
    """Applied torque = the torque in force ``ticks`` control ticks earlier (zeros before that).

    A ring of ``ticks + 1`` rows: each tick writes the new vector into the write row and reads
    back the row after it, the one written ``ticks`` ticks ago; the two never coincide, so the
    exchange is two copies in place.
    """

    def __init__(self, ticks: int, n: int = rm.NUM_JOINTS) -> None:
        if ticks < 1:
            raise ValueError(f"CommandDelay needs >= 1 tick, got {ticks}")
        self.ticks = ticks
        self._buf = np.zeros((ticks + 1, n))
        self._rows = list(self._buf)  # row views made once: indexing a list is cheaper than the array
        self._w = 0

    @staticmethod
    def ticks_for(latency_ms: float, control_dt_s: float) -> int:
        """Whole control ticks in ``latency_ms``; ValueError if it is not a whole number of them."""
        ticks = round(latency_ms * 1e-3 / control_dt_s)
        if abs(ticks * control_dt_s - latency_ms * 1e-3) > 1e-9:
            raise ValueError(
                f"hardware.latency_ms: {latency_ms} ms is not a whole number of {control_dt_s * 1e3:g} ms control ticks"
            )
        return ticks

    def reset(self) -> None:
        self._buf[:] = 0.0
        self._w = 0

    def apply(self, tau: np.ndarray) -> None:
        """Push ``tau`` and replace it (in place) with the vector pushed ``ticks`` calls ago."""
        w = self._w
        r = w + 1 if w < self.ticks else 0
        np.copyto(self._rows[w], tau)
        np.copyto(tau, self._rows[r])
        self._w = r


#: Rows of normals drawn per refill: one refill (~0.2 ms) every this many ticks, < 1 % of them.
NOISE_BLOCK_TICKS = 256


class SensorNoise:
    """Seeded gaussian noise on joint q/dq, IMU gyro/accelerometer and the IMU orientation.

    ``apply`` writes noisy copies into this object's buffers (``q``, ``dq``, ``quat``, ``gyro``,
    ``acc``) and never touches its inputs, so ground truth stays exact. Normals are drawn
    ``NOISE_BLOCK_TICKS`` rows at a time, already scaled, and the orientation rows already turned
    into 4 x 4 quaternion right-multiplication matrices, so a tick is four adds and one dot.
    ``reset`` re-seeds: the same seed gives the same noise sequence. ``refill_if_due`` lets a
    caller do the refill off its critical path (the sim: after the state is published); ``apply``
    refills itself when nobody did.
    """

    def __init__(self, config: NoiseConfig, n_joints: int = rm.NUM_JOINTS, block: int = NOISE_BLOCK_TICKS) -> None:
        check_ranges(config, "noise.")
        self.config = config
        self.n = n_joints
        self.block = block
        c = config
        self._scale = np.concatenate(
            (
                np.full(n_joints, c.joint_position_rad),
                np.full(n_joints, c.joint_velocity_radps),
                np.full(3, c.gyro_radps),
                np.full(3, c.accel_mps2),
                np.full(3, c.orientation_rad),
            )
        )
        self._normals = np.zeros((block, self._scale.size))
        n = n_joints
        self._q_rows = list(self._normals[:, 0:n])
        self._dq_rows = list(self._normals[:, n : 2 * n])
        self._gyro_rows = list(self._normals[:, 2 * n : 2 * n + 3])
        self._acc_rows = list(self._normals[:, 2 * n + 3 : 2 * n + 6])
        self._rotvec = self._normals[:, 2 * n + 6 : 2 * n + 9]
        self._rot = np.zeros((block, 4, 4))
        self._rot_rows = list(self._rot)
        self.q = np.zeros(n)
        self.dq = np.zeros(n)
        self.quat = np.array([1.0, 0.0, 0.0, 0.0])
        self.gyro = np.zeros(3)
        self.acc = np.zeros(3)
        self.reset()

    def reset(self) -> None:
        self._rng = np.random.default_rng(self.config.seed)
        self._refill()

    def _refill(self) -> None:
        self._rng.standard_normal(out=self._normals)
        self._normals *= self._scale
        # Small rotation exp(v/2) per row: w = cos(|v|/2), xyz = sin(|v|/2) v/|v| (sinc: no 0/0).
        v = self._rotvec
        angle = np.sqrt(np.einsum("ij,ij->i", v, v))
        w = np.cos(0.5 * angle)
        s = 0.5 * np.sinc(angle / (2.0 * np.pi))  # sin(a/2)/a
        x, y, z = s * v[:, 0], s * v[:, 1], s * v[:, 2]
        # q_meas = q_true (x) p as a matrix on q_true = (w, x, y, z): the body-frame perturbation.
        r = self._rot
        r[:, 0, 0], r[:, 0, 1], r[:, 0, 2], r[:, 0, 3] = w, -x, -y, -z
        r[:, 1, 0], r[:, 1, 1], r[:, 1, 2], r[:, 1, 3] = x, w, z, -y
        r[:, 2, 0], r[:, 2, 1], r[:, 2, 2], r[:, 2, 3] = y, -z, w, x
        r[:, 3, 0], r[:, 3, 1], r[:, 3, 2], r[:, 3, 3] = z, y, -x, w
        self._k = 0

    def refill_if_due(self) -> None:
        """Draw the next block now if this one is used up (same numbers as a refill in ``apply``)."""
        if self._k == self.block:
            self._refill()

    def apply(self, q: np.ndarray, dq: np.ndarray, quat: np.ndarray, gyro: np.ndarray, acc: np.ndarray) -> None:
        """One tick's measurements: the true values plus this tick's noise, into ``self.q`` etc."""
        k = self._k
        if k == self.block:
            self._refill()
            k = 0
        np.add(q, self._q_rows[k], out=self.q)
        np.add(dq, self._dq_rows[k], out=self.dq)
        np.add(gyro, self._gyro_rows[k], out=self.gyro)
        np.add(acc, self._acc_rows[k], out=self.acc)
        np.dot(self._rot_rows[k], quat, out=self.quat)  # dot: ~half the call overhead of matmul here
        self._k = k + 1


class HardwareModel:
    """The per-tick part of a HardwareConfig for one robot: delay, torque-speed limit, noise.

    A part switched off is ``None`` and costs nothing. ``torque`` turns the torque in force into
    the torque the motors deliver; ``noise.apply`` makes the measurements (into ``noise.q`` etc.).
    """

    def __init__(self, config: HardwareConfig, control_dt_s: float, n_joints: int = rm.NUM_JOINTS) -> None:
        config.validate()
        self.config = config
        ticks = CommandDelay.ticks_for(config.latency_ms, control_dt_s) if config.latency_ms > 0 else 0
        self.delay: CommandDelay | None = CommandDelay(ticks, n_joints) if ticks else None
        self.actuator: ActuatorModel | None = (
            ActuatorModel(config.torque_speed.corner_fraction) if config.torque_speed.enabled else None
        )
        self.noise: SensorNoise | None = SensorNoise(config.noise, n_joints) if config.noise.enabled else None

    def reset(self) -> None:
        if self.delay is not None:
            self.delay.reset()
        if self.noise is not None:
            self.noise.reset()

    def torque(self, tau: np.ndarray, dq: np.ndarray) -> bool:
        """Delay then envelope ``tau`` in place (``dq``: joint speeds now); True if the envelope cut it."""
        if self.delay is not None:
            self.delay.apply(tau)
        if self.actuator is not None:
            return self.actuator.limit(tau, dq)
        return False

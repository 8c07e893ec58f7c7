"""Sim service configuration (``services/sim/config.toml``), loaded strictly by shared.config.

Geometry shared with the planning layers (robot and default pedestrian radius) is not here: it
comes from ``shared/limits.toml`` so a "collision" in the sim means what the MPC barrier avoids.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

from robot_model.hardware import CommandDelay, HardwareConfig
from shared.config import ANY, NON_NEGATIVE, POSITIVE, Range, load_dataclass
from shared.lockstep import PARTICIPANTS
from shared.lowlevel import LinkConfig

CONFIG_PATH = Path(__file__).with_name("config.toml")
MODES = ("realtime", "lockstep")


@dataclasses.dataclass(frozen=True)
class PhysicsConfig:
    RANGES = {"control_rate_hz": POSITIVE, "substeps": Range(ge=1)}
    control_rate_hz: float = 1000.0  # state out / command in (one "tick")
    substeps: int = 1  # mj_step calls per tick: 1 kHz physics with digit.xml's 1 ms timestep


@dataclasses.dataclass(frozen=True)
class CommandConfig:
    RANGES = {"timeout_s": POSITIVE, "damping_nms_per_rad": NON_NEGATIVE}
    # No fresh command for this long (counted in sim ticks, so it means the same in both modes)
    # -> joint damping, like a real robot's fallback mode.
    timeout_s: float = 0.02
    damping_nms_per_rad: float = 20.0  # tau = -kd * dq in damping
    # Real time: physics stays frozen (state republished, robot "on its gantry") until the first
    # command, so the stack may start in any order. False: damping from tick 0.
    hold_until_first_command: bool = True


@dataclasses.dataclass(frozen=True)
class LockstepConfig:
    """Deterministic lockstep (shared/lockstep.py): the sim is the clock of every participant."""

    RANGES = {"max_wait_s": NON_NEGATIVE, "stop_after_goal_s": ANY}
    #: the services that shape the episode: the sim starts tick 0 when every one has joined, and
    #: publishes a tick only when each answer due by then is in. The WBC (every tick) is required.
    participants: tuple[str, ...] = PARTICIPANTS
    #: a participant that has not joined, or not answered, for this long (wall clock) is an error
    #: that stops the sim with its name; it never changes what a run computes. 0 = wait forever.
    max_wait_s: float = 60.0
    #: stop this many simulation seconds after the goal is reached (< 0: keep running), so an
    #: episode ends at the same tick every time
    stop_after_goal_s: float = -1.0
    #: stop at the tick the robot falls
    stop_on_fall: bool = False

    def validate(self) -> None:
        if "wbc" not in self.participants:
            raise ValueError("lockstep.participants: must include wbc (the controller answering every state)")
        if len(set(self.participants)) != len(self.participants):
            raise ValueError(f"lockstep.participants: a name twice in {list(self.participants)}")


@dataclasses.dataclass(frozen=True)
class CrowdConfig:
    RANGES = {
        "dataset_start_s": NON_NEGATIVE,
        "dataset_offset_m": ANY,  # a world-frame shift: any sign
        "dataset_exclude_ids": ANY,  # the dataset's own ids: checked against the file (ReplayCrowd)
        "update_rate_hz": POSITIVE,
        "publish_rate_hz": POSITIVE,
        "seed_offset": Range(ge=0),  # added to the scenario's seed: numpy's default_rng needs >= 0
    }
    # Scenario name in services/sim/scenarios/ or a path to a scenario TOML ("" = empty world,
    # robot at the origin). It gives the robot start/goal and, without a dataset, the pedestrians.
    scenario: str = "head_on"
    # ETH/UCY text file (frame ped x y): replay its pedestrians instead of the scenario's.
    dataset: str = ""
    dataset_start_s: float = 0.0  # dataset time (from its first frame) at sim time 0
    dataset_offset_m: tuple[float, float] = (0.0, 0.0)  # added to dataset x, y
    # Pedestrian ids of the dataset left out of the replay (e.g. the one the robot replaces in an
    # ETH/UCY substitution episode). An id the file does not have is an error.
    dataset_exclude_ids: tuple[int, ...] = ()
    update_rate_hz: float = 50.0  # crowd model / mocap update rate
    publish_rate_hz: float = 10.0  # CrowdState and SceneUpdate
    # True: pedestrian cylinders collide with the robot (kinematic, so they push it). Default off:
    # a collision is an event (centre distance < sum of radii), not a physical shove.
    pedestrians_collide: bool = False
    # Added to the scenario's seed (start-position and preferred-speed jitter of its pedestrians,
    # SocialForceParams): the evaluation's episode seed, so episodes of one scenario differ.
    # 0 = the scenario exactly as shipped.
    seed_offset: int = 0

    def validate(self) -> None:
        if self.dataset_exclude_ids and not self.dataset:
            raise ValueError("crowd.dataset_exclude_ids needs crowd.dataset (there is no replay to exclude from)")


@dataclasses.dataclass(frozen=True)
class RobotConfig:
    """Robot start pose and goal instead of the scenario's; a key left out keeps the scenario's value.

    E.g. an ETH/UCY substitution episode: ``--set crowd.scenario= --set robot.start_m=[x,y]
    --set robot.start_yaw_rad=a --set robot.goal_m=[x,y]``.
    """

    RANGES = {
        "start_m": ANY,  # world-frame positions: any sign
        "start_yaw_rad": ANY,  # a heading: any angle (it wraps)
        "goal_m": ANY,
        "goal_tolerance_m": POSITIVE,
    }

    start_m: tuple[float, float] | None = None
    start_yaw_rad: float | None = None
    goal_m: tuple[float, float] | None = None
    goal_tolerance_m: float | None = None


@dataclasses.dataclass(frozen=True)
class PushConfig:
    """A disturbance: constant world-frame force on the pelvis over [start_s, start_s + duration_s)."""

    RANGES = {"start_s": NON_NEGATIVE, "duration_s": POSITIVE, "force_n": ANY}  # a force: any direction

    start_s: float
    duration_s: float
    force_n: tuple[float, float, float]


@dataclasses.dataclass(frozen=True)
class RenderConfig:
    RANGES = {"fps": POSITIVE, "max_seconds": POSITIVE}
    # Capture joint/crowd poses at this rate (cheap copies in the loop) and, on shutdown, write
    # them to frames_path (.npz); video_path: also render them (headless, subprocess) to MP4/GIF.
    frames_path: str = ""
    video_path: str = ""
    fps: float = 30.0
    max_seconds: float = 120.0


@dataclasses.dataclass(frozen=True)
class SimConfig:
    RANGES = {"pose_rate_hz": POSITIVE, "fall_check_rate_hz": POSITIVE, "max_sim_time_s": NON_NEGATIVE}  # 0: no limit
    mode: str = "realtime"  # "realtime" (wall-clock paced) or "lockstep" (advance on each command)
    pose_rate_hz: float = 25.0  # BasePose (planner at 2.5 Hz, goal checks, viz; each message costs its subscribers CPU)
    fall_check_rate_hz: float = 100.0
    max_sim_time_s: float = 0.0  # stop after this much sim time (0 = run until stopped)
    physics: PhysicsConfig = dataclasses.field(default_factory=PhysicsConfig)
    command: CommandConfig = dataclasses.field(default_factory=CommandConfig)
    lockstep: LockstepConfig = dataclasses.field(default_factory=LockstepConfig)
    crowd: CrowdConfig = dataclasses.field(default_factory=CrowdConfig)
    robot: RobotConfig = dataclasses.field(default_factory=RobotConfig)
    pushes: tuple[PushConfig, ...] = ()
    render: RenderConfig = dataclasses.field(default_factory=RenderConfig)
    #: state/robot out and cmd/joint in over the low-level link (shared/lowlevel.py) instead of Zenoh
    link: LinkConfig = dataclasses.field(default_factory=LinkConfig)
    #: friction, torque-speed limit, command latency, sensor noise (robot_model/hardware.py; all on)
    hardware: HardwareConfig = dataclasses.field(default_factory=HardwareConfig)

    def validate(self) -> None:
        if self.mode not in MODES:
            raise ValueError(f"mode: must be one of {', '.join(MODES)}, got {self.mode!r}")
        if self.hardware.latency_ms > 0:  # whole control ticks only (raises naming hardware.latency_ms)
            CommandDelay.ticks_for(self.hardware.latency_ms, 1.0 / self.physics.control_rate_hz)


def load_sim_config(path: str | Path = CONFIG_PATH, overrides: dict | None = None) -> SimConfig:
    """Load the sim config strictly (unknown / missing / mistyped keys raise ConfigError)."""
    return load_dataclass(path, SimConfig, overrides)

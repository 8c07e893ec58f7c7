"""Sim service configuration (``services/sim/config.toml``), loaded strictly by shared.config.

Geometry shared with the planning layers (robot and default pedestrian radius) is not here: it
comes from ``shared/limits.toml`` so a "collision" in the sim means what the MPC barrier avoids.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

from shared.config import load_dataclass
from shared.lowlevel import LinkConfig

CONFIG_PATH = Path(__file__).with_name("config.toml")
MODES = ("realtime", "lockstep")


@dataclasses.dataclass(frozen=True)
class PhysicsConfig:
    control_rate_hz: float = 1000.0  # state out / command in (one "tick")
    substeps: int = 1  # mj_step calls per tick: 1 kHz physics with digit.xml's 1 ms timestep

    def validate(self) -> None:
        if self.control_rate_hz <= 0.0 or self.substeps < 1:
            raise ValueError("physics.control_rate_hz must be > 0 and physics.substeps >= 1")


@dataclasses.dataclass(frozen=True)
class CommandConfig:
    # No fresh command for this long (counted in sim ticks, so it means the same in both modes)
    # -> joint damping, like a real robot's fallback mode.
    timeout_s: float = 0.02
    damping_nms_per_rad: float = 20.0  # tau = -kd * dq in damping
    # Real time: physics stays frozen (state republished, robot "on its gantry") until the first
    # command, so the stack may start in any order. False: damping from tick 0.
    hold_until_first_command: bool = True

    def validate(self) -> None:
        if self.timeout_s <= 0.0 or self.damping_nms_per_rad < 0.0:
            raise ValueError("command.timeout_s must be > 0 and command.damping_nms_per_rad >= 0")


@dataclasses.dataclass(frozen=True)
class LockstepConfig:
    # Before the first command: republish the current state this often (wall clock), so a
    # controller started after the sim still gets its first state.
    resend_s: float = 0.1
    # After the first command: no answer for this long (wall clock) -> the sim free-runs at the
    # control rate holding the last command (counted misses, then damping after the timeout),
    # and drops back to lockstep on the next answer. 0 = wait forever (strict determinism).
    max_wait_s: float = 0.5

    def validate(self) -> None:
        if self.resend_s <= 0.0 or self.max_wait_s < 0.0:
            raise ValueError("lockstep.resend_s must be > 0 and lockstep.max_wait_s >= 0")


@dataclasses.dataclass(frozen=True)
class CrowdConfig:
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
        if self.update_rate_hz <= 0.0 or self.publish_rate_hz <= 0.0:
            raise ValueError("crowd.update_rate_hz and crowd.publish_rate_hz must be > 0")
        if self.dataset_exclude_ids and not self.dataset:
            raise ValueError("crowd.dataset_exclude_ids needs crowd.dataset (there is no replay to exclude from)")
        if self.dataset_start_s < 0.0:
            raise ValueError(f"crowd.dataset_start_s must be >= 0, got {self.dataset_start_s}")


@dataclasses.dataclass(frozen=True)
class RobotConfig:
    """Robot start pose and goal instead of the scenario's; a key left out keeps the scenario's value.

    E.g. an ETH/UCY substitution episode: ``--set crowd.scenario= --set robot.start_m=[x,y]
    --set robot.start_yaw_rad=a --set robot.goal_m=[x,y]``.
    """

    start_m: tuple[float, float] | None = None
    start_yaw_rad: float | None = None
    goal_m: tuple[float, float] | None = None
    goal_tolerance_m: float | None = None

    def validate(self) -> None:
        if self.goal_tolerance_m is not None and self.goal_tolerance_m <= 0.0:
            raise ValueError(f"robot.goal_tolerance_m must be > 0, got {self.goal_tolerance_m}")


@dataclasses.dataclass(frozen=True)
class PushConfig:
    """A disturbance: constant world-frame force on the pelvis over [start_s, start_s + duration_s)."""

    start_s: float
    duration_s: float
    force_n: tuple[float, float, float]

    def validate(self) -> None:
        if self.start_s < 0.0 or self.duration_s <= 0.0:
            raise ValueError("push.start_s must be >= 0 and push.duration_s > 0")


@dataclasses.dataclass(frozen=True)
class RenderConfig:
    # Capture joint/crowd poses at this rate (cheap copies in the loop) and, on shutdown, write
    # them to frames_path (.npz); video_path: also render them (headless, subprocess) to MP4/GIF.
    frames_path: str = ""
    video_path: str = ""
    fps: float = 30.0
    max_seconds: float = 120.0

    def validate(self) -> None:
        if self.fps <= 0.0 or self.max_seconds <= 0.0:
            raise ValueError("render.fps and render.max_seconds must be > 0")


@dataclasses.dataclass(frozen=True)
class SimConfig:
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

    def validate(self) -> None:
        if self.mode not in MODES:
            raise ValueError(f"mode must be one of {', '.join(MODES)}, got {self.mode!r}")
        if self.pose_rate_hz <= 0.0 or self.fall_check_rate_hz <= 0.0 or self.max_sim_time_s < 0.0:
            raise ValueError("pose_rate_hz/fall_check_rate_hz must be > 0 and max_sim_time_s >= 0")
        for p in self.pushes:
            p.validate()


def load_sim_config(path: str | Path = CONFIG_PATH, overrides: dict | None = None) -> SimConfig:
    """Load the sim config strictly (unknown / missing / mistyped keys raise ConfigError)."""
    return load_dataclass(path, SimConfig, overrides)

"""Walking scenarios run in lockstep MuJoCo (used by tests/wbc and walk_report.py).

A scenario is: a per-step command schedule (what the step planner would send, one command per
0.4 s step), optional pelvis pushes (test disturbances through ``xfrc_applied`` only), and a
duration. ``run_scenario`` drives WalkingController + LockstepSim, checks the project-wide fall
condition every tick (robot_model.contacts) and returns logs and summary figures.
"""

from __future__ import annotations

import copy
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from robot_model.hardware import HardwareConfig
from robot_model.terrain import Terrain
from services.wbc.config import GaitConfig, WalkingConfig
from services.wbc.controller import StepRecord, WalkingController
from services.wbc.estimator import EstimateError
from services.wbc.lockstep import LockstepSim, walking_tick

#: step index (0-based, counted from the first command) -> (v_sagittal_mps, heading_change_rad), or
#: None for "send nothing this step"
CommandSchedule = Callable[[int], tuple[float, float] | None]


@dataclass(frozen=True)
class Push:
    t_s: float
    force_world_n: tuple[float, float, float]
    duration_s: float = 0.1


@dataclass
class Scenario:
    name: str
    duration_s: float
    schedule: CommandSchedule
    start_walking_s: float = 0.5  # stand this long before the first command
    pushes: tuple[Push, ...] = ()
    description: str = ""
    terrain: Terrain | None = None  # None: the flat floor of digit.xml


@dataclass
class ScenarioResult:
    name: str
    fallen: bool
    fall_reason: str
    fall_time_s: float
    t: np.ndarray  # log at ``log_rate_hz``
    com: np.ndarray  # (n, 3)
    com_vel: np.ndarray  # (n, 3)
    pelvis_yaw: np.ndarray
    heading_des: np.ndarray
    saturation: np.ndarray  # fraction of saturated joints at that tick
    mode: np.ndarray
    stance_slip_mps: np.ndarray  # horizontal speed of the stance sole(s) (foot slip), m/s
    steps: list[StepRecord] = field(default_factory=list)
    compute_s: np.ndarray = field(default_factory=lambda: np.zeros(0))  # controller time per tick
    step_width_m: float = 0.0
    commanded: list[tuple[float, float, float]] = field(default_factory=list)  # (t, v, dtheta)
    pushes: tuple[Push, ...] = ()  # the scenario's, so a verdict can judge the time after the last one
    #: the base state estimate against the sim's truth, every tick (None: the controller read ground truth)
    estimate_error: EstimateError | None = None

    def speed_over(self, t0: float, t1: float) -> float:
        """Average CoM speed (m/s) along the mean heading between two times."""
        i0, i1 = np.searchsorted(self.t, [t0, t1])
        i1 = min(i1, len(self.t) - 1)
        d = self.com[i1, :2] - self.com[i0, :2]
        yaw = float(np.mean(self.pelvis_yaw[i0 : i1 + 1]))
        return float((math.cos(yaw) * d[0] + math.sin(yaw) * d[1]) / (self.t[i1] - self.t[i0]))


def _wrap(a: np.ndarray) -> np.ndarray:
    return (a + np.pi) % (2 * np.pi) - np.pi


def run_scenario(
    scenario: Scenario,
    config: WalkingConfig | None = None,
    log_rate_hz: float = 100.0,
    stop_on_fall: bool = True,
    hardware: HardwareConfig | None = None,
) -> ScenarioResult:
    """Run ``scenario`` in lockstep; ``hardware``: the sim's hardware model (None: the ideal sim,
    ``HardwareConfig()``: the live sim's defaults, robot_model/hardware.py)."""
    config = config or WalkingConfig()
    sim = LockstepSim(terrain=scenario.terrain, hardware=hardware)
    sim.substeps = max(1, round(config.control_dt_s / float(sim.model.opt.timestep)))
    ctrl = WalkingController(config)
    ctrl.configure()
    n_ticks = int(round(scenario.duration_s / sim.control_dt))
    decim = max(1, int(round(1.0 / (log_rate_hz * sim.control_dt))))
    n_log = n_ticks // decim + 1
    t_log = np.zeros(n_log)
    com = np.zeros((n_log, 3))
    com_vel = np.zeros((n_log, 3))
    yaw = np.zeros(n_log)
    heading = np.zeros(n_log)
    sat = np.zeros(n_log)
    mode = np.zeros(n_log)
    slip = np.zeros(n_log)
    compute = np.zeros(n_ticks)
    steps: list[StepRecord] = []
    commanded: list[tuple[float, float, float]] = []
    est_err = EstimateError() if config.estimator.enabled else None
    fallen, reason, t_fall = False, "", math.nan
    step_sent = -1  # last step index a command was sent for
    cmd_index = 0
    last_step_seen = ctrl.last_step.index
    walking_started = False
    k_log = 0
    push_end = -1.0
    for k in range(n_ticks):
        t = sim.time
        # ---- commands: one per step, sent when a new step starts (as the step MPC would) ----
        if t >= scenario.start_walking_s:
            count = ctrl.status.step_count
            if not walking_started or count != step_sent:
                cmd = scenario.schedule(cmd_index)
                if cmd is not None:
                    ctrl.set_step_command(cmd[0], cmd[1])
                    commanded.append((t, cmd[0], cmd[1]))
                walking_started = True
                step_sent = count
                cmd_index += 1
        # ---- disturbances ----
        for p in scenario.pushes:
            if p.t_s <= t < p.t_s + p.duration_s:
                sim.push(np.asarray(p.force_world_n))
                push_end = p.t_s + p.duration_s
        if 0.0 <= push_end <= t:
            sim.push(np.zeros(3))
            push_end = -1.0
        t0 = time.perf_counter()
        tau = walking_tick(ctrl, sim)
        compute[k] = time.perf_counter() - t0
        if est_err is not None:  # the estimate of this tick's state, before the physics moves on
            e, s = ctrl.estimator, sim.state
            est_err.add(e.base_linvel_world, s.base_linvel_world, e.base_quat_wxyz, s.base_quat_wxyz)
        sim.step(tau)
        if ctrl.last_step.index != last_step_seen:
            last_step_seen = ctrl.last_step.index
            steps.append(copy.copy(ctrl.last_step))
        if k % decim == 0 and k_log < n_log:
            # the sim's truth, not the controller's estimate: these logs judge the walk
            t_log[k_log] = t
            com[k_log] = sim.com()
            com_vel[k_log] = sim.com_velocity()
            yaw[k_log] = sim.pelvis_yaw()
            heading[k_log] = ctrl.heading_des
            sat[k_log] = ctrl.status.saturated_joints / len(tau)
            mode[k_log] = ctrl.status.mode
            st = ctrl.status.stance_foot
            feet = (st,) if st >= 0 else (0, 1)
            slip[k_log] = max(sim.sole_speed_xy(f) for f in feet)
            k_log += 1
        status = sim.fall_status()
        if status.fallen and not fallen:
            fallen, reason, t_fall = True, status.reason, sim.time
            if stop_on_fall:
                break
    n = k_log
    return ScenarioResult(
        name=scenario.name,
        fallen=fallen,
        fall_reason=reason,
        fall_time_s=t_fall,
        t=t_log[:n],
        com=com[:n],
        com_vel=com_vel[:n],
        pelvis_yaw=np.unwrap(yaw[:n]),
        heading_des=heading[:n],
        saturation=sat[:n],
        mode=mode[:n],
        stance_slip_mps=slip[:n],
        steps=steps,
        compute_s=compute[: k + 1],
        step_width_m=config.gait.step_width_m,
        commanded=commanded,
        pushes=scenario.pushes,
        estimate_error=est_err,
    )


# ---------------------------------------------------------------------------- standard scenarios


def constant(v_mps: float, dtheta_rad: float = 0.0, n_steps: int | None = None) -> CommandSchedule:
    def schedule(i: int) -> tuple[float, float] | None:
        if n_steps is not None and i >= n_steps:
            return None
        return (v_mps, dtheta_rad)

    return schedule


def stand(duration_s: float = 10.0) -> Scenario:
    return Scenario("stand", duration_s, lambda i: None, description="no command: double-support stand")


def walk_in_place(duration_s: float = 30.0) -> Scenario:
    return Scenario("walk_in_place", duration_s, constant(0.0), description="v = 0 every step")


def straight(v_mps: float, n_steps: int = 20) -> Scenario:
    # first (half) step + n_steps full steps, then a short margin
    return Scenario(
        f"straight_{v_mps:.1f}", 0.5 + 0.2 + 0.4 * n_steps + 0.3, constant(v_mps), description=f"{v_mps} m/s"
    )


def turn(total_rad: float = math.pi / 2, per_step_rad: float = math.radians(15.0), v_mps: float = 0.3) -> Scenario:
    n_turn = int(math.ceil(abs(total_rad) / per_step_rad - 1e-9))

    def schedule(i: int) -> tuple[float, float]:
        if 2 <= i < 2 + n_turn:
            done = (i - 2) * per_step_rad
            return (v_mps, math.copysign(min(per_step_rad, abs(total_rad) - done), total_rad))
        return (v_mps, 0.0)

    return Scenario("turn_90", 0.5 + 0.4 * (n_turn + 12), schedule, description=f"{math.degrees(total_rad):.0f} deg")


def speed_ramp(v_max_mps: float = 1.0, dv_per_step: float = 0.05, hold_steps: int = 8) -> Scenario:
    n_ramp = int(round(v_max_mps / dv_per_step))

    def schedule(i: int) -> tuple[float, float]:
        return (min(v_max_mps, dv_per_step * i), 0.0)

    return Scenario("speed_ramp", 0.5 + 0.4 * (n_ramp + hold_steps + 1), schedule, description=f"0 -> {v_max_mps} m/s")


def pushes(direction: str, force_n: float = 150.0, n_pushes: int = 4, seed: int = 0, v_mps: float = 0.0) -> Scenario:
    """Pushes of ``force_n`` for 0.1 s at random gait phases, one every ~2 s, then >= 10 s without a fall."""
    rng = np.random.default_rng(seed)
    out = []
    t = 2.0
    for i in range(n_pushes):
        t += 2.0 + 0.4 * rng.random()  # random phase within a step
        sign = 1.0 if i % 2 == 0 else -1.0
        f = (sign * force_n, 0.0, 0.0) if direction == "sagittal" else (0.0, sign * force_n, 0.0)
        out.append(Push(round(t, 3), f))
    duration = max(10.0, out[-1].t_s + 3.0)
    return Scenario(f"push_{direction}", duration, constant(v_mps), pushes=tuple(out), description=f"{force_n} N")


#: world-frame unit vectors of the push directions while walking along +x
PUSH_DIRECTIONS: dict[str, tuple[float, float, float]] = {
    "forward": (1.0, 0.0, 0.0),
    "backward": (-1.0, 0.0, 0.0),
    "left": (0.0, 1.0, 0.0),
    "right": (0.0, -1.0, 0.0),
}
SAGITTAL: tuple[str, str] = ("forward", "backward")
LATERAL: tuple[str, str] = ("left", "right")


def ramp_to(v_mps: float, dv_per_step: float = 0.1) -> CommandSchedule:
    """Accelerate by ``dv_per_step`` per step up to ``v_mps``, then hold it (no jump to a fast speed)."""

    def schedule(i: int) -> tuple[float, float]:
        return (min(v_mps, dv_per_step * (i + 1)), 0.0)

    return schedule


def walking_push(
    v_mps: float,
    direction: str,
    force_n: float = 200.0,
    seed: int = 0,
    duration_s: float = 0.1,
    settle_steps: int = 6,
    after_s: float = 4.0,
) -> Scenario:
    """One push on the pelvis while walking straight at ``v_mps``; the walk goes on at that speed.

    The robot ramps to the speed (0.1 m/s per step), walks ``settle_steps`` more steps, and is
    pushed at a seeded random phase of the next step (uniform over one nominal step time). The run
    ends ``after_s`` after the push ends, so the final-second verdict (metrics.stability_verdict)
    looks at >= 3 s of recovery.
    """
    unit = PUSH_DIRECTIONS[direction]
    rng = np.random.default_rng(seed)
    step_s = GaitConfig().step_time_s
    n_ramp = int(math.ceil(v_mps / 0.1 - 1e-9))
    t_push = 0.5 + 0.5 * step_s + step_s * (n_ramp + settle_steps) + step_s * float(rng.random())
    push = Push(round(t_push, 3), tuple(force_n * u for u in unit), duration_s)
    return Scenario(
        f"walkpush_{direction}_{force_n:g}N_v{v_mps:.1f}_seed{seed}",
        push.t_s + duration_s + after_s,
        ramp_to(v_mps),
        pushes=(push,),
        description=f"{force_n:g} N {direction} at {v_mps} m/s",
    )


def walking_push_sweep(
    forces_n: tuple[float, ...] = (150.0, 200.0, 250.0, 300.0),
    speeds_mps: tuple[float, ...] = (0.3, 0.8),
    seeds: int = 5,
    directions: tuple[str, ...] = tuple(PUSH_DIRECTIONS),
) -> list[Scenario]:
    """Every ``walking_push`` of a force sweep: force x speed x direction x seed 0..seeds-1, in that order."""
    return [
        walking_push(v, d, f, seed) for f in forces_n for v in speeds_mps for d in directions for seed in range(seeds)
    ]


def terrain_walk(terrain: Terrain, v_mps: float = 0.5, n_steps: int = 30) -> Scenario:
    """Walk straight at ``v_mps`` onto ``terrain`` (its feature starts a little ahead of the robot)."""
    return Scenario(
        f"terrain_{terrain.name}",
        0.5 + 0.2 + 0.4 * n_steps + 0.3,
        constant(v_mps),
        description=f"{terrain.name} at {v_mps} m/s",
        terrain=terrain,
    )


def speed_envelope(v_max_mps: float, dv_per_step: float = 0.05, hold_steps: int = 20) -> Scenario:
    """Ramp from standing to ``v_max_mps`` by ``dv_per_step`` per step, hold it ``hold_steps``
    steps, ramp down to 0, then send nothing: the robot stops and stands (metrics.hold_figures)."""
    n_ramp = int(round(v_max_mps / dv_per_step))

    def schedule(i: int) -> tuple[float, float] | None:
        if i <= n_ramp:
            return (min(v_max_mps, dv_per_step * i), 0.0)
        if i <= n_ramp + hold_steps:
            return (v_max_mps, 0.0)
        down = i - n_ramp - hold_steps
        return (max(0.0, v_max_mps - dv_per_step * down), 0.0) if down <= n_ramp else None

    # commands for 2 ramps + hold, then the 2 s command timeout, the stop step and a stand
    duration = 0.5 + 0.2 + 0.4 * (2 * n_ramp + hold_steps + 1) + 4.0
    return Scenario(f"speed_envelope_{v_max_mps:.2f}", duration, schedule, description=f"0 -> {v_max_mps} -> 0 m/s")


def stop_after_commands(n_steps: int = 10, v_mps: float = 0.3) -> Scenario:
    return Scenario("stop", 0.5 + 0.4 * n_steps + 4.0, constant(v_mps, n_steps=n_steps), description="commands stop")


def config_with_width(width_m: float) -> WalkingConfig:
    return WalkingConfig(gait=GaitConfig(step_width_m=width_m))


__all__ = [
    "Push",
    "Scenario",
    "ScenarioResult",
    "run_scenario",
    "stand",
    "walk_in_place",
    "straight",
    "turn",
    "speed_ramp",
    "pushes",
    "stop_after_commands",
    "walking_push",
    "walking_push_sweep",
    "terrain_walk",
    "speed_envelope",
    "ramp_to",
    "PUSH_DIRECTIONS",
    "SAGITTAL",
    "LATERAL",
    "config_with_width",
    "_wrap",
]

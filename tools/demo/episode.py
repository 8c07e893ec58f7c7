"""One navigation episode of the whole stack: launch, watch, judge, stop.

Used by the demo (``./stack demo``) and by the batch evaluation. Each episode
gets its own Zenoh router port and namespace, so several run side by side
without seeing each other. The monitor only listens to the bus, as any
operator tool would; the verdict comes from messages, not from inside a
service.

Metric definitions (README "Evaluation metrics"):
- goal reached: robot base within the goal tolerance (planar distance);
- collision: robot-pedestrian centre distance below robot + pedestrian radius;
- fall: the sim's fall event (pelvis below 0.6 m or a non-foot contact);
- success: goal reached, no fall, no collision, within the time limit;
- contacts: collision events from the tracks, each robot- or person-caused
  (tools/evaluate/contacts.py: who closed the distance in the second before);
- success_no_fault: goal reached, no fall, no robot-caused contact (a replayed person walking
  into the robot is not the navigation's failure).
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from crowd_data.substitution import Substitution
from services.sim.scenario import RobotSpec, load_scenario  # TODO(move to shared/): scenario files are shared data
from shared import msgs, topics
from shared.digest import episode_digest
from shared.limits import load_limits
from shared.lockstep import PARTICIPANTS
from shared.mcap_io import McapReadError
from shared.transport import ENV_ROUTER, Bus
from shared.transport import free_loopback_port as free_port
from tools.evaluate.contacts import contact_fields, find_contacts, no_fault_success
from tools.launch.launcher import Launcher
from tools.launch.spec import LaunchSpec, load_launch

STACK_FILE = Path(__file__).with_name("stack.toml")
#: a lockstep episode's sim stops this long after the time limit (the limit counts from the first
#: pose, 20 ms in)
LOCKSTEP_END_MARGIN_S = 0.1
#: how often the episode samples each process's CPU time: a process that exits (the lockstep sim)
#: is counted up to its last sample
CPU_SAMPLE_S = 0.2
#: after a lockstep sim stops: how long the monitor may take to receive its last messages
LOCKSTEP_DRAIN_S = 5.0
REPO = Path(__file__).resolve().parents[2]
PLANNER_MODELS = REPO / "services" / "planner" / "models"


@dataclasses.dataclass(frozen=True)
class EpisodeSpec:
    scenario: str = "head_on"
    planner: str = "stl"  # "stl" | "nostl" | path to a TorchScript file
    planner_split: str = "zara1"
    mode: str = "realtime"  # "realtime" | "lockstep"
    time_limit_s: float = 60.0  # simulation seconds
    linger_s: float = 1.0  # keep running this long after the goal (sim seconds)
    dataset: str = ""  # ETH/UCY scene file: pedestrians replayed from it
    dataset_start_s: float = 0.0
    dataset_exclude_ids: tuple[int, ...] = ()  # left out of the replay (the person the robot replaces)
    # robot start pose / goal instead of the scenario's (None: the scenario's), e.g. an ETH/UCY substitution
    robot_start_m: tuple[float, float] | None = None
    robot_start_yaw_rad: float | None = None
    robot_goal_m: tuple[float, float] | None = None
    seed: int = 0
    record: bool = True
    namespace: str = ""
    wall_timeout_s: float = 300.0
    # Start sim and wbc after everything else, so sim time 0 finds the planner loaded
    # and the goal published. Otherwise the crowd moves for the seconds (wall-clock dependent,
    # so episodes differ between machines) the planner takes to load while the robot stands;
    # for an ETH/UCY substitution that puts the replayed people seconds ahead of the robot.
    start_sim_last: bool = True
    #: the WBC's whole-body law ("passivity" | "qp"); empty: the service's default
    controller: str = ""
    #: sim <-> WBC over the low-level link (UDP, shared/lowlevel.py) as in stack.toml; False = Zenoh
    link: bool = True
    #: config overrides per service, ``(service, "key=value")``, each appended to that service's
    #: args as ``--set key=value`` (after the episode's own, so they win), e.g. the MPC bound arms
    overrides: tuple[tuple[str, str], ...] = ()

    def substituting(self, sub: Substitution) -> EpisodeSpec:
        """This spec with Digit in ``sub``'s pedestrian's place (paper Sec. IV-C): their start
        pose and goal, the replay (``dataset``) from their start instant, without them."""
        return dataclasses.replace(
            self,
            dataset_start_s=sub.replay_start_s,
            dataset_exclude_ids=(sub.ped_id,),
            robot_start_m=sub.start_xy,
            robot_start_yaw_rad=sub.start_yaw_rad,
            robot_goal_m=sub.goal_xy,
        )

    def robot(self) -> RobotSpec:
        """The robot's start pose and goal: the scenario's, with this spec's overrides."""
        r = load_scenario(self.scenario).robot
        return dataclasses.replace(
            r,
            start_m=r.start_m if self.robot_start_m is None else tuple(self.robot_start_m),
            start_yaw_rad=r.start_yaw_rad if self.robot_start_yaw_rad is None else self.robot_start_yaw_rad,
            goal_m=r.goal_m if self.robot_goal_m is None else tuple(self.robot_goal_m),
        )

    def model_path(self) -> Path:
        if self.planner in ("stl", "nostl"):
            return PLANNER_MODELS / f"{self.planner_split}_{self.planner}.pt"
        return Path(self.planner)

    def to_dict(self) -> dict:
        """JSON-ready: what an evaluation row stores so the episode can be run again."""
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, d: dict) -> EpisodeSpec:
        """The spec ``to_dict`` wrote (lists back to tuples); ValueError on an unknown field."""
        fields = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(d) - fields)
        if unknown:
            raise ValueError(f"EpisodeSpec: unknown fields {unknown}")
        kw = dict(d)
        for key in ("dataset_exclude_ids", "robot_start_m", "robot_goal_m"):
            if kw.get(key) is not None:
                kw[key] = tuple(kw[key])
        kw["overrides"] = tuple(tuple(o) for o in kw.get("overrides", ()))
        return cls(**kw)


@dataclasses.dataclass
class EpisodeResult:
    scenario: str
    planner: str
    mode: str
    seed: int
    success: bool = False
    goal_reached: bool = False
    time_to_goal_s: float | None = None
    sim_time_s: float = 0.0
    wall_time_s: float = 0.0
    collisions: int = 0
    falls: int = 0
    min_distance_m: float = math.inf  # centre distance to the closest pedestrian
    time_in_personal_space_s: float = 0.0
    path_length_m: float = 0.0
    straight_line_m: float = 0.0
    path_length_ratio: float | None = None
    mean_abs_heading_change_rad: float = 0.0
    max_abs_heading_change_rad: float = 0.0
    mean_com_speed_mps: float = 0.0
    max_com_speed_mps: float = 0.0
    torque_saturation: float = 0.0
    infeasible_plans: int = 0
    mean_cmd_velocity_mps: float | None = None  # mean commanded touchdown velocity (StepCommand)
    #: contact events (tools/evaluate/contacts.py Contact.as_dict), and how many each side caused;
    #: ``collisions`` / ``success`` stay as they were, for comparability with earlier runs
    contacts: list = dataclasses.field(default_factory=list)
    contacts_robot_caused: int = 0
    contacts_person_caused: int = 0
    success_no_fault: bool = False
    loop: dict = dataclasses.field(default_factory=dict)  # service -> runtime/period stats (us)
    #: CPU share per process (vCPU = CPU seconds / wall seconds) from the first robot pose to the end;
    #: "launcher" is the process running the episode (launcher + monitor), "total" their sum
    cpu_vcpu: dict = dataclasses.field(default_factory=dict)
    #: why the robot did not get there, from the services' own counters (empty on success)
    degradation: list = dataclasses.field(default_factory=list)
    mcap: str = ""
    log_dir: str = ""
    #: services that did not exit on their stop signal and were SIGKILLed (a recorder among them
    #: leaves its last file without a summary); empty when the stack stopped cleanly
    killed_on_stop: list = dataclasses.field(default_factory=list)
    error: str = ""
    #: why the episode ended (END_REASONS): the robot's outcome, or what cut it short
    end_reason: str = ""
    #: sha256 of the recorded episode (shared/digest.py): equal digests = the same messages; in
    #: lockstep the same spec gives the same digest. Empty when nothing was recorded.
    digest: str = ""
    #: the EpisodeSpec it ran (``EpisodeSpec.to_dict``): ``python -m tools.evaluate --rerun`` runs it again
    spec: dict = dataclasses.field(default_factory=dict)


def build_launch(spec: EpisodeSpec, port: int, out_dir: Path, goal: tuple[float, float], tol: float) -> LaunchSpec:
    """The shipped stack.toml with this episode's options applied."""
    base = load_launch(STACK_FILE)
    names = {s.name for s in base.service}
    bad = sorted({svc for svc, _ in spec.overrides if svc not in names or svc == "router"})
    if bad or any("=" not in kv for _, kv in spec.overrides):
        raise ValueError(f"EpisodeSpec.overrides: expected (service, 'key=value') with a service of {STACK_FILE.name}")
    endpoint = f"tcp/127.0.0.1:{port}"
    services = []
    for s in base.service:
        args = list(s.args)
        if s.name == "router":
            s = dataclasses.replace(s, args=["--listen", endpoint], ready_port=port)
            services.append(s)
            continue
        if s.name == "recorder":
            if not spec.record:
                continue
            args = [*s.args, "--output-dir", str(out_dir)]  # stack.toml's (quiet, rotation) + the episode's folder
        elif s.name == "sim":
            args = ["--set", f"mode={spec.mode}", "--set", f"crowd.scenario={spec.scenario}"]
            # the episode seed perturbs the pedestrians' starts and speeds (scenario jitter)
            args += ["--set", f"crowd.seed_offset={spec.seed}"]
            if spec.dataset:
                args += [
                    "--set",
                    f"crowd.dataset={spec.dataset}",
                    "--set",
                    f"crowd.dataset_start_s={float(spec.dataset_start_s)!r}",
                ]
                if spec.dataset_exclude_ids:
                    ids = ", ".join(str(int(i)) for i in spec.dataset_exclude_ids)
                    args += ["--set", f"crowd.dataset_exclude_ids=[{ids}]"]
            if spec.robot_start_m is not None:
                args += ["--set", f"robot.start_m=[{float(spec.robot_start_m[0])!r}, {float(spec.robot_start_m[1])!r}]"]
            if spec.robot_start_yaw_rad is not None:
                args += ["--set", f"robot.start_yaw_rad={float(spec.robot_start_yaw_rad)!r}"]
            if spec.robot_goal_m is not None:
                args += ["--set", f"robot.goal_m=[{float(spec.robot_goal_m[0])!r}, {float(spec.robot_goal_m[1])!r}]"]
            if spec.mode == "lockstep":
                # the episode ends at a tick of its own, the same one every run: at a fall, after
                # the goal and the linger, or at the time limit (from the first pose at 20 ms)
                args += ["--set", f"max_sim_time_s={spec.time_limit_s + LOCKSTEP_END_MARGIN_S}"]
                args += ["--set", f"lockstep.stop_after_goal_s={spec.linger_s}", "--set", "lockstep.stop_on_fall=true"]
                names = [n for n in PARTICIPANTS if n in {x.name for x in base.service}]
                args += ["--set", "lockstep.participants=[" + ", ".join(f'"{n}"' for n in names) + "]"]
            else:
                args += ["--set", f"max_sim_time_s={spec.time_limit_s + spec.linger_s + 5.0}"]
            if spec.link:
                args += ["--set", "link.enabled=true"]
            if spec.mode == "realtime":
                args.append("--realtime")
        elif s.name == "mpc" and spec.dataset:
            # replayed ETH/UCY people do not react to the robot: stopping is no defence there
            args = ["--set", "service.yield_when_infeasible=false"]
        elif s.name == "wbc":
            args = ["--realtime"] if spec.mode == "realtime" else []
            if spec.link:
                args += ["--set", "link.enabled=true"]
            if spec.controller:
                args += ["--set", f'walking.controller="{spec.controller}"']
        elif s.name == "planner":
            args = ["--set", f'model_path="{spec.model_path()}"', "--set", f"seed={spec.seed}"]
        elif s.name == "goal":
            args = ["serve", "--x", str(goal[0]), "--y", str(goal[1]), "--tolerance", str(tol)]
            if spec.mode == "lockstep":
                args += ["--goal-id", "1"]  # a wall-clock id would make every log differ
        if spec.mode == "lockstep" and s.name in PARTICIPANTS:
            args.append("--lockstep")
        for svc, kv in spec.overrides:
            if svc == s.name:
                args += ["--set", kv]
        services.append(dataclasses.replace(s, args=args))
    if spec.start_sim_last:
        # lockstep: the sim waits for its controller; real time: the WBC must already listen when
        # the sim's clock starts, or the robot stands in the sim's damping fallback meanwhile
        last = ("sim", "wbc") if spec.mode == "lockstep" else ("wbc", "sim")
        rest = [s for s in services if s.name not in last]
        services = rest + [next(s for s in services if s.name == name) for name in last]
    return dataclasses.replace(base, service=services)


class EpisodeMonitor:
    """Listens to the bus and accumulates the episode's metrics (thread-safe enough: one writer per field)."""

    def __init__(self, bus: Bus, goal: tuple[float, float], tol: float) -> None:
        lim = load_limits()
        self.goal = np.asarray(goal, dtype=float)
        self.tol = tol
        self.collide_m = lim.robot_radius_m + lim.pedestrian_radius_m
        self.personal_m = lim.personal_space_m
        self.robot_xy: list[tuple[float, float, float]] = []  # t, x, y
        self.people: dict[int, list[tuple[float, float, float]]] = {}
        self.paths: list[tuple[float, np.ndarray]] = []
        self.footsteps: list[tuple[float, float, float]] = []
        self.gait_modes: list[tuple[float, int]] = []  # (t, mode) at every change of the WBC's gait mode
        self.step_cmds: list[tuple[float, float, float]] = []  # t, v, dtheta
        self.com_speed: list[tuple[float, float]] = []
        self.saturation: list[float] = []
        self.falls = 0
        self.collision_events = 0
        self.infeasible = 0
        self.t_goal: float | None = None
        self.t_last = 0.0
        self.t_start: float | None = None
        self.min_dist = math.inf
        self.personal_s = 0.0
        self._last_crowd_t: float | None = None
        self._last_step_index = -1
        self.diag: dict[str, msgs.Diagnostics] = {}
        self.poses = 0
        self.crowds = 0
        self.lockstep_error = ""  # the sim stopped lockstep: a participant that never answered
        self.done = threading.Event()
        bus.subscribe(topics.BASE_POSE, self._on_pose)
        bus.subscribe(topics.CROWD, self._on_crowd)
        bus.subscribe(topics.PATH, self._on_path)
        bus.subscribe(topics.GAIT, self._on_gait)
        bus.subscribe(topics.STEP_COMMAND, self._on_step)
        bus.subscribe(topics.events("sim"), self._on_event)
        bus.subscribe(topics.diagnostics("*"), self._on_diag, key=bus.key("diag/*"))

    def _on_pose(self, p: msgs.BasePose) -> None:
        self.poses += 1
        t = p.header.sim_time_s
        if self.t_start is None:
            self.t_start = t
        self.t_last = t
        self.robot_xy.append((t, p.x_m, p.y_m))
        if p.z_m < 0.6:
            self.falls = max(self.falls, 1)
        if self.t_goal is None and math.hypot(p.x_m - self.goal[0], p.y_m - self.goal[1]) <= self.tol:
            self.t_goal = t

    def _on_crowd(self, c: msgs.CrowdState) -> None:
        self.crowds += 1
        t = c.header.sim_time_s
        for pid, x, y in zip(c.id, c.x_m, c.y_m):
            self.people.setdefault(pid, []).append((t, x, y))
        if not self.robot_xy or len(c.x_m) == 0:
            return
        _, rx, ry = self.robot_xy[-1]
        d = np.hypot(np.asarray(c.x_m) - rx, np.asarray(c.y_m) - ry)
        dmin = float(d.min())
        self.min_dist = min(self.min_dist, dmin)
        if self._last_crowd_t is not None and dmin < self.personal_m:
            self.personal_s += t - self._last_crowd_t
        self._last_crowd_t = t

    def _on_path(self, p: msgs.Path) -> None:
        if len(self.paths) < 2000:
            self.paths.append((p.header.sim_time_s, np.column_stack((p.x_m, p.y_m))))

    def _on_gait(self, g: msgs.GaitStatus) -> None:
        t = g.header.sim_time_s
        if not self.gait_modes or self.gait_modes[-1][1] != g.mode:
            self.gait_modes.append((t, g.mode))
        if len(g.com_velocity_mps) == 3:
            self.com_speed.append((t, math.hypot(g.com_velocity_mps[0], g.com_velocity_mps[1])))
        self.saturation.append(g.torque_saturation)
        if g.step_index != self._last_step_index and len(g.stance_foot_position_m) == 3:
            self._last_step_index = g.step_index
            self.footsteps.append((t, g.stance_foot_position_m[0], g.stance_foot_position_m[1]))

    def _on_step(self, s: msgs.StepCommand) -> None:
        self.step_cmds.append((s.header.sim_time_s, s.sagittal_velocity_mps, s.heading_change_rad))
        if s.infeasible:
            self.infeasible += 1

    def _on_event(self, e: msgs.Event) -> None:
        if e.type == msgs.EventType.EVENT_FALL:
            self.falls += 1
            self.done.set()
        elif e.type == msgs.EventType.EVENT_COLLISION:
            self.collision_events += 1
        elif e.type == msgs.EventType.EVENT_FAULT and e.text.startswith("lockstep stopped"):
            self.lockstep_error = e.text

    def _on_diag(self, d: msgs.Diagnostics) -> None:
        self.diag[d.service] = d

    def elapsed(self) -> float:
        return 0.0 if self.t_start is None else self.t_last - self.t_start

    def has_everything_from(self, sim: str = "sim") -> bool:
        """Whether every pose and crowd message the (stopped) sim says it sent has arrived: its
        final diagnostics count them. A lockstep result is computed only then."""
        d = self.diag.get(sim)
        if d is None or d.state != "stopping":
            return False
        sent = {c.name: c.value for c in d.counters}
        return self.poses >= sent.get(f"sent:{topics.BASE_POSE.key}", 0) and self.crowds >= sent.get(
            f"sent:{topics.CROWD.key}", 0
        )

    def result(self, spec: EpisodeSpec, start_xy: tuple[float, float]) -> EpisodeResult:
        r = EpisodeResult(scenario=spec.scenario, planner=spec.planner, mode=spec.mode, seed=spec.seed)
        r.sim_time_s = self.elapsed()
        r.goal_reached = self.t_goal is not None and self.t_goal - (self.t_start or 0) <= spec.time_limit_s
        r.time_to_goal_s = None if self.t_goal is None else self.t_goal - (self.t_start or 0.0)
        r.falls = self.falls
        r.collisions = self.collision_events + (
            1 if self.min_dist < self.collide_m and not self.collision_events else 0
        )
        r.min_distance_m = self.min_dist
        r.time_in_personal_space_s = self.personal_s
        xy = np.asarray([(x, y) for _, x, y in self.robot_xy]) if self.robot_xy else np.zeros((0, 2))
        if len(xy) > 1:
            upto = len(xy)
            if self.t_goal is not None:
                upto = sum(1 for t, _, _ in self.robot_xy if t <= self.t_goal)
            seg = np.diff(xy[:upto], axis=0)
            r.path_length_m = float(np.hypot(seg[:, 0], seg[:, 1]).sum())
        r.straight_line_m = float(math.hypot(self.goal[0] - start_xy[0], self.goal[1] - start_xy[1]))
        if r.goal_reached and r.straight_line_m > 0:
            r.path_length_ratio = r.path_length_m / r.straight_line_m
        if self.step_cmds:
            dth = np.abs([d for _, _, d in self.step_cmds])
            r.mean_abs_heading_change_rad = float(dth.mean())
            r.max_abs_heading_change_rad = float(dth.max())
            r.mean_cmd_velocity_mps = float(np.mean([v for _, v, _ in self.step_cmds]))
        if self.com_speed:
            v = np.asarray([v for _, v in self.com_speed])
            r.mean_com_speed_mps = float(v.mean())
            r.max_com_speed_mps = float(v.max())
        if self.saturation:
            r.torque_saturation = float(np.mean(self.saturation))
        r.infeasible_plans = self.infeasible
        for name, d in sorted(self.diag.items()):
            lp = d.loop
            r.loop[name] = {
                "runtime_p50_us": lp.runtime_p50_us,
                "runtime_p99_us": lp.runtime_p99_us,
                "period_p50_us": lp.period_p50_us,
                "period_p99_us": lp.period_p99_us,
                "cycles": lp.cycles,
                "missed": lp.missed_deadlines,
                "rss_mb": d.rss_mb,
            }
            for lat in d.latencies:  # end-to-end latencies a service measured itself
                r.loop[name][f"latency:{lat.name}"] = {
                    "p50_us": lat.p50_us,
                    "p99_us": lat.p99_us,
                    "max_us": lat.max_us,
                    "window": lat.window,
                }
        r.success = r.goal_reached and r.falls == 0 and r.collisions == 0
        if self.robot_xy:
            robot = np.asarray(self.robot_xy, dtype=float)
            for key, value in contact_fields(find_contacts(robot, self.people, self.collide_m)).items():
                setattr(r, key, value)
        r.success_no_fault = no_fault_success(vars(r))
        r.degradation = degradation_report(self.diag)
        return r


#: goal (reached and lingered), fall, collision (at the end, with the goal not reached), time_limit
#: (simulation seconds), wall_timeout (wall seconds: the stack ran too slowly), interrupted
#: (SIGINT/SIGTERM), error (the stack failed to start or broke)
END_REASONS = ("goal", "fall", "collision", "time_limit", "wall_timeout", "interrupted", "error")


def end_reason(result: EpisodeResult, cut: str) -> str:
    """Why an episode ended: what cut it (``cut``: the loop's own reason) unless the robot's
    outcome says more (a fall ends an episode at once; a collision marks one that ran out)."""
    if result.error and cut != "interrupted":
        return "error"
    if cut in ("interrupted", "wall_timeout"):
        return cut
    if cut == "sim_end":  # lockstep: the sim stopped at its fall, goal + linger or time limit
        cut = ""
    if result.falls:
        return "fall"
    if result.goal_reached:
        return "goal"
    if result.collisions:
        return "collision"
    return "time_limit" if cut in ("time_limit", "") else cut


def _stop_then(stop: threading.Event, previous: Any) -> Callable[[int, Any], None]:
    """A signal handler that ends the episode cleanly and also tells whoever handled the signal
    before (an evaluation worker must know it is to stop after this episode)."""

    def handler(signum: int, frame: Any) -> None:
        stop.set()
        if callable(previous) and previous not in (signal.default_int_handler,):
            previous(signum, frame)

    return handler


def run_episode(
    spec: EpisodeSpec, out_dir: Path, *, quiet: bool = True, progress=None
) -> tuple[EpisodeResult, EpisodeMonitor]:
    """Launch the stack for one episode, wait for the verdict, stop everything."""
    out_dir.mkdir(parents=True, exist_ok=True)
    earlier = set(out_dir.glob("*.mcap"))  # an earlier run's logs in the same folder are not this episode's
    robot = spec.robot()
    goal = tuple(robot.goal_m)
    tol = robot.goal_tolerance_m
    port = free_port()
    namespace = spec.namespace or f"ep{os.getpid()}_{port}"
    env = dict(os.environ)
    env[ENV_ROUTER] = f"tcp/127.0.0.1:{port}"
    env.setdefault("OMP_NUM_THREADS", "1")
    launch = build_launch(spec, port, out_dir, goal, tol)
    launcher = Launcher(launch, out_dir, namespace=namespace, env=env, quiet=quiet)
    wall0 = time.monotonic()
    result: EpisodeResult
    monitor: EpisodeMonitor | None = None
    bus: Bus | None = None
    error = ""
    stop_requested = threading.Event()
    cut: list[str] = []  # what ended the wait loop
    cpu_share: dict[str, float] = {}
    previous = {}
    if threading.current_thread() is threading.main_thread():
        for sig in (signal.SIGINT, signal.SIGTERM):
            previous[sig] = signal.signal(sig, _stop_then(stop_requested, signal.getsignal(sig)))
    try:
        opened: list = []

        def subscribe_after_router(name: str) -> None:
            # the monitor listens before anything publishes: it misses no first pose (lockstep
            # results are computed from every message)
            if name == "router" and not opened:
                b = Bus("monitor", namespace=namespace, router=env[ENV_ROUTER])
                opened.append((b, EpisodeMonitor(b, goal, tol)))

        try:
            launcher.start(on_ready=subscribe_after_router)
        finally:
            if opened:
                bus, monitor = opened[0]
        if not opened:
            subscribe_after_router("router")
            bus, monitor = opened[0]
        deadline_wall = wall0 + spec.wall_timeout_s

        cpu0: list = []  # (wall, per-process CPU seconds) at the first robot pose

        lockstep = spec.mode == "lockstep"
        sim = launcher.process("sim")

        cpu_at = [0.0]

        def finished() -> bool:
            if not cpu0 and monitor.t_start is not None:
                cpu0.append((time.monotonic(), launcher.cpu_seconds()))
            elif cpu0 and time.monotonic() - cpu_at[0] >= CPU_SAMPLE_S:
                cpu_at[0] = time.monotonic()
                launcher.cpu_seconds()  # keeps each process's figure for when it has exited
            if stop_requested.is_set():
                cut.append("interrupted")
            elif lockstep:
                # the sim ends a lockstep episode at a tick of its own (fall, goal + linger, time
                # limit, or a participant that never answered): never cut it at a wall-clock moment
                if not sim.running():
                    cut.append("sim_end")
                elif time.monotonic() > deadline_wall:
                    cut.append("wall_timeout")
            elif monitor.done.is_set():
                cut.append("fall")
            elif monitor.t_goal is not None and monitor.t_last - monitor.t_goal >= spec.linger_s:
                cut.append("goal")
            elif monitor.elapsed() >= spec.time_limit_s:
                cut.append("time_limit")
            elif time.monotonic() > deadline_wall:
                cut.append("wall_timeout")
            if cut:
                return True
            if progress is not None:
                progress(monitor)
            return False

        launcher.run(until=finished)
        if cpu0:
            cpu_share = cpu_share_between(cpu0[0], (time.monotonic(), launcher.cpu_seconds()))
        if cut == ["sim_end"]:
            drain = time.monotonic() + LOCKSTEP_DRAIN_S  # the last messages may still be on their way
            while not monitor.has_everything_from("sim") and time.monotonic() < drain:
                time.sleep(0.02)
            if not monitor.has_everything_from("sim"):
                d = monitor.diag.get("sim")
                error = (
                    f"the monitor did not get every message of the sim within {LOCKSTEP_DRAIN_S:g} s "
                    f"(poses {monitor.poses}, crowds {monitor.crowds}, sim state {d.state if d else '-'})"
                )
            if monitor.lockstep_error:
                error = monitor.lockstep_error
    except RuntimeError as exc:
        error = str(exc)
    finally:
        if bus is not None:
            bus.close()
        launcher.stop()
        for sig, handler in previous.items():
            signal.signal(sig, handler)
    if stop_requested.is_set():
        error = error or "interrupted"
    if monitor is None:
        result = EpisodeResult(scenario=spec.scenario, planner=spec.planner, mode=spec.mode, seed=spec.seed)
        monitor = EpisodeMonitor.__new__(EpisodeMonitor)
    else:
        result = monitor.result(spec, tuple(robot.start_m))
    result.error = error
    result.end_reason = end_reason(result, cut[0] if cut else "")
    result.cpu_vcpu = cpu_share
    result.wall_time_s = time.monotonic() - wall0
    result.log_dir = str(out_dir)
    result.killed_on_stop = list(launcher.killed_on_stop)
    mcaps = sorted(set(out_dir.glob("*.mcap")) - earlier)
    result.mcap = str(mcaps[-1]) if mcaps else ""
    result.spec = spec.to_dict()
    if mcaps:
        try:
            result.digest = episode_digest(mcaps).hex
        except McapReadError as exc:  # a recorder killed on stop can leave a file without a summary
            result.error = result.error or f"digest: {exc}"
    (out_dir / "episode.json").write_text(json.dumps(dataclasses.asdict(result), indent=2, default=float))
    if getattr(monitor, "robot_xy", None):
        save_trace(monitor, out_dir / "trace.npz")
    return result, monitor


#: subscriber drop reasons for a malformed message (shared/transport.py _Inbox.accept)
MALFORMED_DROPS = (
    "decode_error",
    "schema_mismatch",
    "wrong_schema",
    "oversize",
    "bad_shape",
    "non_finite",
    "unstamped",
    "handler_error",
)


def degradation_report(diag: dict[str, msgs.Diagnostics]) -> list[str]:
    """What the services' own counters say went wrong in real time (empty when nothing did)."""

    def counters(name: str) -> dict[str, int]:
        d = diag.get(name)
        return {c.name: c.value for c in d.counters} if d else {}

    out = []
    wbc, sim, mpc = counters("wbc"), counters("sim"), counters("mpc")
    if wbc.get("rt_trips"):
        out.append(
            f"wbc: real time lost {wbc['rt_trips']} time(s): step commands held back, the robot stood "
            f"({wbc.get('rt_degraded_windows', 0) * 0.5:.1f} s degraded, {wbc.get('step_command_held_rt', 0)} held)"
        )
    if wbc.get("state_stale_skipped", 0) > 50:
        out.append(f"wbc: {wbc['state_stale_skipped']} robot states arrived stale (> 2 ms old) and were skipped")
    if wbc.get("step_command_late", 0) > 5:
        out.append(
            f"wbc: {wbc['step_command_late']} step commands arrived after their step had started (MPC late), "
            f"{wbc.get('step_commands_applied', 0)} applied"
        )
    ticks = sim.get("ticks", 0)
    if ticks and sim.get("missed_commands", 0) > 0.05 * ticks:
        out.append(f"sim: {100 * sim['missed_commands'] / ticks:.0f} % of ticks without a fresh joint command")
    if sim.get("damping_ticks", 0) > 100:
        out.append(f"sim: {sim['damping_ticks']} ticks in damping (no commands for 20 ms)")
    if mpc.get("solver_failed", 0):
        out.append(f"mpc: {mpc['solver_failed']} failed solves")
    # a malformed input is dropped and counted by its subscriber (shared/transport.py); in a healthy
    # stack there are none, so any is news (a 65-byte scenario label once blinded planner and MPC)
    for name in sorted(diag):
        for key, value in counters(name).items():
            topic, _, reason = key.rpartition(":")
            if value and reason in MALFORMED_DROPS:
                out.append(f"{name}: {value} {topic.split('/', 1)[-1]} messages dropped ({reason})")
    return out


def cpu_share_between(a: tuple[float, dict[str, float]], b: tuple[float, dict[str, float]]) -> dict[str, float]:
    """vCPU per process between two ``(wall, Launcher.cpu_seconds())`` snapshots, plus "total"."""
    wall = max(b[0] - a[0], 1e-9)
    share = {name: (b[1][name] - a[1][name]) / wall for name in b[1] if name in a[1]}
    share = dict(sorted(share.items(), key=lambda kv: -kv[1]))
    share["total"] = sum(share.values())
    return share


def save_trace(monitor: EpisodeMonitor, path: Path) -> None:
    """Time series of an episode (robot, commands, CoM speed, footsteps, people) for plots."""
    people = [np.column_stack((np.full(len(t), pid), np.asarray(t))) for pid, t in monitor.people.items() if t]
    np.savez_compressed(
        path,
        robot=np.asarray(monitor.robot_xy, dtype=float).reshape(-1, 3),
        step_cmds=np.asarray(monitor.step_cmds, dtype=float).reshape(-1, 3),
        com_speed=np.asarray(monitor.com_speed, dtype=float).reshape(-1, 2),
        footsteps=np.asarray(monitor.footsteps, dtype=float).reshape(-1, 3),
        people=np.concatenate(people) if people else np.zeros((0, 4)),
        goal=monitor.goal,
    )


def control_latency_us(mcap: str) -> dict:
    """State -> joint command latency from the headers alone: cmd/joint stamp minus the stamp of the
    state it answers (``cause_stamp_ns``), both CLOCK_MONOTONIC at the publishers.

    The latency tool's chains end at the *recorder's* receive time, so a busy, non-real-time
    recorder inflates them (p99 22 ms where the WBC answered within 0.7 ms); this is the WBC's
    answer time as the controller itself sees it (transport in + compute, not the way back).
    """
    if not mcap:
        return {}
    from shared.mcap_io import McapFile, header_of  # only the demo summary needs it

    lat = []
    with McapFile(mcap) as f:
        for m in f.messages():
            if m.topic.endswith("/cmd/joint"):
                h = header_of(m.data)
                if h is not None and h.cause_stamp_ns:
                    lat.append((h.stamp_ns - h.cause_stamp_ns) / 1e3)
    if not lat:
        return {}
    a = np.asarray(lat)
    stats = {f"p{q}": float(np.percentile(a, q)) for q in (50, 90, 99, 99.9)}
    return {"n": len(a), **stats, "max": float(a.max()), "over_1ms": float(np.mean(a > 1000.0))}


def latency_report(mcap: str, out_dir: Path) -> dict:
    """Run the latency tool on an episode's MCAP (JSON + histogram PNG)."""
    if not mcap:
        return {}
    cmd = [sys.executable, "-m", "tools.latency", "--mcap", mcap, "--json", "--png", str(out_dir / "latency.png")]
    out = subprocess.run(cmd, capture_output=True, text=True, timeout=300, cwd=REPO)
    if out.returncode != 0:
        return {"error": out.stderr.strip().splitlines()[-1] if out.stderr.strip() else f"exit {out.returncode}"}
    try:
        return json.loads(out.stdout)
    except json.JSONDecodeError:
        return {"error": "latency tool printed no JSON"}

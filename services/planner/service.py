"""The social path planner service: TorchScript CVAE every 0.4 s of simulation time.

Ports:
  in:  ``state/pose`` (robot base pose, 50 Hz: drives the 0.4 s schedule and the robot's
       history), ``crowd/state`` (10 Hz: pedestrians' histories), ``plan/goal``
  out: ``plan/path`` (8 waypoints 0.4 s apart + the K samples and their scores),
       cause = the crowd message used (the crowd -> path latency chain)
Histories are sampled at the planner's own 0.4 s ticks, the spacing the network
was trained on (ETH/UCY at 2.5 Hz). Inference runs on the service thread, not on
Zenoh's receive thread; ``torch.set_num_threads(1)`` keeps it off the other core.

The robot's history is sway-free (``sway_free_position``): the pelvis sways sideways
towards each stance foot, one period per gait cycle (two steps, 0.8 s). Sampled every
0.4 s, i.e. once per step, that sway aliases into a lateral zigzag (left, right, left ...)
of a few centimetres per sample, which the CVAE reads as a lateral velocity flipping sign
every cycle and extrapolates: its paths then zigzag on alternate cycles. The pedestrians
in its training data have no such sway. Averaging the pose over exactly one gait cycle
removes the sway (any periodic component with that period averages to zero); the average
lags by half a window, which is compensated with the mean velocity over the same window
(also sway-free, for the same reason).
"""

from __future__ import annotations

import collections
import threading
from collections.abc import Sequence

import numpy as np
import torch

from services.planner.config import PlannerServiceConfig
from services.planner.service_core import PlannerCore, PlannerCoreConfig
from shared import msgs, topics
from shared.limits import load_limits
from shared.lockstep import Schedule
from shared.ordering import JUMP, OUT_OF_ORDER, RESTART, OrderedStream
from shared.service import NO_OUTPUT, Inputs, Output, Ports, Service
from shared.transport import Bus

HISTORY_LEN = 8
#: pose sim time: a step back, or a jump of more than this, needs 3 poses in a row that continue
#: it (a restarted sim); a single pose out of line is refused
POSE_TIME_MAX_JUMP_S = 5.0
POSE_TIME_EVIDENCE = 3
#: lockstep: pose -> path, in 1 ms ticks: the real-time p50 of that hop, 14.4 ms
#: (`./stack demo` on head_on, then `./stack latency --mcap ... --end-time stamp`, chain pose->path)
LOCKSTEP_LATENCY_TICKS = 15


def sway_free_position(samples: np.ndarray, t_now_s: float, window_s: float) -> np.ndarray:
    """Robot position at ``t_now_s`` without the gait's lateral sway (module docstring).

    ``samples``: rows (t, x, y, vx, vy) of base poses, oldest first. The mean position over the
    last ``window_s`` (one gait cycle) is the sway-free position at the window's mean time; it is
    moved forward to ``t_now_s`` with the mean velocity over the same window. With a single
    sample (just started) it is that sample.
    """
    recent = samples[samples[:, 0] > t_now_s - window_s - 1e-9]
    if len(recent) == 0:
        recent = samples[-1:]
    mean = recent.mean(axis=0)
    lag_s = t_now_s - mean[0]
    return mean[1:3] + lag_s * mean[3:5]


class PlannerService(Service):
    name = "planner"
    ports = Ports(
        inputs=(topics.BASE_POSE, topics.CROWD, topics.GOAL),
        outputs=(topics.PATH,),
        trigger=topics.BASE_POSE,
        rate="2.5 Hz (sim time)",
        # lockstep: every 0.4 s from the first pose (tick 20 at 25 Hz), as in real time; the path
        # acts LOCKSTEP_LATENCY_TICKS later
        lockstep=Schedule(period_ticks=400, phase_ticks=20, latency_ticks=LOCKSTEP_LATENCY_TICKS),
    )

    def __init__(self, bus: Bus | None, config: PlannerServiceConfig) -> None:
        limits = load_limits()
        super().__init__(bus, None, budget_s=0.05, nominal_period_s=limits.step_time_s)
        self.period_s = limits.step_time_s
        self.config = config
        self._next_tick_s: float | None = None
        self._tick_time_s = 0.0
        self.robot_hist: collections.deque = collections.deque(maxlen=HISTORY_LEN)
        # base poses of the last gait cycle (two steps), for the sway-free robot history
        self._cycle_s = 2.0 * limits.step_time_s
        self._poses: collections.deque = collections.deque()
        self._poses_lock = threading.Lock()
        self._pose_time = OrderedStream(POSE_TIME_MAX_JUMP_S, POSE_TIME_EVIDENCE)
        self.people: dict[int, collections.deque] = {}
        self.people_seen_s: dict[int, float] = {}
        torch.set_num_threads(1)
        model = config.resolved_model()
        if not model.is_file():
            raise ValueError(f"planner model not found: {model}")
        self.core = PlannerCore(
            PlannerCoreConfig(
                model_path=model,
                num_samples=config.num_samples,
                seed=config.seed,
                max_neighbours=config.max_neighbours,
                robot_timeout_s=config.pose_timeout_s,
                crowd_timeout_s=config.crowd_timeout_s,
                selection=config.selection,
            )
        )
        self._model_name = model.name

    def configure(self) -> None:
        self.input(topics.BASE_POSE, validate=self._on_pose)
        self.input(topics.CROWD, validate=msgs.crowd_is_consistent)
        self.input(topics.GOAL)
        self.output(topics.PATH)

    def _on_pose(self, p: msgs.BasePose) -> bool:
        t = p.header.sim_time_s
        verdict = self._pose_time.check(t)
        if verdict in (OUT_OF_ORDER, JUMP):
            return False  # one pose from another timeline: refused (counted), never acted on
        restarted = verdict == RESTART  # poses from behind, consistently: the sim restarted
        with self._poses_lock:
            if restarted:
                self._poses.clear()
            self._poses.append((t, p.x_m, p.y_m, p.vx_mps, p.vy_mps))
            while self._poses and self._poses[0][0] < t - 1.5 * self._cycle_s:
                self._poses.popleft()
        if self._next_tick_s is None or t + 1e-9 >= self._next_tick_s or restarted:
            # first pose, a tick boundary, or a new world
            if restarted:
                self.counters.inc("sim_restarts")
            self._next_tick_s = t + self.period_s
            self._tick_time_s = t
            self.wake()
        return True

    def _sample_histories(self, pose: msgs.BasePose, crowd: msgs.CrowdState | None, t_s: float) -> None:
        with self._poses_lock:
            # up to now only: in lockstep the next poses may already be here
            poses = np.asarray([p for p in self._poses if p[0] <= t_s + 1e-9], dtype=float) if self._poses else None
            if poses is not None and not len(poses):
                poses = None
        if poses is None:  # only when called without the pose callback (tests)
            poses = np.array([[t_s, pose.x_m, pose.y_m, pose.vx_mps, pose.vy_mps]])
        self.robot_hist.append(tuple(sway_free_position(poses, t_s, self._cycle_s)))
        if crowd is None:
            return
        for pid, x, y in zip(crowd.id, crowd.x_m, crowd.y_m):
            h = self.people.get(pid)
            if h is None:
                h = self.people[pid] = collections.deque(maxlen=HISTORY_LEN)
            h.append((x, y))
            self.people_seen_s[pid] = t_s
        for pid in [p for p, seen in self.people_seen_s.items() if t_s - seen > self.config.forget_person_after_s]:
            del self.people[pid]
            del self.people_seen_s[pid]

    def update(self, inputs: Inputs, t_s: float) -> Sequence[Output]:
        """One planning cycle at the pose's time: a Path, or nothing without a goal or a fresh
        robot pose (pure; tests call it directly)."""
        pose = inputs.get(topics.BASE_POSE)
        if pose is None:
            return NO_OUTPUT
        crowd = inputs.get(topics.CROWD)
        self._sample_histories(pose, crowd, t_s)
        goal = inputs.get(topics.GOAL)
        crowd_hist = [np.asarray(h, dtype=float) for h in self.people.values()]
        robot = np.asarray(self.robot_hist, dtype=float)
        path, samples, scores = self.core.step(
            crowd_hist,
            robot,
            None if goal is None else (goal.x_m, goal.y_m),
            now_s=t_s,
            robot_stamp_s=t_s,
            crowd_stamp_s=None if crowd is None else crowd.header.sim_time_s,
        )
        if scores.goal_missing:
            self.counters.inc("no_goal")
            return NO_OUTPUT
        if scores.fallback:
            # No plan possible (robot pose stale): publish nothing, so the MPC's path
            # timeout switches it to its goal-directed fallback with the barrier on.
            self.counters.inc(f"fallback_{scores.fallback}")
            return NO_OUTPUT
        if scores.dropped_people:
            self.counters.inc("dropped_people", scores.dropped_people)
        m = self._message(path, samples, scores, goal, t_s)
        return (Output(topics.PATH, m, cause=crowd.header if crowd is not None else None, sim_time_s=t_s),)

    def _message(self, path, samples, scores, goal, t_s: float) -> msgs.Path:
        # A fresh message per plan (2.5 Hz): upb never frees the sub-messages of a reused one
        # (``del samples[:]`` + ``add()`` grew the planner ~10 KB/s in the hour-long soak).
        m = msgs.Path(model=self._model_name)
        m.x_m[:] = path[:, 0]
        m.y_m[:] = path[:, 1]
        m.dt_s = self.period_s
        for k in range(samples.shape[0]):
            s = m.samples.add()
            s.x_m.extend(samples[k, :, 0])
            s.y_m.extend(samples[k, :, 1])
            if k < scores.violation.shape[0]:
                s.score = float(scores.violation[k])
        m.selected = scores.selected
        m.goal_x_m, m.goal_y_m = goal.x_m, goal.y_m
        m.neighbours = scores.num_neighbours
        m.inputs_stale = scores.robot_stale or scores.crowd_stale
        return m

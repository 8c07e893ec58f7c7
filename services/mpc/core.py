"""MPC service core: the step planner's logic without any transport.

Ports (services/mpc/service.py wires them to Zenoh):

* in:  robot step state (CoM, heading, sagittal velocity, step phase/index,
  CoM offset from the stance foot), the planner's path, the crowd, the goal;
* out: the step command for the NEXT touchdown (foot placement, heading
  change, end-of-step sagittal velocity) plus the planned horizon and flags;
* rate: once per step (right after touchdown) and at ``service.replan_rate_hz``
  in between (:meth:`MpcCore.due` says when), each call from the latest inputs.

Modes: ``track_path`` (fresh path), ``goal_fallback`` (no path or older than
``service.path_timeout_s``: walk straight to the goal, barrier still on),
``stop`` (within ``service.goal_tolerance_m`` of the goal: hold the goal
point, drive the velocity to zero, barrier still on). Mid-step calls predict
the touchdown state with the closed-form LIP first, so every call plans from
the state at which its command will be applied; with the walking controller's
committed foothold (gait status) that is one touchdown later, where its command
takes effect (``_predict_committed``). Paths are followed as routes at their own
speed within a band (``_path_waypoints``). With ``service.yield_when_infeasible``
an infeasible plan is replaced by a stop in place (``_yield``).
"""

from __future__ import annotations

import dataclasses
import enum
import math

import numpy as np

from services.mpc.config import MpcConfig
from services.mpc.sqp import LipSqpMpc, MpcProblem, MpcSolution
from shared.limits import LocomotionLimits


class StepMode(enum.Enum):
    TRACK_PATH = "track_path"
    GOAL_FALLBACK = "goal_fallback"
    STOP = "stop"


@dataclasses.dataclass(frozen=True)
class RobotStepState:
    """Planar state of the walking robot at ``time_s`` (from the WBC's gait status)."""

    time_s: float
    x_m: float  # CoM, world frame
    y_m: float
    heading_rad: float  # heading of the current step
    v_sag_mps: float  # sagittal CoM velocity (along the heading)
    step_phase: float  # 0 at touchdown .. 1 at the next one
    step_index: int  # index of the current step (increments at each touchdown)
    com_rel_stance_m: float  # sagittal CoM offset from the stance foot (heading frame)
    # Optional, from the WBC's gait status: the planar LIP state and the foothold the walking
    # controller has already committed to. With them the MPC plans from the touchdown at which its
    # command first acts (MpcCore.predict_touchdown); without them, from the end of this step.
    com_vel_xy: tuple[float, float] | None = None  # world CoM velocity
    stance_xy: tuple[float, float] | None = None  # current stance foot, world
    committed_foot_xy: tuple[float, float] | None = None  # where the swing foot lands at this step's end
    standing: bool = False  # double support (not walking): the first steps out of the stand are in place


@dataclasses.dataclass(frozen=True)
class PathInput:
    """Planner output: waypoint i is the reference for ``stamp_s + (i + 1) * dt_s``."""

    stamp_s: float
    xy_m: np.ndarray  # (K, 2) world frame
    dt_s: float


@dataclasses.dataclass(frozen=True)
class CrowdInput:
    stamp_s: float
    pos_m: np.ndarray  # (M, 2) world frame
    vel_mps: np.ndarray  # (M, 2)


@dataclasses.dataclass(frozen=True)
class StepCommandOut:
    """What the WBC needs for the next touchdown (fields of msgs StepCommand)."""

    mode: StepMode
    for_step_index: int  # applied at the touchdown that starts this step
    touchdown_time_s: float
    foot_x_m: float  # new stance foot, sagittal offset ahead of the CoM along the new heading
    heading_change_rad: float
    sagittal_velocity_mps: float  # CoM velocity at the end of the commanded step
    horizon: np.ndarray  # (N+1, 4): x, y, heading, v at touchdowns, first = predicted touchdown
    barrier_active: bool
    infeasible: bool
    max_barrier_slack_m: float
    box_relaxed: bool
    start_inside_barrier: bool
    solver_failed: bool
    path_stale: bool
    solve_time_us: float
    sqp_iterations: int
    pedestrians_considered: int
    pedestrians_dropped: int
    distance_to_goal_m: float
    yielding: bool = False  # the path plan was infeasible: this is the stop-in-place plan (MpcCore._yield)


def _closest_on_polyline(pts: np.ndarray, q: np.ndarray) -> tuple[int, float, float]:
    """Closest point to ``q`` on the polyline ``pts`` (M >= 2): (segment index, fraction, distance)."""
    seg = np.diff(pts, axis=0)
    rel = q - pts[:-1]
    len2 = np.maximum((seg * seg).sum(axis=1), 1e-12)
    u = np.clip((rel * seg).sum(axis=1) / len2, 0.0, 1.0)
    dist = np.linalg.norm(rel - u[:, None] * seg, axis=1)
    i = int(np.argmin(dist))
    return i, float(u[i]), float(dist[i])


class MpcCore:
    """Pure step-planner service logic; ``step()`` is the whole update."""

    def __init__(self, limits: LocomotionLimits, config: MpcConfig, horizon_steps: int | None = None) -> None:
        # The MPC's velocity box: the shared limits (the planner's STL bounds), tightened to what
        # the walking controller walks safely and to forward walking (service.max/min_touchdown_
        # speed_mps, see config.py).
        cap = min(limits.v_sag_max_mps, config.service.max_touchdown_speed_mps)
        floor = max(limits.v_sag_min_mps, config.service.min_touchdown_speed_mps)
        limits = dataclasses.replace(limits, v_sag_max_mps=cap, v_sag_min_mps=floor)
        self.limits = limits
        self.config = config
        self.mpc = LipSqpMpc(limits, config, horizon_steps)
        self.model = self.mpc.model
        self.N = self.mpc.N
        self.T = limits.step_time_s
        self.goal: np.ndarray | None = None
        self.goal_tolerance_m = config.service.goal_tolerance_m
        self.path: PathInput | None = None
        self.crowd: CrowdInput | None = None
        self._stopped = False
        self._last_solve_time: float | None = None
        self._last_step_index: int | None = None
        self.last_solution: MpcSolution | None = None
        n = self.N
        self._waypoints = np.zeros((n, 2))
        self._v_ref = np.zeros(n)
        self._k = np.arange(1, n + 1, dtype=float)
        self._no_peds = np.zeros((0, 2))
        # sagittal_velocity_mps of the last command issued per for_step_index (a few recent steps)
        self._issued_v: dict[int, float] = {}

    def reset(self) -> None:
        """Forget goal, inputs, timing and warm start (a new episode or mission)."""
        self.goal = None
        self.path = None
        self.crowd = None
        self._stopped = False
        self._last_solve_time = None
        self._last_step_index = None
        self.last_solution = None
        self._issued_v.clear()
        self.mpc.reset(solvers=True)

    # ----------------------------------------------------------------- inputs
    def set_goal(self, x_m: float, y_m: float, tolerance_m: float | None = None) -> None:
        self.goal = np.array([x_m, y_m], dtype=float)
        self.goal_tolerance_m = self.config.service.goal_tolerance_m if tolerance_m is None else tolerance_m
        self._stopped = False
        self.mpc.reset()

    def set_path(self, path: PathInput) -> None:
        self.path = path

    def set_crowd(self, crowd: CrowdInput) -> None:
        self.crowd = crowd

    def due(self, now_s: float, step_index: int, time_to_touchdown_s: float = math.inf) -> bool:
        """True at a new step and every 1 / replan_rate_hz in between.

        Not within ``service.touchdown_guard_s`` of the touchdown: that command would reach the
        WBC after the step it is for has started (the WBC drops it as late), and the touchdown's
        own re-plan follows right after.
        """
        if self._last_solve_time is None or step_index != self._last_step_index:
            return True
        if time_to_touchdown_s < self.config.service.touchdown_guard_s:
            return False
        return now_s - self._last_solve_time >= 1.0 / self.config.service.replan_rate_hz - 1e-9

    # ------------------------------------------------------------------ step
    def predict_touchdown(self, s: RobotStepState) -> tuple[np.ndarray, float]:
        """The state (x, y, theta, v) the plan starts from and its time.

        With the committed foothold (the WBC's gait status) this is the touchdown at which the
        command acts, one step after the end of the current one (``_predict_committed``);
        otherwise the end of the current step (the LIP walker of the tests applies a command at
        the touchdown it is for).
        """
        if s.committed_foot_xy is not None or s.standing:
            return self._predict_committed(s)
        remaining = max(0.0, (1.0 - s.step_phase) * self.T)
        c_end, v_end = self.model.propagate(s.com_rel_stance_m, s.v_sag_mps, remaining)
        travel = c_end - s.com_rel_stance_m
        ch, sh = math.cos(s.heading_rad), math.sin(s.heading_rad)
        state = np.array([s.x_m + travel * ch, s.y_m + travel * sh, s.heading_rad, v_end])
        return state, s.time_s + remaining

    def _predict_committed(self, s: RobotStepState) -> tuple[np.ndarray, float]:
        """Plan start for the walking controller: the touchdown after the one that ends this step.

        Why one step later: the WBC consumes a command at the start of step k+1 (``for_step_index``)
        and its ALIP foot placement during step k+1 realises it, i.e. the command shapes the motion
        from touchdown k+2 on. The foothold of touchdown k+1 is already being executed (the swing
        target) and the heading of step k+1 is already in the gait status (the controller's
        heading_des). Planning from touchdown k+1 as if its foot were still free puts a one-step
        delay inside the MPC's feedback loop, which with a deadbeat heading correction oscillates
        at the step rate (+/-15 deg on alternate steps) and overshoots in speed.

        - The rest of the current step: planar LIP about the stance foot (isotropic in x, y), so
          the lateral sway is part of the prediction and the touchdown CoM lands near the gait's
          mid-line instead of carrying the sway of the moment the status was sampled.
        - The committed step k+1: it ends at the touchdown velocity the command being executed
          (step k's, issued by this core) asked for; that is what the ALIP steers its foothold to
          until 50 ms before touchdown. Propagating the momentary swing target instead is
          ill-conditioned (1 cm of foothold = 0.06 m/s two touchdowns later; replayed runs showed
          +/-0.3 m/s of noise within a step). Without a known command (after a restart, the half
          step out of a stand) the swing target is propagated.
        - Heading: the status heading (the heading of step k+1); v is the velocity along it.
        - From a stand the WBC first makes a half step and one step in place (GaitConfig
          first_step_fraction = 0.5): the plan starts at rest where the CoM is, 1.5 T ahead.
        """
        theta = s.heading_rad
        if s.standing:
            return np.array([s.x_m, s.y_m, theta, 0.0]), s.time_s + 1.5 * self.T
        w, model = self.model.omega, self.model
        ct, st = math.cos(theta), math.sin(theta)
        c = np.array([s.x_m, s.y_m])
        vel = s.com_vel_xy if s.com_vel_xy is not None else (s.v_sag_mps * ct, s.v_sag_mps * st)
        v = np.asarray(vel, dtype=float)
        remaining = max(0.0, (1.0 - s.step_phase) * self.T)
        if s.stance_xy is not None:  # the rest of this step about the stance foot
            stance = np.asarray(s.stance_xy, dtype=float)
            ch, sh = math.cosh(w * remaining), math.sinh(w * remaining)
            rel = c - stance
            c, v = stance + ch * rel + (sh / w) * v, (w * sh) * rel + ch * v
        else:
            c = c + remaining * v
        v1 = float(v[0] * ct + v[1] * st)
        v2 = self._issued_v.get(s.step_index)
        if v2 is None:  # no command of ours in execution: the swing target's LIP
            rel = c - np.asarray(s.committed_foot_xy, dtype=float)
            v2 = float(((w * model.sinh_wt) * rel + model.cosh_wt * v) @ (ct, st))
        # sagittal LIP step from v1 to v2: foot p = (v1 cosh - v2) / (w sinh), travel = c_end + p
        p = (v1 * model.cosh_wt - v2) / (w * model.sinh_wt)
        travel = p * (1.0 - model.cosh_wt) + v1 * model.sinh_wt / w
        return np.array([c[0] + travel * ct, c[1] + travel * st, theta, v2]), s.time_s + remaining + self.T

    def step(self, s: RobotStepState) -> StepCommandOut:
        """Plan from the latest inputs; the command is for the next touchdown."""
        if self.goal is None:
            raise RuntimeError("MpcCore.step() before set_goal()")
        state0, t_td = self.predict_touchdown(s)
        pos_now = np.array([s.x_m, s.y_m])
        dist_goal = float(np.linalg.norm(self.goal - pos_now))
        if dist_goal <= self.goal_tolerance_m:
            self._stopped = True  # latched until a new goal: stand in place
        path_stale = self.path is None or (s.time_s - self.path.stamp_s) > self.config.service.path_timeout_s
        if self._stopped:
            mode = StepMode.STOP
        elif path_stale:
            mode = StepMode.GOAL_FALLBACK
        else:
            mode = StepMode.TRACK_PATH
        self._references(mode, state0, t_td)
        terminal = self._terminal_target(state0, mode)
        ped_pos, ped_vel = self._crowd_at(t_td)
        age = t_td - self.crowd.stamp_s if self.crowd is not None else 0.0
        prob = MpcProblem(
            state0=state0,
            waypoints=self._waypoints,
            v_ref=self._v_ref,
            terminal_target=terminal,
            ped_pos=ped_pos,
            ped_vel=ped_vel,
            stop=mode is StepMode.STOP,
            step_index=s.step_index + 1,
            prediction_age_s=max(0.0, age),
        )
        sol = self.mpc.solve(prob)
        yielding = False
        if (
            sol.infeasible
            and mode is not StepMode.STOP
            and self.config.service.yield_when_infeasible
            and self._someone_approaching(state0[:2], ped_pos, ped_vel)
        ):
            sol, yielding = self._yield(prob), True
        self.last_solution = sol
        self._last_solve_time = s.time_s
        self._last_step_index = s.step_index
        issued = self._issued_v
        issued[s.step_index + 1] = float(sol.states[1, 3])
        if len(issued) > 8:
            del issued[min(issued)]
        return StepCommandOut(
            mode=mode,
            for_step_index=s.step_index + 1,
            touchdown_time_s=t_td,
            foot_x_m=float(sol.foot_x_m[0]),
            # yielding: stop facing the way the robot faces (turning away from an oncoming group
            # only to turn back once it has passed cost 10 s and a full turn in dense_group)
            heading_change_rad=0.0 if yielding else float(sol.dtheta_rad[0]),
            sagittal_velocity_mps=float(sol.states[1, 3]),
            horizon=sol.states,
            barrier_active=sol.barrier_active,
            infeasible=sol.infeasible,
            max_barrier_slack_m=sol.max_barrier_slack_m,
            box_relaxed=sol.box_relaxed,
            start_inside_barrier=sol.start_inside_barrier,
            solver_failed=sol.solver_failed,
            path_stale=path_stale,
            solve_time_us=sol.solve_time_s * 1e6,
            sqp_iterations=sol.sqp_iterations,
            pedestrians_considered=sol.pedestrians_considered,
            pedestrians_dropped=sol.pedestrians_dropped,
            distance_to_goal_m=dist_goal,
            yielding=yielding,
        )

    def _someone_approaching(self, robot_xy: np.ndarray, ped_pos: np.ndarray, ped_vel: np.ndarray) -> bool:
        """A pedestrian near the plan start walks towards it (yield only then, see _yield).

        People who stand in front of a robot that stands (a social-force deadlock nose to nose:
        dense_group seed 4 waited 15 s) do not move on by themselves; then the slack-minimising
        plan, which walks round them, is the better one.
        """
        if len(ped_pos) == 0:
            return False
        cfg = self.config.service
        rel = robot_xy - ped_pos
        dist = np.sqrt((rel * rel).sum(axis=1))
        near = dist < cfg.yield_range_m
        toward = (ped_vel * rel).sum(axis=1) / np.maximum(dist, 1e-6)
        return bool(np.any(near & (toward > cfg.yield_approach_speed_mps)))

    def _yield(self, prob: MpcProblem) -> MpcSolution:
        """No safe plan along the path: stop where the plan starts, heading held.

        Infeasible means the constant-velocity crowd prediction runs into every plan the LIP can
        walk (a walking biped cannot back away: v_sag_min = -0.1 m/s). The slack-minimising plan
        is then arbitrary in everything the slack does not see, which showed as +/-15 deg
        bang-bang turns into a dense oncoming group and a collision. People give way to a robot
        that stands still (social-force crowd: >= 0.78 m centre distance in every shipped
        scenario), not to one that walks or turns into them. So: hold the plan start, speed to
        zero (stop weights), heading held (the command's heading change is 0); the next call
        plans along the path again. The barrier is left out of this plan: it is unsatisfiable
        by definition here, and with it the slack-minimising "stop" accelerated the robot to
        0.9 m/s into the group (eval seed 0); a stop is what the robot can always do.
        """
        self._waypoints[:] = prob.state0[:2]
        self._v_ref[:] = 0.0
        hold = dataclasses.replace(
            prob, terminal_target=prob.state0[:2].copy(), stop=True, ped_pos=self._no_peds, ped_vel=self._no_peds
        )
        return self.mpc.solve(hold)

    # ------------------------------------------------------------ references
    def _references(self, mode: StepMode, state0: np.ndarray, t_td: float) -> None:
        """Waypoints and touchdown-velocity references for touchdowns 1..N (paper eq. (6))."""
        wp, lim = self._waypoints, self.limits
        p0 = state0[:2]
        goal = self.goal
        if mode is StepMode.STOP:
            wp[:] = goal
            self._v_ref[:] = 0.0
            return
        if mode is StepMode.TRACK_PATH:
            self._path_waypoints(t_td, p0)
        else:  # straight walk to the goal at the fallback speed
            to_goal = goal - p0
            d = float(np.linalg.norm(to_goal))
            speed = min(self.config.service.fallback_speed_mps, self.config.service.max_reference_speed_mps)
            along = np.minimum(self._k * self.T * speed, d)
            direction = to_goal / d if d > 1e-9 else np.zeros(2)
            wp[:] = p0 + along[:, None] * direction
        # mean speed between consecutive references -> touchdown velocity (LIP is slowest mid-step)
        seg = np.diff(np.vstack([p0, wp]), axis=0)
        mean_speed = np.sqrt((seg * seg).sum(axis=1)) / self.T
        np.clip(mean_speed * self.model.touchdown_to_mean_speed, 0.0, lim.v_sag_max_mps, out=self._v_ref)

    def _path_waypoints(self, t_td: float, p0: np.ndarray) -> None:
        """Follow the path's route from where the plan starts, at the path's speed (floored, capped).

        The path is followed as a route (arc length from the projection of the plan start onto it),
        not tracked in time: the planner is a pedestrian predictor conditioned on the robot's own
        history, so after the robot slowed down (yielding to a crossing pedestrian) its paths
        slow down too, down to a few cm/s (replayed: 0.7 -> 0.05 m/s in 3 s), and time-stamped
        waypoints then lie behind the plan start: the robot backs up, then lurches forward, and
        freezes. So the route comes from the path, the speed from the path's own speed at the
        touchdown times, kept within [service.min_reference_speed_mps, max_reference_speed_mps]:
        safety around people is the barrier's job, not a crawl. Past its end the route continues
        straight to the goal, and the references never pass the goal.
        """
        path = self.path
        assert path is not None
        cfg = self.config.service
        xy = path.xy_m
        k = len(xy)
        # the route: the path's start (the robot at the stamp, one segment before the first
        # waypoint), its waypoints up to where it comes closest to the goal, the goal
        origin = 2.0 * xy[0] - xy[1] if k > 1 else xy[0]
        pts = np.vstack([origin, xy])
        j, u_goal, _ = _closest_on_polyline(pts, self.goal)
        pts = np.vstack([pts[: j + 1], pts[j] + u_goal * (pts[j + 1] - pts[j]), self.goal])
        seg = np.diff(pts, axis=0)
        seg_len = np.sqrt((seg * seg).sum(axis=1))
        s_at = np.concatenate([[0.0], np.cumsum(seg_len)])
        i, u, _ = _closest_on_polyline(pts, p0)  # where the plan starts along the route
        s0 = s_at[i] + u * seg_len[i]
        # the path's speed at each touchdown (per-segment speeds at the segments' mid times)
        t_mid = path.stamp_s + path.dt_s * (np.arange(k) + 0.5)
        path_seg = np.diff(np.vstack([origin, xy]), axis=0)
        speed = np.sqrt((path_seg * path_seg).sum(axis=1)) / path.dt_s
        t_q = t_td + self.T * (self._k - 0.5)
        v = np.interp(t_q, t_mid, speed)
        np.clip(v, cfg.min_reference_speed_mps, cfg.max_reference_speed_mps, out=v)
        s_q = np.minimum(s0 + np.cumsum(v) * self.T, s_at[-1])
        wp = self._waypoints
        wp[:, 0] = np.interp(s_q, s_at, pts[:, 0])
        wp[:, 1] = np.interp(s_q, s_at, pts[:, 1])

    def _terminal_target(self, state0: np.ndarray, mode: StepMode) -> np.ndarray:
        """Goal of paper eq. (7), pulled within the horizon's reach so it cannot swamp tracking."""
        goal = self.goal
        if mode is StepMode.STOP:
            return goal
        to_goal = goal - state0[:2]
        d = float(np.linalg.norm(to_goal))
        reach = self.N * self.T * self.limits.v_sag_max_mps
        return goal if d <= reach else state0[:2] + to_goal * (reach / d)

    def _crowd_at(self, t_s: float) -> tuple[np.ndarray, np.ndarray]:
        """Pedestrians at time ``t_s`` (constant-velocity extrapolation from the last crowd message)."""
        if self.crowd is None or len(self.crowd.pos_m) == 0:
            return self._no_peds, self._no_peds
        dt = t_s - self.crowd.stamp_s
        return self.crowd.pos_m + dt * self.crowd.vel_mps, self.crowd.vel_mps

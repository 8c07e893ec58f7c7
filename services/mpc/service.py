"""The step-planner service: LIP MPC re-planned every step and at 10 Hz in between.

Ports:
  in:  ``gait/status`` (WBC, 100 Hz: CoM, heading, phase, step index -> drives re-planning),
       ``plan/path`` (planner), ``crowd/state`` (sim), ``plan/goal``
  out: ``plan/step`` (StepCommand for the next touchdown + the planned horizon)
Timing is simulation time from the messages, so the same logic holds in real-time
and lockstep runs. The QP solve runs on the service thread (woken by each gait
status), never on Zenoh's receive thread.

Failure behaviour: no fresh path -> walk toward the goal with the barrier on
(MpcCore goal_fallback); goal reached -> STOP; no gait status for
``gait_timeout_s`` -> nothing is published (the WBC then walks in place and stands);
simulation time going backwards consistently (3 gait statuses in a row: a restarted sim) ->
the plan state is reset and the goal taken again; a single status out of line is ignored.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from services.mpc.config import MpcConfig
from services.mpc.core import CrowdInput, MpcCore, PathInput, RobotStepState, StepCommandOut, StepMode
from shared import msgs, topics
from shared.limits import load_limits
from shared.lockstep import Schedule
from shared.ordering import JUMP, OUT_OF_ORDER, RESTART, OrderedStream
from shared.service import NO_OUTPUT, Inputs, Output, Ports, Service
from shared.transport import Bus

DEFAULT_CONFIG = Path(__file__).with_name("config.toml")
GAIT_TIMEOUT_S = 0.5
#: gait-status sim time: a step back, or a jump of more than this, needs 3 statuses in a row that
#: continue it (a restarted sim; one forged status must not reset the plan)
SIM_TIME_MAX_JUMP_S = 5.0
SIM_TIME_EVIDENCE = 3
#: lockstep: gait status -> step command, in 1 ms ticks: the real-time p50 of that hop, 8.5 ms
#: (`./stack demo` on head_on, then `./stack latency --mcap ... --end-time stamp`, chain gait->step)
LOCKSTEP_LATENCY_TICKS = 9

_MODE = {
    StepMode.TRACK_PATH: msgs.StepMode.STEP_TRACK_PATH,
    StepMode.GOAL_FALLBACK: msgs.StepMode.STEP_GOAL_FALLBACK,
    StepMode.STOP: msgs.StepMode.STEP_STOP,
}


def step_state_from_gait(g: msgs.GaitStatus) -> RobotStepState | None:
    """The MPC's planar state from the WBC's gait status (None if the message is incomplete)."""
    if len(g.com_position_m) != 3 or len(g.com_velocity_mps) != 3 or len(g.stance_foot_position_m) != 3:
        return None
    c, s = math.cos(g.heading_rad), math.sin(g.heading_rad)
    vx, vy = g.com_velocity_mps[0], g.com_velocity_mps[1]
    dx = g.com_position_m[0] - g.stance_foot_position_m[0]
    dy = g.com_position_m[1] - g.stance_foot_position_m[1]
    walking = g.mode == msgs.GaitMode.GAIT_WALK
    committed = None
    if walking and len(g.swing_foot_target_m) == 3:
        committed = (g.swing_foot_target_m[0], g.swing_foot_target_m[1])
    return RobotStepState(
        time_s=g.header.sim_time_s,
        x_m=g.com_position_m[0],
        y_m=g.com_position_m[1],
        heading_rad=g.heading_rad,
        v_sag_mps=vx * c + vy * s,
        step_phase=min(max(g.phase, 0.0), 1.0) if walking else 0.0,
        step_index=int(g.step_index),
        com_rel_stance_m=(dx * c + dy * s) if walking else 0.0,
        # the full planar state and the committed foothold: the MPC plans from the touchdown at
        # which its command acts (MpcCore._predict_committed)
        com_vel_xy=(vx, vy),
        stance_xy=(g.stance_foot_position_m[0], g.stance_foot_position_m[1]),
        committed_foot_xy=committed,
        standing=not walking,
    )


class MpcService(Service):
    name = "mpc"
    ports = Ports(
        inputs=(topics.GAIT, topics.PATH, topics.CROWD, topics.GOAL),
        outputs=(topics.STEP_COMMAND,),
        trigger=topics.GAIT,
        rate="every step + 10 Hz",
        # lockstep: on each gait status; its step command acts LOCKSTEP_LATENCY_TICKS later
        lockstep=Schedule(period_ticks=0, latency_ticks=LOCKSTEP_LATENCY_TICKS),
    )

    def __init__(self, bus: Bus | None, config: MpcConfig) -> None:
        super().__init__(bus, None, budget_s=0.003, nominal_period_s=1.0 / config.service.replan_rate_hz)
        self.config = config
        self.core = MpcCore(load_limits(), config)
        self._goal_key: tuple[int, float, float] | None = None
        self._path_hdr: msgs.Header | None = None
        self._step_msg = msgs.StepCommand()
        self._sim_time = OrderedStream(SIM_TIME_MAX_JUMP_S, SIM_TIME_EVIDENCE)
        self.last_output: StepCommandOut | None = None  # the last decision's full result

    def configure(self) -> None:
        self.input(topics.GAIT, validate=self._wake_on_gait, max_age_s=GAIT_TIMEOUT_S)
        self.input(topics.PATH, validate=self._valid_path)
        self.input(topics.CROWD, validate=msgs.crowd_is_consistent)
        self.input(topics.GOAL)
        self.output(topics.STEP_COMMAND)

    # -- validation on receive (False -> dropped and counted) --------------------
    def _wake_on_gait(self, g: msgs.GaitStatus) -> bool:
        if step_state_from_gait(g) is None:
            return False
        self.wake()
        return True

    @staticmethod
    def _valid_path(p: msgs.Path) -> bool:
        return 0 < len(p.x_m) == len(p.y_m) and p.dt_s > 0

    # -- the decision -------------------------------------------------------------
    def update(self, inputs: Inputs, t_s: float) -> Sequence[Output]:
        """One planning decision: a StepCommand when one is due (pure; tests call it directly).
        No fresh gait status (``GAIT_TIMEOUT_S``) or no goal: nothing."""
        g = inputs.get(topics.GAIT)
        state = step_state_from_gait(g) if g is not None else None
        if state is None:
            return NO_OUTPUT
        verdict = self._sim_time.check(state.time_s)
        if verdict == RESTART:  # a consistent run of gait statuses from behind: a new world
            self.core.reset()
            self._goal_key = None  # set the (latched) goal again
            self._path_hdr = None
            self.counters.inc("sim_restarts")
        elif verdict in (OUT_OF_ORDER, JUMP):
            self.counters.inc("gait_time_refused")  # one status from another timeline: ignored
            return NO_OUTPUT
        self._sync_goal(inputs.get(topics.GOAL))
        if self.core.goal is None:
            self.counters.inc("no_goal")
            return NO_OUTPUT
        self._sync_inputs(inputs.get(topics.PATH), inputs.get(topics.CROWD))
        to_touchdown = (1.0 - state.step_phase) * self.core.T if not state.standing else math.inf
        if not self.core.due(state.time_s, state.step_index, to_touchdown):
            return NO_OUTPUT
        out = self.core.step(state)
        if out.infeasible:
            self.counters.inc("infeasible")
        if out.yielding:
            self.counters.inc("yielding")
        if out.solver_failed:
            self.counters.inc("solver_failed")
        self.last_output = out
        return (self._message(out, g),)

    def _sync_goal(self, goal: msgs.Goal | None) -> None:
        if goal is None:
            return
        key = (goal.goal_id, goal.x_m, goal.y_m)
        if key != self._goal_key:
            self._goal_key = key
            self.core.set_goal(goal.x_m, goal.y_m, goal.tolerance_m or None)

    def _sync_inputs(self, p: msgs.Path | None, c: msgs.CrowdState | None) -> None:
        if p is not None and p.header is not self._path_hdr:
            self._path_hdr = p.header
            xy = np.column_stack((np.asarray(p.x_m), np.asarray(p.y_m)))
            self.core.set_path(PathInput(stamp_s=p.header.sim_time_s, xy_m=xy, dt_s=p.dt_s))
        if c is not None:
            pos = np.column_stack((np.asarray(c.x_m), np.asarray(c.y_m))) if len(c.x_m) else np.zeros((0, 2))
            vel = np.column_stack((np.asarray(c.vx_mps), np.asarray(c.vy_mps))) if len(c.x_m) else np.zeros((0, 2))
            self.core.set_crowd(CrowdInput(stamp_s=c.header.sim_time_s, pos_m=pos, vel_mps=vel))

    def _message(self, out: StepCommandOut, gait: msgs.GaitStatus) -> Output:
        m = self._step_msg  # reused: the transport serialises it before the next decision
        m.mode = _MODE[out.mode]
        m.sagittal_velocity_mps = out.sagittal_velocity_mps
        m.heading_change_rad = out.heading_change_rad
        m.foot_x_m = out.foot_x_m
        m.for_step_index = out.for_step_index
        h = out.horizon
        m.horizon_x_m[:] = h[:, 0]
        m.horizon_y_m[:] = h[:, 1]
        m.horizon_heading_rad[:] = h[:, 2]
        m.horizon_velocity_mps[:] = h[:, 3]
        m.barrier_active = out.barrier_active
        m.infeasible = out.infeasible
        m.max_barrier_slack = out.max_barrier_slack_m
        m.solve_time_us = out.solve_time_us
        m.sqp_iterations = out.sqp_iterations
        m.pedestrians_considered = out.pedestrians_considered
        return Output(topics.STEP_COMMAND, m, cause=gait.header, plan=self._path_hdr, sim_time_s=gait.header.sim_time_s)

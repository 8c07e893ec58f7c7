"""The whole-body control service: one WalkingController tick per robot-state message.

Ports:
  in:  ``state/robot`` (1 kHz, drives the loop), ``plan/step`` (step commands from the MPC)
  out: ``cmd/joint`` (every state, ``for_tick`` = the state's tick, cause = the state's header,
       plan = the step command in force), ``gait/status`` (25 Hz and at every touchdown)
Rate: input-driven; the controller runs inline on Zenoh's receive thread (no hand-off).

Failure behaviour (docs/ARCHITECTURE.md): no fresh state -> no command (the sim's damping takes over);
no step command (or a STOP, or one older than ``step_command_timeout_s``) -> the controller
walks in place, then stands. Robot-state ticks going back consistently (3 in order), or the
sim's liveliness token coming back, mean a restarted sim (a new world): the controller resets
its gait and starts standing from that state. A single state off the tick line is refused.

Step command semantics (MPC -> controller):
- ``for_step_index`` k: the command is consumed at the start of step k (the controller applies its
  ``pending`` command there). A command that arrives when step k has already started is late: it is
  dropped and counted (``step_command_late``); the MPC's re-plan at that touchdown replaces it.
- ``sagittal_velocity_mps`` is the MPC's touchdown (end-of-step) CoM velocity; the controller's
  ``set_step_command`` takes the average speed of a step (its ALIP scales the desired momentum by
  (lT/2)coth(lT/2)), so it is divided by that factor here.
- STOP: forwarded (decelerate, heading held) while the MPC still plans a speed above
  ``stop_forward_min_mps``, then nothing, so the controller walks in place and stands after its
  timeout. Forwarding nothing at once would demand a stop from full speed in one step.
The ALIP height comes from shared/limits.toml ``lip_com_height_m``, the MPC's LIP height.
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence

import numpy as np

import robot_model as rm
from services.wbc.config import WbcConfig
from services.wbc.controller import WalkingController
from services.wbc.estimator import EstimateError
from services.wbc.gait import GaitMode as CtrlMode
from services.wbc.rt_guard import RtGuard
from shared import msgs, topics
from shared.lockstep import Schedule
from shared.lowlevel import LowLevelLink
from shared.ordering import JUMP, OUT_OF_ORDER, RESTART, OrderedStream
from shared.service import Inputs, Output, Ports, Service
from shared.transport import Bus


def controller_command(
    cmd: msgs.StepCommand, step_count: int, speed_factor: float, stop_forward_min_mps: float
) -> tuple[str, tuple[float, float] | None]:
    """What a step command means for WalkingController.set_step_command (module docstring).

    Returns (counter name, (average speed, heading change) or None = forward nothing).
    ``step_count``: the controller's current step index; ``speed_factor``: its ALIP's
    (lT/2)coth(lT/2) (touchdown velocity / average speed).
    """
    if cmd.for_step_index <= step_count:
        # for a step that has already started (the controller consumed its command at the
        # touchdown): applying it now would shift it onto the step after
        return "step_command_late", None
    v_avg = cmd.sagittal_velocity_mps / speed_factor  # MPC end-of-step velocity -> step average
    if cmd.mode in (msgs.StepMode.STEP_TRACK_PATH, msgs.StepMode.STEP_GOAL_FALLBACK):
        return "step_commands_applied", (v_avg, cmd.heading_change_rad)
    if cmd.mode == msgs.StepMode.STEP_STOP and cmd.sagittal_velocity_mps > stop_forward_min_mps:
        return "stop_commands_applied", (v_avg, 0.0)  # decelerate straight on
    # STEP_STOP at rest / IDLE: nothing, so the controller walks in place and stands after its timeout
    return "step_commands_at_rest", None


#: admit_state's verdicts
ADMITTED, REJECTED_SHAPE, REJECTED_TICK, SKIPPED_STALE = "admitted", "rejected_shape", "rejected_tick", "skipped_stale"
#: robot-state ticks: a jump of more than 2 s of ticks, or any step back, needs 3 states in a row
#: that continue it (an outage of the WBC itself, or a restarted sim)
TICK_MAX_JUMP = 2000
TICK_EVIDENCE = 3
#: with the estimator, its error against ground truth is sampled every this many ticks (diagnostics)
_SCORE_EVERY = 10


class WbcService(Service):
    name = "wbc"
    ports = Ports(
        inputs=(topics.ROBOT_STATE, topics.STEP_COMMAND),
        outputs=(topics.JOINT_COMMAND, topics.GAIT),
        trigger=topics.ROBOT_STATE,
        rate="each state (1 kHz)",
        # every tick: it answers each state; a lockstep tick tells it which step command is in force
        lockstep=Schedule(period_ticks=1, latency_ticks=1),
    )

    def __init__(self, bus: Bus | None, config: WbcConfig, realtime: bool = False) -> None:
        super().__init__(
            bus, None, budget_s=config.service.budget_us * 1e-6, realtime=realtime, nominal_period_s=1e-3
        )  # states arrive at 1 kHz
        self.config = config
        self.controller = WalkingController(config.walking)
        self.controller.configure()
        self._link: LowLevelLink | None = None
        age = config.service.max_state_age_s
        self._max_state_age_ns = int(age * 1e9) if (realtime and age > 0) else 0
        self._guard = RtGuard(config.service.rt_guard) if self._max_state_age_ns else None
        nj = rm.NUM_JOINTS
        self._q = np.zeros(nj)
        self._dq = np.zeros(nj)
        self._pos = np.zeros(3)
        self._quat = np.zeros(4)
        self._linvel = np.zeros(3)
        self._angvel = np.zeros(3)
        self._fz = np.zeros(2)
        # walking.estimator.enabled: the controller reads the IMU and the encoders (step_sensors);
        # ground truth only scores the estimate (every _SCORE_EVERY ticks) and gives the start x, y
        self._estimating = config.walking.estimator.enabled
        self._force_touchdown = config.walking.gait.touchdown.mode == "force"
        self._imu_quat = np.zeros(4)
        self._imu_gyro = np.zeros(3)
        self._imu_acc = np.zeros(3)
        self._start_xy = np.zeros(2)
        self._restarted = True  # the controller starts standing: the estimate needs a start x, y
        self._score_tick = 0
        self.estimate_error = EstimateError()
        self._cmd = msgs.JointCommand()
        self._cmd.torque_nm.extend([0.0] * nj)
        self._gait = msgs.GaitStatus()
        # gait status is paced in simulation time so lockstep runs publish the same sequence
        self._gait_period_s = 1.0 / config.service.gait_status_rate_hz
        self._last_gait_t = -math.inf
        self._last_step_count = -1
        self._step_cmd: msgs.StepCommand | None = None
        self._step_cmd_arrival_ns = 0
        self._step_cmd_in_force_s = 0.0  # lockstep: the sim time the command took effect
        self._step_cmd_forwarded_seq = 0
        self._step_cmd_timeout_ns = int(config.service.step_command_timeout_s * 1e9)
        self._ticks = OrderedStream(TICK_MAX_JUMP, TICK_EVIDENCE)
        self._ticks_seen = False
        self._sim_gone = False
        self._sim_came_back = False  # set on the liveliness thread, acted on by the state thread
        self._inputs_now: dict = {}  # reused each tick: the 1 kHz path allocates nothing it can keep

    def configure(self) -> None:
        # the 1 kHz pair: over the low-level link to the sim, or over Zenoh like the rest
        self._link = LowLevelLink(self.bus, "sim", self.config.link) if self.config.link.enabled else None
        self.output(topics.JOINT_COMMAND, via=self._link)
        # telemetry from the real-time loop: put on the Bus's sender thread (never waits here)
        self.output(topics.GAIT, deferred=self.realtime_requested)
        if self.lockstep is None:
            self.bus.subscribe(topics.STEP_COMMAND, self._on_step_command)
        else:
            # lockstep: a step command acts from the tick the sim names, not from its arrival
            self.bus.subscribe(
                topics.STEP_COMMAND, self.lockstep.history(topics.STEP_COMMAND, self._valid_step_command)
            )
        (self._link or self.bus).subscribe(topics.ROBOT_STATE, self._on_state)
        # a restarted sim may re-send one tick until it is answered (no in-order evidence): its
        # liveliness token going and coming back is the evidence
        self.bus.watch_alive(self._on_sim_alive, pattern="sim")
        if self._link is not None:
            self._link.start_receiver()  # before Service.run promotes the process's threads

    # -- inputs (receive threads) -------------------------------------------------
    @staticmethod
    def _valid_step_command(cmd: msgs.StepCommand) -> bool:
        # out of any physical range: dropped and counted as rejected
        return abs(cmd.heading_change_rad) <= math.pi and abs(cmd.sagittal_velocity_mps) <= 3.0

    def _on_step_command(self, cmd: msgs.StepCommand) -> bool:
        if not self._valid_step_command(cmd):
            return False
        self._step_cmd = cmd
        self._step_cmd_arrival_ns = time.monotonic_ns()
        return True

    def _on_state(self, state: msgs.RobotState) -> bool:
        """The trigger: admit the state, run ``update`` inline (no hand-off), publish."""
        t0 = time.monotonic_ns()
        verdict = self.admit_state(state, t0)
        if verdict != ADMITTED:
            return verdict == SKIPPED_STALE  # a stale state was valid, just too old to act on
        missed = self.stats.gap_missed(t0)
        inputs = self._inputs_now
        inputs[topics.ROBOT_STATE] = state
        cmd = self._step_cmd
        if self.lockstep is not None:
            old = (
                cmd is not None
                and state.header.sim_time_s - self._step_cmd_in_force_s > self._step_cmd_timeout_ns * 1e-9
            )
        else:
            old = cmd is not None and t0 - self._step_cmd_arrival_ns > self._step_cmd_timeout_ns
        if old:
            if cmd.header.seq != self._step_cmd_forwarded_seq:
                self.counters.inc("step_command_stale")
                self._step_cmd_forwarded_seq = cmd.header.seq
            cmd = None
        if cmd is None:
            inputs.pop(topics.STEP_COMMAND, None)
        else:
            inputs[topics.STEP_COMMAND] = cmd
        outs = self.update(inputs, state.header.sim_time_s)
        if self.lockstep is not None:
            # the gait status first, and its seq in the command: the sim triggers the MPC on it
            self.publish(outs[1:])
            self._cmd.gait_seq = outs[1].msg.header.seq if len(outs) > 1 else 0
            outs = outs[:1]
        self.publish(outs)
        self.stats.record(t0, time.monotonic_ns(), missed=missed)
        return True

    # -- lockstep ---------------------------------------------------------------------
    def lockstep_ready(self) -> bool:
        return self._link is None or self._link.connected

    def lockstep_decide(self, tick: msgs.LockstepTick, inputs: dict) -> Sequence[Output]:
        """The sim names the step command in force from this tick on (before it sends the tick's
        state): it is taken as if it had just arrived."""
        cmd = inputs.get(topics.STEP_COMMAND.key)
        if cmd is not None:
            self._step_cmd = cmd
            self._step_cmd_in_force_s = tick.header.sim_time_s
        return ()

    def admit_state(self, state: msgs.RobotState, now_ns: int) -> str:
        """Whether a received state is acted on: ``ADMITTED``, ``REJECTED_SHAPE`` (counted drop)
        ``REJECTED_TICK`` (a tick from another timeline, counted) or ``SKIPPED_STALE`` (real time
        only: older than ``max_state_age_s``, counted; it feeds the real-time guard). Ticks going
        back consistently are a restarted sim: the gait resets."""
        nj = rm.NUM_JOINTS
        # what this configuration reads: the IMU with the estimator, ground truth without it, the
        # sole forces for the "force" touchdown rule only
        if self._estimating:
            base_ok = (
                len(state.imu_quat_wxyz) == 4
                and len(state.imu_gyro_radps) == 3
                and len(state.imu_linear_accel_mps2) == 3
            )
        else:
            base_ok = (
                len(state.gt_base_position_m) == 3
                and len(state.gt_base_quat_wxyz) == 4
                and len(state.gt_base_linvel_world_mps) == 3
                and len(state.gt_base_angvel_body_radps) == 3
            )
        forces_ok = not self._force_touchdown or (
            len(state.left_foot_force_n) == 3 and len(state.right_foot_force_n) == 3
        )
        if len(state.joint_position_rad) != nj or len(state.joint_velocity_radps) != nj or not (base_ok and forces_ok):
            self.counters.inc("state_bad_shape")
            return REJECTED_SHAPE
        if self._sim_came_back:  # the sim's liveliness went and came back: a new process
            self._sim_came_back = False
            self._ticks.reset()
            if self._ticks_seen:
                self._on_sim_restart()
        verdict = self._ticks.check(state.tick)
        self._ticks_seen = True
        if verdict == RESTART:
            self._on_sim_restart()  # a consistent run of ticks from behind: a new world
        elif verdict in (OUT_OF_ORDER, JUMP):
            # one state from another timeline (forged, or a stray old one) is not acted on: a
            # restart needs TICK_EVIDENCE states that continue each other (shared/ordering.py)
            self.counters.inc("state_tick_refused")
            return REJECTED_TICK
        # DUPLICATE: the sim re-sends its state until it has a command (lockstep, first tick)
        if self._max_state_age_ns:
            stale = now_ns - state.header.stamp_ns > self._max_state_age_ns
            change = self._guard.observe(now_ns, stale)
            if change:
                self._on_guard_change(change, state.header.sim_time_s)
            if stale:
                self.counters.inc("state_stale_skipped")
                return SKIPPED_STALE
        return ADMITTED

    # -- the decision -------------------------------------------------------------
    def update(self, inputs: Inputs, t_s: float) -> Sequence[Output]:
        """One controller tick on an admitted state: the joint command for its tick, plus the gait
        status when due (25 Hz in sim time, and at every touchdown). ``plan/step`` is present
        only while the newest step command is fresh; a new one is forwarded once."""
        t0 = time.monotonic_ns()  # telemetry only (the gait status's compute time)
        state = inputs[topics.ROBOT_STATE]
        # list() first: upb hands a repeated field to numpy element by element (6 us for 20
        # values here, 4 us via a list); this runs 1000 times a second
        self._q[:] = list(state.joint_position_rad)
        self._dq[:] = list(state.joint_velocity_radps)
        if self._force_touchdown:
            self._fz[0] = state.left_foot_force_n[2]
            self._fz[1] = state.right_foot_force_n[2]
        step_cmd = inputs.get(topics.STEP_COMMAND)
        if step_cmd is not None:
            self._step_cmd = step_cmd  # the command in force (the receive hook set it already live)
            self._forward_step_command(step_cmd)
        if self._estimating:
            tau = self._step_estimating(state, t_s)
        else:
            self._pos[:] = list(state.gt_base_position_m)
            self._quat[:] = list(state.gt_base_quat_wxyz)
            self._linvel[:] = list(state.gt_base_linvel_world_mps)
            self._angvel[:] = list(state.gt_base_angvel_body_radps)
            tau = self.controller.step(
                t_s, self._q, self._dq, self._pos, self._quat, self._linvel, self._angvel, self._fz
            )
        cmd = self._cmd
        cmd.torque_nm[:] = tau.tolist()  # 2 us; assigning the ndarray converts element by element (5 us)
        cmd.for_tick = state.tick
        plan = self._step_cmd.header if self._step_cmd else None
        out = Output(topics.JOINT_COMMAND, cmd, cause=state.header, plan=plan, sim_time_s=t_s)
        gait = self._gait_status(t_s, state, (time.monotonic_ns() - t0) / 1e3)
        return (out,) if gait is None else (out, gait)

    def _step_estimating(self, state: msgs.RobotState, t_s: float) -> np.ndarray:
        """The controller on the estimator (IMU + encoders); ground truth, where the message has
        it, gives the start x, y after a (re)start and scores the estimate."""
        self._imu_quat[:] = list(state.imu_quat_wxyz)
        self._imu_gyro[:] = list(state.imu_gyro_radps)
        self._imu_acc[:] = list(state.imu_linear_accel_mps2)
        has_gt = len(state.gt_base_position_m) == 3
        if self._restarted:
            # a localisation's fix: leg odometry only knows where it started (0, 0 without one)
            self._start_xy[:] = list(state.gt_base_position_m)[:2] if has_gt else (0.0, 0.0)
            self._restarted = False
        tau = self.controller.step_sensors(
            t_s, self._q, self._dq, self._imu_quat, self._imu_gyro, self._imu_acc,
            self._fz if self._force_touchdown else None, self._start_xy,
        )  # fmt: skip
        self._score_tick += 1
        if self._score_tick >= _SCORE_EVERY and has_gt and len(state.gt_base_quat_wxyz) == 4:
            self._score_tick = 0
            est = self.controller.estimator
            self.estimate_error.add(
                est.base_linvel_world.tolist(),
                list(state.gt_base_linvel_world_mps),
                est.base_quat_wxyz.tolist(),
                list(state.gt_base_quat_wxyz),
            )
        return tau

    def _on_sim_alive(self, _service: str, alive: bool) -> None:
        if not alive:
            self._sim_gone = True
        elif self._sim_gone:
            self._sim_gone = False
            self._sim_came_back = True

    def _on_guard_change(self, change: int, sim_time_s: float) -> None:
        g = self._guard
        if change > 0:
            self.counters.inc("rt_trips")
            self.state = "degraded"
            self.controller.request_stand(self.config.service.rt_stand_after_s)
            text = f"real time lost ({g.last_reason} in {g.config.window_s:.1f} s): holding step commands, standing"
        else:
            self.state = "active"
            self.controller.resume()
            text = f"real time back ({g.config.recover_windows} good windows): step commands flow again"
        self.emit_event(msgs.EventType.EVENT_MODE_CHANGE, text, float(change > 0), sim_time_s=sim_time_s)

    def _on_sim_restart(self) -> None:
        # the old gait (phase, stance foot, pending command) belongs to a world that is gone
        self.controller.reset()
        self._restarted = True
        self._step_cmd = None
        self._last_gait_t = -math.inf
        self._last_step_count = -1
        self.counters.inc("sim_restarts")

    def _forward_step_command(self, cmd: msgs.StepCommand) -> None:
        if cmd.header.seq == self._step_cmd_forwarded_seq:
            return
        self._step_cmd_forwarded_seq = cmd.header.seq
        if self._guard is not None and self._guard.degraded:
            # the loop is losing real time: walk in place, then stand (rt_guard.py)
            self.counters.inc("step_command_held_rt")
            return
        outcome, command = controller_command(
            cmd,
            self.controller.gait.step_count,
            self.controller.alip.speed_factor,
            self.config.service.stop_forward_min_mps,
        )
        self.counters.inc(outcome)
        if command is not None:
            self.controller.set_step_command(*command)

    def _gait_status(self, t_s: float, state: msgs.RobotState, compute_us: float) -> Output | None:
        st = self.controller.status
        stepped = st.step_count != self._last_step_count
        if not stepped and t_s - self._last_gait_t < self._gait_period_s - 1e-9:
            return None
        self._last_step_count = st.step_count
        self._last_gait_t = t_s
        dyn = self.controller.dyn
        g = self._gait
        walking = st.mode == int(CtrlMode.WALK)
        g.mode = msgs.GaitMode.GAIT_WALK if walking else msgs.GaitMode.GAIT_STAND
        if st.stance_foot == 0:
            g.stance_foot = msgs.Foot.FOOT_LEFT
        elif st.stance_foot == 1:
            g.stance_foot = msgs.Foot.FOOT_RIGHT
        else:
            g.stance_foot = msgs.Foot.FOOT_BOTH
        g.phase = st.phase
        g.step_index = st.step_count
        stance = dyn.foot_pos[st.stance_foot] if st.stance_foot in (0, 1) else dyn.foot_pos.mean(axis=0)
        g.stance_foot_position_m[:] = stance
        g.swing_foot_target_m[:] = (st.swing_target_x, st.swing_target_y, 0.0)
        g.com_position_m[:] = dyn.com
        g.com_velocity_mps[:] = dyn.com_vel
        g.heading_rad = st.heading_des_rad
        cmd = self._step_cmd
        g.commanded_velocity_mps = cmd.sagittal_velocity_mps if cmd else 0.0
        g.commanded_heading_change_rad = cmd.heading_change_rad if cmd else 0.0
        g.torque_saturation = st.saturated_joints / rm.NUM_JOINTS
        g.compute_time_us = compute_us
        return Output(topics.GAIT, g, cause=state.header, sim_time_s=t_s)

    def extra_counters(self) -> dict[str, int]:
        st = self.controller.status
        out = {
            "law_failures": st.qp_failures,
            "law_fallbacks": st.law_fallbacks,
            "turn_clamps": st.turn_clamps,
            "speed_clamps": st.speed_clamps,
            "steps_without_command": st.steps_without_command,
            "steps": st.step_count,
            "saturated_joints": st.saturated_joints,
        }
        if self._estimating:
            out.update(self.controller.estimator.counters())
            out.update(self.estimate_error.counters())
        if self._link is not None:
            out.update(self._link.counters_snapshot())
        if self._guard is not None:
            out["rt_degraded"] = int(self._guard.degraded)
            out["rt_degraded_windows"] = self._guard.degraded_windows
        return out

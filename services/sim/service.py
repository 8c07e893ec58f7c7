"""SimService: SimCore on the bus, paced by the wall clock (real time) or by the controller (lockstep).

Ports (keys below the robot namespace, shared/topics.py):
  subscribes  cmd/joint    JointCommand   torques for the next tick (``for_tick`` = state tick answered)
  publishes   state/robot  RobotState     every tick (1 kHz)
              state/pose   BasePose       25 Hz (ground truth)
              crowd/state  CrowdState     10 Hz
              viz/scene    SceneUpdate    10 Hz (Foxglove: pedestrian cylinders, robot, goal)
              events/sim   Event          fall, robot-pedestrian collision, damping on/off, goal, ...
              diag/sim     Diagnostics    1 Hz (loop figures, drop and command counters)

Real time: ``FixedRateLoop`` at the control rate. Each tick takes the newest command received
since the previous tick (the receive callback only stores a reference), steps and publishes. No
new command = a counted miss, the last command is held; 20 ms without one = damping.

``--realtime``: the loop thread asks for SCHED_FIFO (shared.loop.try_realtime) and then gives
the process's other threads (Zenoh's) SCHED_FIFO at 40 (the loop has 50), see promote_other_threads: on
this busy 2-vCPU machine the loop missed 0.46 % of its deadlines without it (60 s, load 7.5)
and 0.013-0.022 % with it (20-60 s, load 3.4-6.4).

Lockstep (deterministic, shared/lockstep.py): the sim is the clock and the scheduler of every
participant (``lockstep.participants``). It starts tick 0 once each has joined; the WBC answers
every state (the command for tick k drives the physics from k to k+1, inline in the command
callback, so no thread wake-up sits on the round trip); the planning layers get a
``LockstepTick`` when they are due, naming the input messages in force, and answer with a
``LockstepDone``. The state of tick j goes out only when every answer that takes effect by j is
in. A participant silent for ``lockstep.max_wait_s`` (wall clock) stops the sim with an error
naming it: nothing free-runs, so the wall clock never changes what an episode computes. The
episode ends at a tick of its own (``max_sim_time_s``, ``lockstep.stop_after_goal_s``,
``lockstep.stop_on_fall``), so the same seed and config give the same log.
"""

from __future__ import annotations

import collections
import threading
import time

import robot_model as rm
from services.sim.config import SimConfig
from services.sim.core import SimCore
from services.sim.render import FrameRecorder, render_with_fallback
from services.sim.viz import SceneBuilder
from shared import msgs, topics
from shared.lockstep import Coordinator, LockstepError, Member, tick_message
from shared.loop import LatencyWindow, promote_other_threads
from shared.lowlevel import LowLevelLink
from shared.service import Ports, Service
from shared.transport import Bus

# Tick phases of the decimated work (crowd model at phase 0, pose at half its period), so no two
# heavy extras share a tick.
CROWD_PUBLISH_PHASE = 35
SCENE_PUBLISH_PHASE = 75
THREAD_PRIORITY_BELOW_LOOP = 40  # shared.loop.try_realtime gives the loop thread 50
COMMAND_QUEUE_DEPTH = 64  # lockstep over Zenoh: commands waiting for the serve thread


def _names(waits: list[tuple[str, int]]) -> str:
    return ", ".join(f"{name} (tick {tick})" for name, tick in waits) or "nobody"


def _every(rate_hz: float, control_rate_hz: float) -> int:
    return max(1, round(control_rate_hz / rate_hz))


class SimService(Service):
    name = "sim"
    ports = Ports(
        inputs=(topics.JOINT_COMMAND,),
        outputs=(topics.ROBOT_STATE, topics.BASE_POSE, topics.CROWD, topics.SCENE),
        rate="1 kHz physics and state (lockstep: the clock and scheduler of every participant)",
    )

    def __init__(self, bus: Bus, config: SimConfig | None = None, *, realtime: bool = False) -> None:
        self.config = config or SimConfig()
        self.lockstep_mode = self.config.mode == "lockstep"
        rate = self.config.physics.control_rate_hz
        # lockstep is input-driven (one tick per command), and a tick is still 1 ms
        super().__init__(bus, None if self.lockstep_mode else rate, realtime=realtime, nominal_period_s=1.0 / rate)
        self._lock = threading.RLock()  # lockstep: stop() and _fail() run with it held
        self.cmd_latency = LatencyWindow("state->cmd")
        self.latencies.append(self.cmd_latency)
        self._latest: msgs.JointCommand | None = None
        self._rx_count = 0
        self._applied_rx = 0
        self._cause = None
        self._cond = threading.Condition(self._lock)
        self._members: dict[str, Member] = {}  # lockstep: who joined
        self._coord: Coordinator | None = None  # lockstep: set at tick 0
        self._tick_pubs: dict[str, object] = {}
        self._every_tick: list[Member] = []
        #: lockstep over Zenoh: commands for the serve thread, in arrival order (bounded: a flood
        #: of forged commands is dropped and counted, the WBC sends one per state)
        self._queued: collections.deque[msgs.JointCommand] = collections.deque()
        self._last_advance_ns = 0
        self._goal_tick: int | None = None
        #: why lockstep stopped the sim early (a participant that never answered), "" otherwise
        self.lockstep_error = ""
        self.stale_commands = 0
        self.late_commands = 0
        self.promoted_threads = 0
        self._link: LowLevelLink | None = None

    # ------------------------------------------------------------------ configure
    def configure(self) -> None:
        cfg = self.config
        core = self.core = SimCore(cfg)
        rate = cfg.physics.control_rate_hz
        self._pose_every = _every(cfg.pose_rate_hz, rate)
        self._pose_phase = self._pose_every // 2  # the crowd model runs at phase 0
        self._crowd_every = _every(cfg.crowd.publish_rate_hz, rate)
        self._crowd_phase = CROWD_PUBLISH_PHASE % self._crowd_every
        self._scene_phase = SCENE_PUBLISH_PHASE % self._crowd_every
        self._max_ticks = round(cfg.max_sim_time_s * rate) if cfg.max_sim_time_s > 0 else 0
        # the 1 kHz pair: over the low-level link to the WBC, or over Zenoh like the rest
        if cfg.link.enabled:
            self._link = LowLevelLink(self.bus, "wbc", cfg.link)
        ports = self._link or self.bus
        self._state_pub = ports.publisher(topics.ROBOT_STATE)
        # telemetry from the real-time loop: put on the Bus's sender thread (never waits here)
        rt = self.realtime_requested
        self._pose_pub = self.bus.publisher(topics.BASE_POSE, deferred=rt)
        self._crowd_pub = self.bus.publisher(topics.CROWD, deferred=rt)
        self._scene_pub = self.bus.publisher(topics.SCENE, deferred=rt)
        self._state = msgs.RobotState()
        self._pose = msgs.BasePose()
        self._crowd = msgs.CrowdState()
        goal = core.scenario.robot.goal_m if core.goal_enabled else None
        self._scene = SceneBuilder(core.robot_radius_m, goal)
        r = cfg.render
        self._recorder = (
            FrameRecorder(core.model, core.control_dt_s, r.fps, r.max_seconds)
            if (r.frames_path or r.video_path)
            else None
        )
        if self._recorder is not None:
            self._recorder.capture(0, core.data)
        callback = self._on_command_lockstep if self.lockstep_mode else self._on_command_realtime
        ports.subscribe(topics.JOINT_COMMAND, callback)
        if self.lockstep_mode:
            for name in cfg.lockstep.participants:
                self._tick_pubs[name] = self.bus.publisher(topics.lockstep_tick(name))
                self.bus.subscribe(topics.lockstep_join(name), self._on_join)
                self.bus.subscribe(topics.lockstep_done(name), self._on_done)
            if self._link is not None:
                self._link.start_receiver()  # lockstep advances inline on the receive thread

    # ------------------------------------------------------------------ real time
    def _on_command_realtime(self, cmd: msgs.JointCommand) -> bool:
        if len(cmd.torque_nm) != rm.NUM_JOINTS:
            self.core.rejected_length += 1
            return False
        if cmd.header.cause_stamp_ns:
            # state published -> its command here: the closed loop as the robot sees it (arrival
            # time: a polled link reports the kernel's receive stamp, not the tick that read it)
            arrival = self._link.arrival_ns if self._link is not None else time.monotonic_ns()
            self.cmd_latency.record(arrival - cmd.header.cause_stamp_ns)
        self._latest = cmd  # reference store (atomic under the GIL); the tick picks it up
        self._rx_count += 1
        return True

    def step(self, tick: int, t_s: float) -> None:
        if tick == 0 and self.realtime_granted:
            # The loop thread got SCHED_FIFO just before the loop started (Service.run).
            self.promoted_threads = promote_other_threads(THREAD_PRIORITY_BELOW_LOOP)
        core = self.core
        if self._link is not None:
            self._link.poll()  # what arrived since the last tick; no receive thread in real time
        rx = self._rx_count  # read the count first: the command read next is at least that new
        if rx != self._applied_rx:
            self._applied_rx = rx
            cmd = self._latest
            if cmd is not None and core.apply_command(cmd.torque_nm):
                self._cause = cmd.header
                if cmd.for_tick < core.tick:
                    self.late_commands += 1  # answers an older state: its own tick already missed it
        if not core.has_command and self.config.command.hold_until_first_command:
            self._publish_state()  # frozen until the controller is there
            return
        core.step_physics()
        self._publish_tick()

    # ------------------------------------------------------------------ lockstep
    def _on_join(self, j: msgs.LockstepJoin) -> bool:
        if j.participant != j.header.source or j.participant not in self._tick_pubs:
            return False  # only a configured participant, under its own name
        with self._cond:
            if self._coord is None:
                self._members[j.participant] = Member.from_join(j)
                self._cond.notify_all()
        return True

    def _on_done(self, d: msgs.LockstepDone) -> bool:
        name = d.header.source
        with self._cond:
            if self._coord is None or name not in self._coord.members:
                return False
            if d.error:
                self._fail(f"{name}: {d.error}")
                return True
            try:
                self._coord.done(name, d.tick, [(o.topic, o.source, o.seq) for o in d.outputs])
            except LockstepError as exc:
                self._fail(str(exc))
                return False
            self._cond.notify_all()
        return True

    def stop(self) -> None:
        super().stop()
        with self._cond:
            self._cond.notify_all()  # a lockstep wait sees the stop at once

    def _fail(self, why: str) -> None:
        """Stop the episode: a participant is missing or broke the protocol (caller holds the lock)."""
        if self.lockstep_error:
            return
        self.lockstep_error = why
        self.state = "error"
        self.counters.inc("lockstep_errors")
        self.emit_event(msgs.EventType.EVENT_FAULT, f"lockstep stopped: {why}", sim_time_s=self.core.time_s)
        self._cond.notify_all()
        self.stop()

    def _wait(self, done, what) -> bool:
        """Wait (lock held, released while waiting) until ``done()``; False when the episode stops
        instead: a stop, or ``max_wait_s`` without progress (then the error names ``what()``)."""
        if done():
            return True  # the common case, every tick: no clock read
        limit = self.config.lockstep.max_wait_s
        deadline = time.monotonic() + limit if limit > 0 else None
        while not done():
            if self.stopping:
                return False
            left = None if deadline is None else deadline - time.monotonic()
            if left is not None and left <= 0:
                self._fail(f"no answer within {limit:g} s from {what()}")
                return False
            self._cond.wait(left)
        return True

    def serve(self) -> None:
        if not self.lockstep_mode:
            return super().serve()
        self._start_lockstep()
        # Over the low-level link the controller's answers drive the ticks inline on the link's
        # receive thread. Over Zenoh this thread takes them: a tick may wait for a planning
        # answer, and waiting on Zenoh's receive thread would hold up that very answer. Either
        # way a controller silent for max_wait_s is an error naming it, never a free run.
        limit = self.config.lockstep.max_wait_s
        with self._cond:
            while not self.stopping:
                if self._queued:
                    self._take_command(self._queued.popleft())
                    continue
                self._cond.wait(limit if limit > 0 else None)
                if self.stopping or limit <= 0 or self._queued:
                    continue
                if time.monotonic_ns() - self._last_advance_ns > limit * 1e9 and not self._coord.outstanding():
                    self._fail(f"{self._every_tick[0].name} did not answer tick {self.core.tick}")

    def _start_lockstep(self) -> None:
        """Tick 0: once every participant has joined (and the link is up), publish the first state
        and the ticks due at 0."""
        want = self.config.lockstep.participants
        with self._cond:
            ok = self._wait(
                lambda: set(self._members) >= set(want) and (self._link is None or self._link.connected),
                lambda: "joins of " + ", ".join(sorted(set(want) - set(self._members)) or ["(link not up)"]),
            )
            if not ok:
                return
            self._coord = Coordinator({n: self._members[n] for n in want})
            self._every_tick = [m for m in self._coord.members.values() if m.every_tick]
            if [m.name for m in self._every_tick] != ["wbc"]:
                self._fail(f"the WBC, and only it, answers every tick (got {[m.name for m in self._every_tick]})")
                return
            self.emit_event(msgs.EventType.EVENT_INFO, f"lockstep: {', '.join(want)} joined", sim_time_s=0.0)
            self._publish_state()
            self._trigger_due(self.core.tick)
            self._last_advance_ns = time.monotonic_ns()

    def _on_command_lockstep(self, cmd: msgs.JointCommand) -> bool:
        if len(cmd.torque_nm) != rm.NUM_JOINTS:
            self.core.rejected_length += 1
            return False
        if cmd.header.cause_stamp_ns:
            self.cmd_latency.record(time.monotonic_ns() - cmd.header.cause_stamp_ns)
        with self._cond:
            if self._link is None:
                # Zenoh's receive thread: hand over to the serve thread (a tick may wait there)
                if len(self._queued) >= COMMAND_QUEUE_DEPTH:
                    self.counters.inc("lockstep_commands_dropped")
                    return False
                self._queued.append(cmd)
                self._cond.notify_all()
                return True
            return self._take_command(cmd)

    def _take_command(self, cmd: msgs.JointCommand) -> bool:
        """The WBC's command for tick k (lock held): apply it, trigger the MPC on the gait status
        it names, advance to k+1."""
        coord = self._coord
        if self.stopping or coord is None:
            return True
        if cmd.for_tick != self.core.tick:
            self.stale_commands += 1  # answers a state we already moved past
            return True
        if not self.core.apply_command(cmd.torque_nm):
            return False
        self._cause = cmd.header
        if cmd.gait_seq:
            # the WBC published a gait status for this tick: it triggers the MPC here
            k = self.core.tick
            coord.published(topics.GAIT.key, cmd.header.source, cmd.gait_seq, k)
            for m in coord.triggered_by(topics.GAIT.key):
                self._send_tick(m, k, coord.marks(m, k))
        self._advance()
        return True

    def _send_tick(self, member: Member, tick: int, marks) -> None:
        self._coord.expect(member, tick)
        self._tick_pubs[member.name].publish(tick_message(tick, marks), sim_time_s=self.core.time_s)

    def _trigger_due(self, tick: int) -> None:
        coord = self._coord
        for m in coord.due_at(tick):
            self._send_tick(m, tick, coord.marks(m, tick))

    def _advance(self) -> None:
        """Tick k -> k+1 (lock held): physics, then wait for every answer in force by k+1, tell the
        WBC of a new step command, publish, trigger who is due."""
        t0 = time.monotonic_ns()
        core, coord = self.core, self._coord
        core.step_physics()
        j = core.tick
        if coord.blocked(j) and not self._wait(lambda: not coord.blocked(j), lambda: _names(coord.blocking(j))):
            return
        for m in self._every_tick:
            changed = coord.changed_inputs(m, j)
            if changed is not None:
                self._send_tick(m, j, changed)
                if not self._wait(lambda m=m: not coord.pending[m.name], lambda m=m: _names(coord.outstanding())):
                    return
        self._publish_tick()
        self._trigger_due(j)
        self._last_advance_ns = t1 = time.monotonic_ns()
        self.stats.record(t0, t1)
        self._check_end()

    def _check_end(self) -> None:
        """Lockstep ends at a tick of its own: the same one every run."""
        lc, core = self.config.lockstep, self.core
        if lc.stop_on_fall and core.fallen:
            self._end()
        if core.goal_reached and lc.stop_after_goal_s >= 0:
            if self._goal_tick is None:
                self._goal_tick = core.tick
            if core.tick - self._goal_tick >= round(lc.stop_after_goal_s * self.config.physics.control_rate_hz):
                self._end()

    def _end(self) -> None:
        """Stop; in lockstep only once every decision already asked for is answered, so what the
        participants published for the episode's ticks is all out (and the same every run)."""
        coord = self._coord
        if coord is not None and not self.stopping:
            self._wait(lambda: not coord.outstanding(), lambda: _names(coord.outstanding()))
        self.stop()

    # ------------------------------------------------------------------ publishing
    def _publish_state(self) -> None:
        core = self.core
        core.fill_state(self._state)
        self._state_pub.publish(self._state, cause=self._cause, sim_time_s=core.time_s)

    def _mark(self, topic, msg) -> None:
        """Lockstep: a sim output is in force from the tick it is published at."""
        if self._coord is not None:
            self._coord.published(topic.key, msg.header.source, msg.header.seq, self.core.tick)

    def _publish_tick(self) -> None:
        """State at once; then the crowd/checks; pose, crowd, scene decimated at staggered phases."""
        core = self.core
        tick = core.tick
        t = core.time_s
        self._publish_state()
        core.update_world()
        if tick % self._pose_every == self._pose_phase:
            core.fill_pose(self._pose)
            self._pose_pub.publish(self._pose, sim_time_s=t)
            self._mark(topics.BASE_POSE, self._pose)
        phase = tick % self._crowd_every
        if phase == self._crowd_phase:
            core.fill_crowd(self._crowd)
            self._crowd_pub.publish(self._crowd, sim_time_s=core.crowd_time_s)
            self._mark(topics.CROWD, self._crowd)
        elif phase == self._scene_phase:
            c = core.crowd
            self._scene_pub.publish(
                self._scene.update(core.crowd_time_s, core.base_position, c.pos, c.radius, c.active)
            )
        if core.events:
            for ev in core.pop_events():
                self.emit_event(ev.kind, ev.text, ev.value, ev.subject_id, sim_time_s=ev.sim_time_s)
            self.state = "degraded" if (core.damping_active or core.fallen) else "active"
        if self._recorder is not None:
            self._recorder.capture(tick, core.data)
        if self._max_ticks and tick >= self._max_ticks:
            self._end()

    # ------------------------------------------------------------------ diagnostics / shutdown
    def extra_counters(self) -> dict[str, int]:
        c = self.core
        return {
            "ticks": c.tick,
            "commands_applied": c.commands_applied,
            "commands_rejected_length": c.rejected_length,
            "commands_rejected_non_finite": c.rejected_non_finite,
            "commands_clamped": c.clamped_commands,
            "clamped_values": c.clamped_values,
            "missed_commands": c.missed_commands,
            "damping_ticks": c.damping_ticks,
            "emf_limited_ticks": c.emf_limited_ticks,  # torque-speed envelope cut a torque (hardware model)
            "damping_active": int(c.damping_active),
            "stale_commands": self.stale_commands,
            "late_commands": self.late_commands,
            "lockstep_ticks_sent": self._coord.ticks_sent if self._coord is not None else 0,
            "fifo_threads": self.promoted_threads,
            "collisions": c.collisions,
            "fallen": int(c.fallen),
            **(self._link.counters_snapshot() if self._link is not None else {}),
        }

    def on_shutdown(self) -> None:
        rec, r = self._recorder, self.config.render
        if rec is None:
            return
        frames = r.frames_path or (r.video_path.rsplit(".", 1)[0] + ".frames.npz")
        c = self.core
        goal = c.scenario.robot.goal_m if c.goal_enabled else None
        path = rec.save(frames, c.crowd.radius, self.config.crowd.pedestrians_collide, goal)
        if r.video_path:
            render_with_fallback(path, r.video_path)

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

Lockstep: the sim advances exactly one tick per JointCommand whose ``for_tick`` equals the
current tick, inline in the command callback on Zenoh's receive thread (command arrives ->
apply -> 2 mj_step -> publish the next state), so no thread wake-up sits on the round trip. A
watchdog thread republishes the waiting state until the first command arrives and, after that,
free-runs the sim (counted misses, then damping) if the controller stops answering for
``lockstep.max_wait_s``. Determinism: the same inputs give byte-identical RobotState content;
the header (publish stamps, sequence numbers, cause stamps) is wall-clock bookkeeping and is
excluded by definition (compare ``msg`` with ``header`` cleared).
"""

from __future__ import annotations

import threading
import time

import robot_model as rm
from services.sim.config import SimConfig
from services.sim.core import SimCore
from services.sim.render import FrameRecorder, render_with_fallback
from services.sim.viz import SceneBuilder
from shared import msgs, topics
from shared.loop import LatencyWindow, promote_other_threads
from shared.lowlevel import LowLevelLink
from shared.service import Ports, Service
from shared.transport import Bus

# Tick phases of the decimated work (crowd model at phase 0, pose at half its period), so no two
# heavy extras share a tick.
CROWD_PUBLISH_PHASE = 35
SCENE_PUBLISH_PHASE = 75
THREAD_PRIORITY_BELOW_LOOP = 40  # shared.loop.try_realtime gives the loop thread 50


def _every(rate_hz: float, control_rate_hz: float) -> int:
    return max(1, round(control_rate_hz / rate_hz))


class SimService(Service):
    name = "sim"
    ports = Ports(
        inputs=(topics.JOINT_COMMAND,),
        outputs=(topics.ROBOT_STATE, topics.BASE_POSE, topics.CROWD, topics.SCENE),
        rate="1 kHz physics and state (lockstep: one tick per command)",
    )

    def __init__(self, bus: Bus, config: SimConfig | None = None, *, realtime: bool = False) -> None:
        self.config = config or SimConfig()
        self.lockstep = self.config.mode == "lockstep"
        rate = self.config.physics.control_rate_hz
        # lockstep is input-driven (one tick per command), and a tick is still 1 ms
        super().__init__(bus, None if self.lockstep else rate, realtime=realtime, nominal_period_s=1.0 / rate)
        self._lock = threading.Lock()
        self.cmd_latency = LatencyWindow("state->cmd")
        self.latencies.append(self.cmd_latency)
        self._latest: msgs.JointCommand | None = None
        self._rx_count = 0
        self._applied_rx = 0
        self._cause = None
        self._free_run = False
        self._last_advance_ns = 0
        self.stale_commands = 0
        self.late_commands = 0
        self.resends = 0
        self.free_run_ticks = 0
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
        callback = self._on_command_lockstep if self.lockstep else self._on_command_realtime
        ports.subscribe(topics.JOINT_COMMAND, callback)
        if self._link is not None and self.lockstep:
            self._link.start_receiver()  # lockstep advances inline on the receive thread
        if self.lockstep:
            self._last_advance_ns = 0  # -> the watchdog publishes tick 0 at once
            threading.Thread(target=self._watchdog, name="sim-lockstep-watchdog", daemon=True).start()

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
    def _on_command_lockstep(self, cmd: msgs.JointCommand) -> bool:
        if len(cmd.torque_nm) != rm.NUM_JOINTS:
            self.core.rejected_length += 1
            return False
        if cmd.header.cause_stamp_ns:
            self.cmd_latency.record(time.monotonic_ns() - cmd.header.cause_stamp_ns)
        with self._lock:
            if self.stopping:
                return True
            if cmd.for_tick != self.core.tick:
                self.stale_commands += 1  # answers a state we already moved past (e.g. a resend)
                return True
            if not self.core.apply_command(cmd.torque_nm):
                return False
            if self._free_run:
                self._free_run = False
                self.emit_event(msgs.EventType.EVENT_INFO, "lockstep resumed", sim_time_s=self.core.time_s)
            self._cause = cmd.header
            self._advance(missed=False)
        return True

    def _advance(self, missed: bool) -> None:
        t0 = time.monotonic_ns()
        self.core.step_physics()
        self._publish_tick()
        self._last_advance_ns = t1 = time.monotonic_ns()
        self.stats.record(t0, t1, missed=missed)

    def _watchdog(self) -> None:
        lc = self.config.lockstep
        dt = self.core.control_dt_s
        poll = min(lc.resend_s, lc.max_wait_s or lc.resend_s) / 4.0
        promoted = False
        while not self._stop.wait(dt if self._free_run else poll):
            if self.realtime_granted and not promoted:
                # Lockstep ticks run on Zenoh's receive threads: they are the loop here.
                self.promoted_threads = promote_other_threads(THREAD_PRIORITY_BELOW_LOOP)
                promoted = True
            with self._lock:
                if self.stopping:
                    break
                idle_s = (time.monotonic_ns() - self._last_advance_ns) * 1e-9
                if not self.core.has_command:
                    if idle_s >= lc.resend_s:
                        self._publish_state()
                        self._last_advance_ns = time.monotonic_ns()
                        self.resends += 1
                elif lc.max_wait_s > 0.0 and (self._free_run or idle_s >= lc.max_wait_s):
                    if not self._free_run:
                        self._free_run = True
                        self.emit_event(
                            msgs.EventType.EVENT_FAULT,
                            f"lockstep: no command for {idle_s:.3f} s, free-running at the control rate",
                            idle_s,
                            sim_time_s=self.core.time_s,
                        )
                    self.free_run_ticks += 1
                    self._advance(missed=True)

    # ------------------------------------------------------------------ publishing
    def _publish_state(self) -> None:
        core = self.core
        core.fill_state(self._state)
        self._state_pub.publish(self._state, cause=self._cause, sim_time_s=core.time_s)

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
        phase = tick % self._crowd_every
        if phase == self._crowd_phase:
            core.fill_crowd(self._crowd)
            self._crowd_pub.publish(self._crowd, sim_time_s=core.crowd_time_s)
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
            self.stop()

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
            "state_resends": self.resends,
            "free_run_ticks": self.free_run_ticks,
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

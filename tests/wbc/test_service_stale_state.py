"""The WBC service's admission rules and pure update: fresh states are answered, stale ones skipped
and counted in real time (never in lockstep), step commands held while real time is lost.

Real components: the walking controller, robot states filled by the MuJoCo sim core, and for the
live case a Zenoh Bus.
"""

from __future__ import annotations

import time

from services.sim.core import SimCore
from services.wbc.config import WbcConfig
from services.wbc.service import ADMITTED, REJECTED_SHAPE, SKIPPED_STALE, WbcService
from shared import msgs, topics
from shared.transport import Bus
from tests.conftest import wait_for
from tests.sim.helpers import sim_config


def _state(core: SimCore, stamp_ns: int) -> msgs.RobotState:
    m = msgs.RobotState()
    core.fill_state(m)
    m.header.stamp_ns = stamp_ns
    m.header.sim_time_s = core.time_s
    return m


def test_realtime_wbc_skips_states_older_than_max_age():
    svc = WbcService(None, WbcConfig(), realtime=True)  # real-time rules, no SCHED_FIFO
    core = SimCore(sim_config(crowd={"scenario": ""}))
    age_s = svc.config.service.max_state_age_s
    now = time.monotonic_ns()
    assert svc.admit_state(_state(core, now), now) == ADMITTED
    core.step_tick()
    stale = _state(core, now - int(10 * age_s * 1e9))  # e.g. queued behind a stall
    assert svc.admit_state(stale, now) == SKIPPED_STALE
    assert svc.counters["state_stale_skipped"] == 1
    assert svc.admit_state(msgs.RobotState(), now) == REJECTED_SHAPE


def test_lockstep_wbc_answers_every_state_however_old():
    # lockstep: the sim waits for the command of every tick, so nothing may be skipped
    svc = WbcService(None, WbcConfig(), realtime=False)
    core = SimCore(sim_config(crowd={"scenario": ""}))
    old = _state(core, time.monotonic_ns() - 1_000_000_000)
    assert svc.admit_state(old, time.monotonic_ns()) == ADMITTED
    outs = svc.update({topics.ROBOT_STATE: old}, old.header.sim_time_s)
    cmd = outs[0]
    assert cmd.topic is topics.JOINT_COMMAND and cmd.msg.for_tick == old.tick and cmd.cause is old.header
    assert len(cmd.msg.torque_nm) == 20 and outs[1].topic is topics.GAIT  # the first gait status is due
    assert "state_stale_skipped" not in svc.counters.as_dict()


def test_realtime_wbc_holds_step_commands_while_states_arrive_stale_then_resumes():
    """A burst of stale states (an overloaded machine) trips the real-time guard: step commands are
    held back (the controller walks in place, then stands), an event says why; once states are
    fresh again for recover_windows windows, commands flow again."""
    svc = WbcService(None, WbcConfig(), realtime=True)
    guard = svc._guard
    core = SimCore(sim_config(crowd={"scenario": ""}))
    window_ns = int(guard.config.window_s * 1e9)
    # one window of which half the states are stale, on a synthetic clock
    t = time.monotonic_ns()
    for i in range(40):
        now = t + i * window_ns // 39
        svc.admit_state(_state(core, now - (10**9 if i % 2 == 0 else 0)), now)
    assert guard.degraded and svc.state == "degraded"
    assert svc.counters["rt_trips"] == 1
    cmd = msgs.StepCommand(mode=msgs.StepMode.STEP_TRACK_PATH, sagittal_velocity_mps=0.5, for_step_index=5)
    cmd.header.seq = 1
    state = _state(core, t)
    svc.update({topics.ROBOT_STATE: state, topics.STEP_COMMAND: cmd}, state.header.sim_time_s)
    assert svc.counters["step_command_held_rt"] == 1
    assert svc.controller._pending is None  # nothing reached the controller
    # fresh states for recover_windows windows clear it
    t2 = t + 2 * window_ns
    for i in range((guard.config.recover_windows + 1) * 20):
        now = t2 + i * window_ns // 19
        svc.admit_state(_state(core, now), now)
    assert not guard.degraded and svc.state == "active"
    cmd2 = msgs.StepCommand(mode=msgs.StepMode.STEP_TRACK_PATH, sagittal_velocity_mps=0.5, for_step_index=5)
    cmd2.header.seq = 2
    svc.update({topics.ROBOT_STATE: state, topics.STEP_COMMAND: cmd2}, state.header.sim_time_s)
    assert svc.controller._pending is not None
    texts = [text for _, text, _ in svc.events_emitted]
    assert any("real time lost" in x for x in texts) and any("real time back" in x for x in texts), texts


def test_live_states_are_answered_over_zenoh(router_endpoint, namespace):
    with Bus("wbc", namespace=namespace) as bus, Bus("sim", namespace=namespace) as sim:
        svc = WbcService(bus, WbcConfig(), realtime=False)
        svc.configure()
        got: list[msgs.JointCommand] = []
        sim.subscribe(topics.JOINT_COMMAND, got.append)
        pub = sim.publisher(topics.ROBOT_STATE)
        core = SimCore(sim_config(crowd={"scenario": ""}))

        def send() -> bool:
            pub.publish(_state(core, 0), sim_time_s=core.time_s)
            return bool(got)

        assert wait_for(send, poll_s=0.02)
        assert got[-1].header.cause_seq > 0 and len(got[-1].torque_nm) == 20

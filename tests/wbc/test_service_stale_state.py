"""The WBC service in real time answers fresh states and skips (counts) stale ones.

Real components: a Zenoh Bus, the walking controller, robot states filled by the MuJoCo sim core.
"""

from __future__ import annotations

import time

from services.sim.core import SimCore
from services.wbc.config import WbcConfig
from services.wbc.service import WbcService
from shared import msgs, topics
from shared.transport import Bus
from tests.sim.helpers import sim_config


def _state(core: SimCore, stamp_ns: int) -> msgs.RobotState:
    m = msgs.RobotState()
    core.fill_state(m)
    m.header.stamp_ns = stamp_ns
    m.header.sim_time_s = core.time_s
    return m


def test_realtime_wbc_skips_states_older_than_max_age(router_endpoint, namespace):
    bus = Bus("wbc", namespace=namespace)
    try:
        svc = WbcService(bus, WbcConfig(), realtime=True)  # real-time rules, no SCHED_FIFO: run() is not called
        svc.configure()
        core = SimCore(sim_config(crowd={"scenario": ""}))
        age_s = svc.config.service.max_state_age_s
        assert svc._on_state(_state(core, time.monotonic_ns()))
        assert svc.cmd_pub.sent == 1
        core.step_tick()
        stale = _state(core, time.monotonic_ns() - int(10 * age_s * 1e9))  # e.g. queued behind a stall
        assert svc._on_state(stale)
        assert svc.cmd_pub.sent == 1  # no command computed for it
        assert svc.counters.as_dict().get("state_stale_skipped") == 1
        core.step_tick()
        assert svc._on_state(_state(core, time.monotonic_ns()))
        assert svc.cmd_pub.sent == 2
    finally:
        bus.close()


def test_lockstep_wbc_answers_every_state_however_old(router_endpoint, namespace):
    # lockstep: the sim waits for the command of every tick, so nothing may be skipped
    bus = Bus("wbc", namespace=namespace)
    try:
        svc = WbcService(bus, WbcConfig(), realtime=False)
        svc.configure()
        core = SimCore(sim_config(crowd={"scenario": ""}))
        assert svc._on_state(_state(core, time.monotonic_ns() - 1_000_000_000))
        assert svc.cmd_pub.sent == 1
        assert "state_stale_skipped" not in svc.counters.as_dict()
    finally:
        bus.close()


def test_realtime_wbc_holds_step_commands_while_states_arrive_stale_then_resumes(router_endpoint, namespace):
    """A burst of stale states (an overloaded machine) trips the real-time guard: step commands are
    held back (the controller walks in place, then stands), an event says why; once states are
    fresh again for recover_windows windows, commands flow again."""
    bus = Bus("wbc", namespace=namespace)
    events: list[msgs.Event] = []
    watcher = Bus("watcher", namespace=namespace)
    watcher.subscribe(topics.events("wbc"), events.append)
    try:
        svc = WbcService(bus, WbcConfig(), realtime=True)
        svc.configure()
        guard = svc._guard
        core = SimCore(sim_config(crowd={"scenario": ""}))
        window_ns = int(guard.config.window_s * 1e9)
        # feed one window of which half the states are stale, on a synthetic clock
        t = time.monotonic_ns()
        for i in range(40):
            stale = i % 2 == 0
            guard_change = guard.observe(t + i * window_ns // 39, stale)
            if guard_change:
                svc._on_guard_change(guard_change, core.time_s)
        assert guard.degraded and svc.state == "degraded"
        assert svc.counters.get("rt_trips") == 1
        cmd = msgs.StepCommand(mode=msgs.StepMode.STEP_TRACK_PATH, sagittal_velocity_mps=0.5, for_step_index=5)
        cmd.header.seq = 1
        assert svc._on_step_command(cmd)
        svc._forward_step_command(time.monotonic_ns())
        assert svc.counters.get("step_command_held_rt") == 1
        assert svc.controller._pending is None  # nothing reached the controller
        # fresh states for recover_windows windows clear it
        t2 = t + 2 * window_ns
        n = (guard.config.recover_windows + 1) * 20
        for i in range(n):
            guard_change = guard.observe(t2 + i * window_ns // 19, False)
            if guard_change:
                svc._on_guard_change(guard_change, core.time_s)
        assert not guard.degraded and svc.state == "active"
        cmd2 = msgs.StepCommand(mode=msgs.StepMode.STEP_TRACK_PATH, sagittal_velocity_mps=0.5, for_step_index=5)
        cmd2.header.seq = 2
        assert svc._on_step_command(cmd2)
        svc._forward_step_command(time.monotonic_ns())
        assert svc.controller._pending is not None
        end = time.monotonic() + 3.0
        while time.monotonic() < end and len(events) < 2:
            time.sleep(0.02)
        texts = [e.text for e in events]
        assert any("real time lost" in x for x in texts) and any("real time back" in x for x in texts), texts
    finally:
        watcher.close()
        bus.close()

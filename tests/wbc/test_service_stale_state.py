"""The WBC service in real time answers fresh states and skips (counts) stale ones.

Real components: a Zenoh Bus, the walking controller, robot states filled by the MuJoCo sim core.
"""

from __future__ import annotations

import time

from services.sim.core import SimCore
from services.wbc.service import WbcConfig, WbcService
from shared import msgs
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

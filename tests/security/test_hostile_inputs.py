"""Inputs as an attacker sends them, against real services on a real Zenoh session: a forged
sender with a huge sequence number beside the real stream, states from another timeline,
a mislabelled payload, oversize fields, floods. Each is refused and counted, and the real
stream is never locked out (issue 14)."""

from __future__ import annotations

import dataclasses

import pytest

from services.mpc.config import load_mpc_config
from services.mpc.service import MpcService
from services.sim.core import SimCore
from services.wbc.config import WbcConfig
from services.wbc.service import WbcService
from shared import msgs, topics
from shared.transport import Bus, encoding_for
from shared.transport_qos import QoS
from tests.conftest import robot_state, wait_for, wait_matched
from tests.sim.helpers import sim_config

U64 = 2**64 - 1
# the stack's key and type, but BLOCK congestion: on a loaded CI box CONTROL's DROP may shed a few
# states, and these tests count every one
ROBOT_STATE = dataclasses.replace(topics.ROBOT_STATE, qos=QoS.PLAN)


def _state(core: SimCore, seq: int = 0) -> msgs.RobotState:
    m = msgs.RobotState()
    core.fill_state(m)
    m.header.sim_time_s = core.time_s
    if seq:
        m.header.seq, m.header.source = seq, "sim"
    return m


@pytest.fixture
def wbc_sim_intruder(router_endpoint, namespace):
    """A configured WBC service (no loop: its callbacks run on Zenoh's thread), a sim peer and an
    intruder peer, each its own session."""
    with (
        Bus("wbc", namespace=namespace) as bus,
        Bus("sim", namespace=namespace) as sim,
        Bus("x", namespace=namespace) as x,
    ):
        svc = WbcService(bus, WbcConfig(), realtime=False)
        svc.configure()
        yield svc, sim, x


def test_a_forged_sender_with_a_huge_seq_cannot_lock_out_the_real_stream(wbc_sim_intruder):
    """One RobotState claiming source "sim" with seq 2^64-1 made the WBC drop every real state
    (11,067 in 11 s, the robot fell). Now it is one counted drop or its own stream; the real
    states keep being answered."""
    svc, sim, x = wbc_sim_intruder
    bus = svc.bus
    cmds: list[msgs.JointCommand] = []
    sim.subscribe(topics.JOINT_COMMAND, cmds.append)
    real = sim.publisher(ROBOT_STATE)
    forged = x.session.declare_publisher(
        x.key(topics.ROBOT_STATE.key), encoding=encoding_for(topics.ROBOT_STATE.schema)
    )
    wait_matched(real, forged)
    core = SimCore(sim_config(crowd={"scenario": ""}))
    real.publish(_state(core), sim_time_s=core.time_s)
    assert wait_for(lambda: len(cmds) == 1)
    forged.put(_state(core, seq=U64).SerializeToString())  # forged name and seq, its own session
    forged.put(_state(core, seq=U64).SerializeToString())  # and its replay
    for _ in range(200):
        core.step_tick()
        real.publish(_state(core), sim_time_s=core.time_s)
    assert wait_for(lambda: cmds and cmds[-1].for_tick == core.tick), (len(cmds), svc.counters.as_dict())
    key = bus.key(topics.ROBOT_STATE.key)
    c = svc.counters
    assert len({m.for_tick for m in cmds}) == 201  # every real state answered
    assert c[f"{key}:duplicate"] == 1  # the forged replay
    assert svc.rejected_inputs() == []  # the WBC acts on its input: not "inputs_rejected"
    d = {n.name: n.value for n in svc.diagnostics().counters}
    assert all(v <= U64 for v in d.values())  # nothing overflows the uint64 field


def test_states_from_another_timeline_do_not_reset_the_gait(wbc_sim_intruder):
    """30 fake states with seq 1, tick 0 reset the WBC's gait 22 times. Now none does."""
    svc, sim, x = wbc_sim_intruder
    answered: list[int] = []
    sim.subscribe(topics.JOINT_COMMAND, lambda m: answered.append(m.for_tick))
    real, fake = sim.publisher(ROBOT_STATE), x.publisher(ROBOT_STATE)
    wait_matched(real, fake)
    core = SimCore(sim_config(crowd={"scenario": ""}))
    for _ in range(50):
        core.step_tick()
    # the WBC is on the real timeline first: from another session, the fakes could otherwise all
    # arrive before the first real state, and the first state seen starts the timeline
    real.publish(_state(core), sim_time_s=core.time_s)
    assert wait_for(lambda: answered == [core.tick])
    fake_state = _state(SimCore(sim_config(crowd={"scenario": ""})))  # tick 0
    for _ in range(30):
        core.step_tick()
        real.publish(_state(core), sim_time_s=core.time_s)
        fake.publish(fake_state)
    # two sessions: the fakes may arrive after the last real state
    refused = lambda: svc.counters["state_tick_refused"]  # noqa: E731
    assert wait_for(lambda: answered[-1] == core.tick and refused() == 30), (answered[-3:], core.tick, refused())
    assert svc.counters["sim_restarts"] == 0
    assert 0 not in answered  # no command for the fake tick either


def test_a_mislabelled_payload_is_refused_not_applied(router_endpoint, namespace):
    """RobotState bytes published as JointCommand decoded as 20 "torques" (the joint positions)."""
    with Bus("sim", namespace=namespace) as sim, Bus("x", namespace=namespace) as x:
        got: list[msgs.JointCommand] = []
        sim.subscribe(topics.JOINT_COMMAND, got.append)
        key = x.key(topics.JOINT_COMMAND.key)
        liar = x.session.declare_publisher(key, encoding=encoding_for(topics.JOINT_COMMAND.schema))
        good = x.publisher(topics.JOINT_COMMAND)
        wait_matched(liar, good)
        state = robot_state(tick=5)
        state.header.seq, state.header.source = 1, "wbc"
        liar.put(state.SerializeToString())
        good.publish(msgs.JointCommand(torque_nm=[0.5] * 20))  # the canary: arrives after the lie
        assert wait_for(lambda: got)
        assert [m.torque_nm[0] for m in got] == [0.5]
        assert sim.counters[f"{key}:schema_mismatch"] == 1


def test_oversize_repeated_fields_are_refused(router_endpoint, namespace):
    """A StepCommand with 10^6 horizon points was accepted by the WBC."""
    with Bus("wbc", namespace=namespace) as bus, Bus("x", namespace=namespace) as x:
        got: list[msgs.StepCommand] = []
        bus.subscribe(topics.STEP_COMMAND, got.append)
        pub = x.publisher(topics.STEP_COMMAND)
        wait_matched(pub)
        pub.publish(msgs.StepCommand(horizon_x_m=[0.1] * 10**6))
        pub.publish(msgs.StepCommand(horizon_x_m=[0.1] * 9))
        assert wait_for(lambda: got)
        key = bus.key(topics.STEP_COMMAND.key)
        assert [len(m.horizon_x_m) for m in got] == [9] and bus.counters[f"{key}:oversize"] == 1


@pytest.mark.parametrize("stamped", [True, False], ids=["typed", "empty"])
def test_a_flood_is_counted_to_the_last_message(router_endpoint, namespace, stamped):
    """10 kHz floods of empty typed messages: ~25 % were lost without a count. Now every message
    that reaches the subscriber is delivered or dropped with a reason, and what the transport
    lost on the way shows as a sequence gap: the counts add up to what was sent."""
    n = 10_000
    with Bus("mpc", namespace=namespace) as bus, Bus("x", namespace=namespace) as x:
        delivered = [0]
        bus.subscribe(topics.GAIT, lambda _m: delivered.__setitem__(0, delivered[0] + 1))
        key = bus.key(topics.GAIT.key)
        typed = x.publisher(topics.GAIT)
        raw = x.session.declare_publisher(key, encoding=encoding_for(topics.GAIT.schema))
        wait_matched(typed, raw)
        for _ in range(n):
            if stamped:
                typed.publish(msgs.GaitStatus())
            else:
                raw.put(b"")  # an empty GaitStatus: no header, no seq
        c = bus.counters
        if stamped:
            # the last one is never lost (a following BLOCK-class canary would show it otherwise)
            assert wait_for(lambda: delivered[0] + c[f"{key}:gap"] >= n - 1, 10), (delivered[0], c.as_dict())
            assert delivered[0] + c[f"{key}:gap"] + c[f"{key}:duplicate"] <= n
        else:
            sub = next(i for i in bus.intakes if i.key == key)
            assert wait_for(lambda: sub.received == c[f"{key}:unstamped"] and sub.received > 0.5 * n, 10)
            assert delivered[0] == 0  # none was acted on


def test_the_mpc_plan_survives_a_forged_gait_status(router_endpoint, namespace):
    """30 fake states reset the MPC's plan 8 times (5 s stall): one status from another
    timeline is ignored by the pure update, whatever path it came by."""
    mpc = MpcService(None, load_mpc_config())
    from tests.mpc.test_service import GOAL, crowd_ahead, gait

    base = {topics.GOAL: GOAL, topics.CROWD: crowd_ahead(0.0)}
    assert mpc.update({**base, topics.GAIT: gait(20.0, 40)}, 20.0)
    for _ in range(30):
        mpc.update({**base, topics.GAIT: gait(0.0, 1)}, 0.0)  # repeated: no evidence of a new world
    assert mpc.counters["sim_restarts"] == 0


def test_a_service_that_accepts_nothing_says_inputs_rejected(router_endpoint, namespace):
    """The WBC dropped every real state while its diagnostics still said "active"."""
    with Bus("wbc", namespace=namespace) as bus, Bus("x", namespace=namespace) as x:
        svc = WbcService(bus, WbcConfig(), realtime=False)
        svc.configure()
        svc.state = "active"
        pub = x.publisher(topics.ROBOT_STATE)
        wait_matched(pub)
        assert svc.diagnostics().state == "active"
        key = bus.key(topics.ROBOT_STATE.key)
        # the wrong shape: every one refused (CONTROL is a DROP topic: send until 20 arrived)
        assert wait_for(lambda: (pub.publish(msgs.RobotState()), bus.counters[f"{key}:bad_shape"] >= 20)[1])
        d = svc.diagnostics()
        assert d.state == "inputs_rejected" and svc.counters["inputs_rejected"] == 1
        assert svc.diagnostics().state == "active"  # nothing received since: no verdict

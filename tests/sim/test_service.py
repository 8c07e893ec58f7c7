"""SimService over real Zenoh (router fixture): lockstep determinism, bad commands, timeout, topics."""

from __future__ import annotations

import math

import numpy as np
import pytest

import robot_model as rm
from shared import msgs, topics
from shared.transport import Bus
from tests.conftest import wait_matched
from tests.sim.helpers import LockstepJoin, PdResponder, running_service, sim_config, wait_for

LOCKSTEP_TICKS = 300


def lockstep_run(namespace: str, scenario: str = "dense_group") -> tuple[dict[int, bytes], dict]:
    cfg = sim_config(mode="lockstep", max_sim_time_s=LOCKSTEP_TICKS / 1000.0, crowd={"scenario": scenario})
    with Bus("sim", namespace=namespace) as sim_bus, Bus("wbc", namespace=namespace) as ctrl_bus:
        responder = PdResponder(ctrl_bus)
        counts = {"pose": 0, "crowd": 0, "scene": 0}
        ctrl_bus.subscribe(topics.BASE_POSE, lambda m: counts.__setitem__("pose", counts["pose"] + 1))
        ctrl_bus.subscribe(topics.CROWD, lambda m: counts.__setitem__("crowd", counts["crowd"] + 1))
        ctrl_bus.subscribe(topics.SCENE, lambda m: counts.__setitem__("scene", counts["scene"] + 1))
        with running_service(sim_bus, cfg) as svc:
            assert wait_for(lambda: svc.stopping, 30.0), f"lockstep stalled at tick {svc.core.tick}"
            assert wait_for(lambda: LOCKSTEP_TICKS in responder.contents, 2.0)
            counters = svc.extra_counters()
        # the service is stopped: every decimated message it put has to arrive, no more
        sent = {"pose": svc._pose_pub.sent, "crowd": svc._crowd_pub.sent, "scene": svc._scene_pub.sent}
        assert wait_for(lambda: counts == sent, 5.0), (counts, sent)
    counters.update(counts)
    return responder.contents, counters


def test_lockstep_is_deterministic_over_zenoh(router_endpoint: str, namespace: str) -> None:
    first, c1 = lockstep_run(namespace + "_a")
    second, c2 = lockstep_run(namespace + "_b")
    assert sorted(first) == list(range(LOCKSTEP_TICKS + 1))  # every tick, none skipped
    assert first == second  # byte-identical state content (header excluded by definition)
    assert len(set(first.values())) == len(first)
    for c in (c1, c2):
        assert c["ticks"] == LOCKSTEP_TICKS and c["missed_commands"] == 0 and c["lockstep_ticks_sent"] == 0
    # Decimated topics at their rates: pose 25 Hz (ticks 20, 60, ...), crowd and scene 10 Hz.
    assert c1["pose"] == (LOCKSTEP_TICKS + 20) // 40 and c1["crowd"] == c1["scene"] == LOCKSTEP_TICKS // 100


def test_bad_commands_are_rejected_counted_and_never_applied(router_endpoint: str, namespace: str) -> None:
    cfg = sim_config(mode="lockstep", crowd={"scenario": ""}, lockstep={"max_wait_s": 0.0})
    with Bus("sim", namespace=namespace) as sim_bus, Bus("wbc", namespace=namespace) as ctrl_bus:
        states: list[msgs.RobotState] = []
        ctrl_bus.subscribe(topics.ROBOT_STATE, states.append)
        LockstepJoin(ctrl_bus)
        pub = ctrl_bus.publisher(topics.JOINT_COMMAND)
        with running_service(sim_bus, cfg) as svc:
            assert wait_for(lambda: states, 5.0), "no initial state"
            wait_matched(pub)  # the sim hears commands
            key = sim_bus.key(topics.JOINT_COMMAND.key)
            pub.publish(msgs.JointCommand(torque_nm=[1.0] * (rm.NUM_JOINTS - 1), for_tick=0))
            pub.publish(msgs.JointCommand(torque_nm=[1.0] * (rm.NUM_JOINTS + 1), for_tick=0))
            pub.publish(msgs.JointCommand(torque_nm=[math.nan] + [1.0] * (rm.NUM_JOINTS - 1), for_tick=0))
            pub.publish(msgs.JointCommand(torque_nm=[1.0] * (rm.NUM_JOINTS - 1) + [math.inf], for_tick=0))
            assert wait_for(lambda: sim_bus.counters.get(f"{key}:non_finite") == 2, 3.0), sim_bus.counters.as_dict()
            # wrong lengths never reach the sim: the transport refuses them (shared/msgs/bounds.py)
            c = sim_bus.counters
            assert wait_for(lambda: c.get(f"{key}:bad_shape") == 1 and c.get(f"{key}:oversize") == 1, 3.0), c.as_dict()
            assert svc.core.tick == 0 and svc.core.commands_applied == 0  # nothing was applied
            assert not svc.core.tau_applied.any()
            good = [3.0] * rm.NUM_JOINTS
            good[3] = 1e4  # over the knee limit: clamped, not rejected
            pub.publish(msgs.JointCommand(torque_nm=good, for_tick=0))
            assert wait_for(lambda: any(s.tick == 1 for s in states), 3.0)
            s1 = next(s for s in states if s.tick == 1)
            assert s1.joint_torque_nm[0] == 3.0 and s1.joint_torque_nm[3] == pytest.approx(rm.TORQUE_LIMITS_NM[3])
            assert svc.extra_counters()["commands_clamped"] == 1
            pub.publish(msgs.JointCommand(torque_nm=good, for_tick=0))  # answers a past tick: ignored
            assert wait_for(lambda: svc.stale_commands == 1, 3.0)
            assert svc.core.tick == 1


@pytest.mark.realtime
def test_realtime_timeout_switches_to_damping(router_endpoint: str, namespace: str) -> None:
    cfg = sim_config(mode="realtime", crowd={"scenario": ""})
    timeout_ticks = round(cfg.command.timeout_s * cfg.physics.control_rate_hz)
    with Bus("sim", namespace=namespace) as sim_bus, Bus("wbc", namespace=namespace) as ctrl_bus:
        responder = PdResponder(ctrl_bus, keep_content=False)
        responder.enabled = False
        with running_service(sim_bus, cfg) as svc:
            assert wait_for(lambda: len(responder.states) > 50, 5.0)
            assert {s.tick for s in responder.states} == {0}  # frozen until the first command
            responder.enabled = True
            assert wait_for(lambda: svc.core.tick > 300, 5.0)
            up = responder.states[-1]
            assert not up.damping_active
            responder.enabled = False  # the controller "dies"
            stop_tick = svc.core.tick
            assert wait_for(lambda: svc.core.damping_active, 2.0)
            assert wait_for(lambda: responder.states[-1].damping_active, 1.0)
            # damped steadily (no command still in flight ends it) for a timeout's worth of ticks
            assert wait_for(lambda: all(s.damping_active for s in responder.states[-timeout_ticks:]), 2.0)
            counters = svc.extra_counters()
            diag = svc.diagnostics()
        first_damped = next(s for s in responder.states if s.tick > stop_tick and s.damping_active)
        # Damping starts 20 ticks (20 ms) after the last command; allow for commands in flight.
        assert first_damped.tick - stop_tick <= timeout_ticks + 5
        damped = [s for s in responder.states if s.damping_active and s.tick > first_damped.tick]
        kd = cfg.command.damping_nms_per_rad
        last = damped[-1]
        prev = next(s for s in responder.states if s.tick == last.tick - 1)
        np.testing.assert_allclose(last.joint_torque_nm, -kd * np.asarray(prev.joint_velocity_radps), atol=1e-9)
        assert counters["missed_commands"] >= timeout_ticks and counters["damping_active"] == 1
        assert diag.state == "degraded"
        assert diag.loop.cycles > 300 and diag.loop.nominal_period_us == pytest.approx(1000.0)


def test_lockstep_stops_with_an_error_naming_a_controller_that_stops_answering(
    router_endpoint: str, namespace: str
) -> None:
    """No free run: the wall clock never changes what a lockstep episode computes."""
    cfg = sim_config(mode="lockstep", crowd={"scenario": ""}, lockstep={"max_wait_s": 0.3})
    with Bus("sim", namespace=namespace) as sim_bus, Bus("wbc", namespace=namespace) as ctrl_bus:
        responder = PdResponder(ctrl_bus, keep_content=False)
        events: list[msgs.Event] = []
        ctrl_bus.subscribe(topics.events("sim"), events.append)
        with running_service(sim_bus, cfg) as svc:
            assert wait_for(lambda: hasattr(svc, "core") and svc.core.tick >= 200, 10.0)
            responder.enabled = False
            assert wait_for(lambda: svc.stopping, 5.0), "the sim went on without its controller"
            stopped_at = svc.core.tick
            assert "wbc did not answer tick" in svc.lockstep_error, svc.lockstep_error
            assert svc.core.missed_commands == 0 and not svc.core.damping_active  # never free-ran
            assert wait_for(lambda: any("lockstep stopped" in e.text for e in events), 3.0)
        assert svc.core.tick == stopped_at
        fault = next(e for e in events if "lockstep stopped" in e.text)
        assert fault.type == msgs.EventType.EVENT_FAULT and "wbc" in fault.text


def test_lockstep_names_a_participant_that_never_joins(router_endpoint: str, namespace: str) -> None:
    cfg = sim_config(
        mode="lockstep", crowd={"scenario": ""}, lockstep={"max_wait_s": 0.5, "participants": ["wbc", "mpc"]}
    )
    with Bus("sim", namespace=namespace) as sim_bus, Bus("wbc", namespace=namespace) as ctrl_bus:
        responder = PdResponder(ctrl_bus, keep_content=False)
        with running_service(sim_bus, cfg) as svc:
            assert wait_for(lambda: svc.stopping, 5.0)
            assert svc.lockstep_error == "no answer within 0.5 s from joins of mpc", svc.lockstep_error
            assert svc.core.tick == 0 and not responder.states  # tick 0 never went out


def test_lockstep_ignores_a_join_under_another_name(router_endpoint: str, namespace: str) -> None:
    """A forged join (the publisher is not the participant it names) does not start the sim."""
    from shared.lockstep import Schedule, join_message

    cfg = sim_config(mode="lockstep", crowd={"scenario": ""}, lockstep={"max_wait_s": 0.0})
    with Bus("sim", namespace=namespace) as sim_bus, Bus("intruder", namespace=namespace) as bad:
        states: list[msgs.RobotState] = []
        bad.subscribe(topics.ROBOT_STATE, states.append)
        pub = bad.publisher(topics.lockstep_join("wbc"))
        join = join_message("wbc", Schedule(1, 0, 1), topics.ROBOT_STATE.key, [topics.ROBOT_STATE.key], [])
        with running_service(sim_bus, cfg) as svc:
            for _ in range(10):
                pub.publish(join)
                wait_for(lambda: False, 0.05)
            assert not states and svc.core.tick == 0
            key = sim_bus.key(topics.lockstep_join("wbc").key)
            assert wait_for(lambda: (sim_bus.counters.get(f"{key}:rejected") or 0) >= 1, 3.0), (
                sim_bus.counters.as_dict()
            )

"""Deterministic lockstep bookkeeping (shared/lockstep.py): which message is in force at a tick,
who is due, whose answer blocks which tick; and a participant's end on a real Zenoh bus."""

from __future__ import annotations

import threading

import pytest

from shared import msgs, topics
from shared.lockstep import (
    Coordinator,
    Ledger,
    LockstepError,
    Member,
    Participant,
    Schedule,
    join_message,
    tick_message,
)
from shared.transport import Bus


def members() -> dict[str, Member]:
    return {
        "wbc": Member("wbc", Schedule(1, 0, 1), "state/robot", ("state/robot", "plan/step"), ("state/gait",)),
        "mpc": Member("mpc", Schedule(0, 0, 4), "state/gait", ("state/gait", "plan/path"), ("plan/step",)),
        "planner": Member("planner", Schedule(400, 20, 25), "", ("state/pose",), ("plan/path",)),
    }


def test_schedule_rejects_zero_latency_and_negative_period():
    with pytest.raises(ValueError):
        Schedule(1, 0, 0)
    with pytest.raises(ValueError):
        Schedule(-1, 0, 1)
    s = Schedule(400, 20, 25)
    assert [t for t in range(0, 1300) if s.due(t)] == [20, 420, 820, 1220]
    assert not Schedule(0, 0, 1).due(0)  # triggered: never due by the clock


def test_ledger_in_force_is_the_newest_effect_at_or_before_the_tick():
    led = Ledger()
    led.record("plan/path", "planner", 1, 45)
    led.record("plan/path", "planner", 2, 445)
    assert led.in_force("plan/path", 44) is None
    assert led.in_force("plan/path", 45) == ("planner", 1)
    assert led.in_force("plan/path", 444) == ("planner", 1)
    assert led.in_force("plan/path", 445) == ("planner", 2)
    assert led.in_force("state/pose", 1000) is None


def test_ledger_refuses_an_effect_before_the_last_one():
    led = Ledger()
    led.record("plan/step", "mpc", 5, 100)
    with pytest.raises(LockstepError, match="before"):
        led.record("plan/step", "forger", 1, 99)


def test_answer_takes_effect_at_tick_plus_latency_and_blocks_until_then():
    c = Coordinator(members())
    mpc = c.members["mpc"]
    c.published("state/gait", "wbc", 7, 10)
    assert c.marks(mpc, 10) == [("state/gait", ("wbc", 7))]
    c.expect(mpc, 10)
    # ticks before 10 + 4 may go out without the answer; tick 14 may not
    assert c.blocking(13) == []
    assert c.blocking(14) == [("mpc", 10)]
    c.done("mpc", 10, [("plan/step", "mpc", 3)])
    assert c.blocking(14) == []
    assert c.ledger.in_force("plan/step", 13) is None
    assert c.ledger.in_force("plan/step", 14) == ("mpc", 3)
    # the WBC is told of the answer at the tick it takes effect, not before
    wbc = c.members["wbc"]
    assert c.changed_inputs(wbc, 13) is None
    assert c.changed_inputs(wbc, 14) == [("plan/step", ("mpc", 3))]


def test_an_answer_out_of_turn_is_an_error_naming_the_tick():
    c = Coordinator(members())
    c.expect(c.members["mpc"], 10)
    with pytest.raises(LockstepError, match="answered tick 11, expected 10"):
        c.done("mpc", 11, [])
    with pytest.raises(LockstepError, match="expected None"):
        c.done("planner", 20, [])


def test_due_at_lists_periodic_members_only_and_triggered_by_the_trigger():
    c = Coordinator(members())
    assert [m.name for m in c.due_at(20)] == ["planner"]
    assert c.due_at(21) == []
    assert [m.name for m in c.triggered_by("state/gait")] == ["mpc"]
    assert c.triggered_by("state/robot") == []  # the every-tick WBC is driven by the state itself


def test_every_tick_member_is_told_only_when_an_input_changes():
    c = Coordinator(members())
    wbc = c.members["wbc"]
    assert c.changed_inputs(wbc, 1) is None  # nothing in force yet: nothing to tell
    c.published("plan/step", "mpc", 1, 14)
    assert c.changed_inputs(wbc, 13) is None
    assert c.changed_inputs(wbc, 14) == [("plan/step", ("mpc", 1))]
    assert c.changed_inputs(wbc, 15) is None  # told once
    c.published("plan/step", "mpc", 2, 20)
    assert c.changed_inputs(wbc, 20) == [("plan/step", ("mpc", 2))]


def test_marks_leave_out_a_members_own_output():
    m = Member("goal", Schedule(1000, 0, 1), "", ("plan/goal", "state/pose"), ("plan/goal",))
    c = Coordinator({"goal": m})
    c.published("plan/goal", "goal", 1, 0)
    c.published("state/pose", "sim", 1, 0)
    assert c.marks(m, 0) == [("state/pose", ("sim", 1))]


def test_member_from_join_round_trips():
    j = join_message("mpc", Schedule(0, 0, 4), "state/gait", ["state/gait"], ["plan/step"])
    j.header.source = "mpc"
    m = Member.from_join(j)
    assert m.schedule == Schedule(0, 0, 4) and m.trigger == "state/gait"
    assert m.inputs == ("state/gait",) and m.outputs == ("plan/step",)
    j.latency_ticks = 0  # a forged zero latency cannot make an answer act on its own tick
    assert Member.from_join(j).schedule.latency_ticks == 1


def test_participant_waits_for_the_marked_message_not_the_newest(router_endpoint, namespace):
    """A tick names (source, seq); a newer message that arrived first is not taken instead, and a
    marked message that never comes is an error naming it."""
    sim = Bus("sim", namespace=namespace)
    svc = Bus("planner", namespace=namespace)
    try:
        join = join_message("planner", Schedule(400, 20, 25), "", [topics.BASE_POSE.key], [topics.PATH.key])
        p = Participant(svc, "planner", join, wait_s=1.0)
        history = p.history(topics.BASE_POSE)
        svc.subscribe(topics.BASE_POSE, history)
        done: list[msgs.LockstepDone] = []
        sim.subscribe(topics.lockstep_done("planner"), done.append)
        pose_pub = sim.publisher(topics.BASE_POSE)
        tick_pub = sim.publisher(topics.lockstep_tick("planner"))
        # let the subscriptions reach the router before anything is published
        threading.Event().wait(0.5)
        poses = []
        for x in (1.0, 2.0, 3.0):
            m = msgs.BasePose(x_m=x, z_m=1.0)
            pose_pub.publish(m)
            poses.append(m)
        tick_pub.publish(tick_message(20, [(topics.BASE_POSE.key, ("sim", poses[1].header.seq))]))
        t = p.next_tick(lambda: False)
        assert t is not None and t.tick == 20
        got = p.resolve(t, lambda: False)
        assert got[topics.BASE_POSE.key].x_m == 2.0  # the marked one, though 3.0 came later
        p.answer(20, [(topics.PATH.key, "planner", 1)])
        missing = tick_message(420, [(topics.BASE_POSE.key, ("sim", 10**12))])
        with pytest.raises(LockstepError, match="never arrived"):
            p.resolve(missing, lambda: False)
        forged = tick_message(820, [("plan/step", ("sim", 1))])
        with pytest.raises(LockstepError, match="not an input"):
            p.resolve(forged, lambda: False)
        threading.Event().wait(0.3)
        assert [(d.tick, [(o.topic, o.seq) for o in d.outputs]) for d in done] == [(20, [(topics.PATH.key, 1)])]
    finally:
        svc.close()
        sim.close()

"""Heartbeats and the stall watchdog over a real Zenoh session."""

from __future__ import annotations

import threading
import time

import pytest

from shared import msgs, topics
from shared.health import (
    HEARTBEAT_PERIOD_OTHER_S,
    HEARTBEAT_PERIOD_S,
    STALL_PERIODS,
    STALL_TIMEOUT_S,
    HealthMonitor,
)
from shared.service import Service
from shared.transport import Bus
from tests.conftest import running, wait_for, wait_matched


class Ticker(Service):
    """A 50 Hz service whose loop can be made to hang for a while."""

    name = "ticker"

    def __init__(self, bus: Bus) -> None:
        super().__init__(bus, 50.0)
        self.hang_at: int | None = None
        self.hang_s = 0.0

    def step(self, tick: int, t_s: float) -> None:
        if tick == self.hang_at:
            time.sleep(self.hang_s)  # simulated hang: the loop is stuck while the process stays up


class Recorder:
    def __init__(self) -> None:
        self.changes: list[tuple[float, str, bool, float]] = []
        self.lock = threading.Lock()

    def __call__(self, name: str, healthy: bool, silence_s: float) -> None:
        with self.lock:
            self.changes.append((time.monotonic(), name, healthy, silence_s))

    def hits(self, healthy: bool) -> list[tuple[float, str, bool, float]]:
        with self.lock:
            return [c for c in self.changes if c[2] is healthy]

    def wait_for(self, healthy: bool, timeout_s: float = 5.0) -> tuple[float, str, bool, float] | None:
        wait_for(lambda: self.hits(healthy), timeout_s, poll_s=0.005)
        hit = self.hits(healthy)
        return hit[-1] if hit else None


@pytest.mark.realtime
def test_stopped_service_is_reported_stalled(router_endpoint, namespace):
    seen = Recorder()
    watcher = Bus("watcher", namespace=namespace, router=router_endpoint)
    monitor = HealthMonitor(watcher, on_change=seen)
    svc = Ticker(Bus("ticker", namespace=namespace, router=router_endpoint))
    try:
        with running(svc):
            first = seen.wait_for(True)
            assert first is not None and first[1] == "ticker"
            assert not monitor.stale("ticker")
            # a later heartbeat arrives while it runs, and it stays healthy meanwhile
            first_ns = monitor._last_ns["ticker"]
            assert wait_for(lambda: monitor._last_ns["ticker"] != first_ns)
            assert not monitor.stale("ticker") and seen.hits(False) == []
            t_stop = time.monotonic()
        stalled = seen.wait_for(False)
        assert stalled is not None and stalled[1] == "ticker"
        # reported once the silence exceeded its timeout (3.5 heartbeat periods), not before
        assert monitor.timeout_s("ticker") == pytest.approx(STALL_PERIODS * HEARTBEAT_PERIOD_OTHER_S)
        assert stalled[3] > monitor.timeout_s("ticker") > STALL_TIMEOUT_S
        assert stalled[0] > t_stop
        assert monitor.stale("ticker") and monitor.stalls["ticker"] == 1
        assert not monitor.stale("never-seen") and not monitor.seen("never-seen")
    finally:
        monitor.close()
        watcher.close()


@pytest.mark.realtime
def test_hung_loop_withholds_heartbeats_and_resumes(router_endpoint, namespace):
    seen = Recorder()
    watcher = Bus("watcher", namespace=namespace, router=router_endpoint)
    monitor = HealthMonitor(watcher, on_change=seen)
    svc = Ticker(Bus("ticker", namespace=namespace, router=router_endpoint))
    svc.hang_at, svc.hang_s = 25, 1.5  # the process stays up; only its loop is stuck (> 875 ms)
    try:
        with running(svc):
            assert seen.wait_for(True) is not None
            assert seen.wait_for(False, timeout_s=5.0) is not None
            wait_for(lambda: len(seen.changes) >= 3)
            kinds = [c[2] for c in seen.changes]
            assert kinds[:3] == [True, False, True]  # healthy, stalled while hung, healthy again
            assert svc.counters.get("heartbeat_withheld") > 0
            assert not monitor.stale("ticker")
    finally:
        monitor.close()
        watcher.close()


def test_heartbeat_carries_progress_and_foreign_names_are_dropped(router_endpoint, namespace):
    watcher = Bus("watcher", namespace=namespace, router=router_endpoint)
    monitor = HealthMonitor(watcher, services=("ticker",))
    beats: list[msgs.Heartbeat] = []
    watcher.subscribe(topics.heartbeat("ticker"), beats.append)
    intruder = Bus("intruder", namespace=namespace, router=router_endpoint)
    # a heartbeat that claims to be another service on the watched key is rejected and counted
    fake = intruder.publisher(topics.heartbeat("ticker"))
    svc = Ticker(Bus("ticker", namespace=namespace, router=router_endpoint))
    rejected = f"{watcher.key('health/ticker')}:rejected"
    try:
        t0 = time.monotonic()
        with running(svc):
            assert wait_for(lambda: sum(b.service == "ticker" for b in beats) >= 4)
            elapsed = time.monotonic() - t0
            wait_matched(fake)
            fake.publish(msgs.Heartbeat(service="someone-else"))
            assert wait_for(lambda: watcher.counters.get(rejected) >= 1)
        # a service without --realtime beats at 4 Hz: 4 beats took at least 3 periods, and no
        # more arrived than that rate allows in the time it ran
        assert elapsed >= 3 * HEARTBEAT_PERIOD_OTHER_S * 0.9
        assert sum(b.service == "ticker" for b in beats) <= (time.monotonic() - t0) / HEARTBEAT_PERIOD_OTHER_S + 2
        assert {b.period_s for b in beats if b.service == "ticker"} == {HEARTBEAT_PERIOD_OTHER_S}
        cycles = [b.loop_cycles for b in beats if b.service == "ticker"]
        assert cycles == sorted(cycles) and cycles[-1] > cycles[0]
        assert watcher.counters.get(rejected) == 1
        assert monitor.seen("ticker")
    finally:
        monitor.close()
        intruder.close()
        watcher.close()


def test_bad_timeout_is_an_error(router_endpoint, namespace):
    with Bus("watcher", namespace=namespace, router=router_endpoint) as bus, pytest.raises(ValueError, match="timeout"):
        HealthMonitor(bus, timeout_s=0.0)


def test_a_paused_monitor_defers_its_verdict_instead_of_reporting_everyone(router_endpoint, namespace):
    """After the monitor's own process was paused (GC, GIL), everyone looks silent at once:
    no verdict until the grace period has let the queued heartbeats in."""
    from shared.health import BLIND_GRACE_S

    with Bus("watcher", namespace=namespace, router=router_endpoint) as bus:
        monitor = HealthMonitor(bus)  # passive: the test drives check()
        t0 = 1_000_000_000_000
        monitor._last_ns.update({"a": t0, "b": t0})
        assert monitor.check(t0 + 1_000_000) == [("a", True, 0.001), ("b", True, 0.001)]
        late = t0 + 200_000_000  # the next check 199 ms later: the monitor itself was paused
        assert monitor.check(late) == [] and monitor.self_pauses == 1
        monitor._last_ns["a"] = late + 1_000_000  # a's queued heartbeat arrives in the grace period
        grace_end = late + int(BLIND_GRACE_S * 1e9)
        for t in range(late + 5_000_000, grace_end, 5_000_000):
            assert monitor.check(t) == []
        changes = monitor.check(grace_end)
        assert [(n, ok) for n, ok, _ in changes] == [("b", False)]  # b is really silent: reported
        assert monitor.stalls == {"b": 1}


def test_timeout_follows_the_heartbeat_period_and_a_forged_period_is_dropped(router_endpoint, namespace):
    """A 20 ms heartbeat (a real-time loop) is judged after 75 ms, a 250 ms one after 875 ms; a
    heartbeat claiming a period no service uses (to stretch its verdict) is rejected and counted."""
    watcher = Bus("watcher", namespace=namespace, router=router_endpoint)
    monitor = HealthMonitor(watcher)
    senders = [Bus(name, namespace=namespace, router=router_endpoint) for name in ("fast", "slow", "forged")]
    try:
        fast, slow, forged = (b.publisher(topics.heartbeat(b.name)) for b in senders)
        wait_matched(fast, slow, forged)
        fast.publish(msgs.Heartbeat(service="fast", period_s=HEARTBEAT_PERIOD_S))
        slow.publish(msgs.Heartbeat(service="slow", period_s=HEARTBEAT_PERIOD_OTHER_S))
        forged.publish(msgs.Heartbeat(service="forged", period_s=1e9))
        rejected = f"{watcher.key('health/*')}:rejected"
        assert wait_for(lambda: monitor.seen("fast") and monitor.seen("slow"))
        assert wait_for(lambda: watcher.counters.get(rejected) >= 1)  # the forged one was handled
        assert monitor.timeout_s("fast") == pytest.approx(STALL_TIMEOUT_S)
        assert monitor.timeout_s("slow") == pytest.approx(STALL_PERIODS * HEARTBEAT_PERIOD_OTHER_S)
        assert not monitor.seen("forged")
        assert watcher.counters.get(rejected) == 1
    finally:
        for b in senders:
            b.close()
        watcher.close()

"""Heartbeats and the stall watchdog (supervision faster than Zenoh liveliness).

A liveliness token disappears only when a session closes: a process that is
SIGSTOPped, hung or starved keeps its socket open, so Zenoh notices it only after
the session lease (10 s). Every service therefore sends a ``Heartbeat`` on
``health/<name>`` every ``HEARTBEAT_PERIOD_S`` from its own thread (Service base),
and only while its fixed-rate loop makes progress. ``HealthMonitor`` reports a
service stalled when none arrived for its timeout and healthy again when they resume
(ROS 2's liveliness QoS with a lease duration is the analogue).

Two classes of service: the real-time loops (sim, wbc, started with ``--realtime``) beat every
20 ms and are stalled after 75 ms, so a stop is reported 75-100 ms after it happened; everything
else beats every 250 ms and is stalled after 3.5 periods (875 ms). The timeout follows the
period each heartbeat carries (``Heartbeat.period_s``). Why two: this host time-slices its two
vCPUs in 30-50 ms slices when both are busy, so a short verdict on a planner at normal priority
behind the SCHED_FIFO loops reported stalls that were only waits (false alarms); and 50 Hz
heartbeats from eight services were 400 messages a second for the launcher and the recorder.
At 100 ms / 350 ms, 10 demos still printed 32 false STALLED lines, every one a 351-356 ms wait
of a normal-priority service (planner, MPC, viz, goal). Those services work on 0.4 s steps and
2.5 Hz plans, so a wait shorter than about two of their cycles is not a stall of what they do.

A monitor is passive (``stale(name)`` computes from the last arrival, for a control
loop that asks) unless ``on_change`` is given: then a checker thread calls it on
every transition.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable

from shared import msgs, topics
from shared.transport import Bus

HEARTBEAT_PERIOD_S = 0.02  # real-time services
HEARTBEAT_PERIOD_OTHER_S = 0.25  # the others
STALL_TIMEOUT_S = 0.075  # the shortest verdict, for a 20 ms heartbeat
STALL_PERIODS = 3.5  # otherwise: stalled after this many periods of silence
MAX_HEARTBEAT_PERIOD_S = 1.0  # a heartbeat claiming a longer period is dropped (counted)
CHECK_PERIOD_S = 0.005
SELF_PAUSE_S = 0.02  # a check this late means the monitor's own process was paused
BLIND_GRACE_S = 0.04  # then wait this long for the backlog of heartbeats before judging


class HealthMonitor:
    """Last heartbeat arrival per service; stall/resume transitions.

    ``on_change(name, healthy, silence_s)``: called from the checker thread when a
    service's first heartbeat arrives (healthy), when it goes silent for longer than
    ``timeout_s`` (stalled; ``silence_s`` = time since its last heartbeat) and when
    heartbeats resume (healthy).
    """

    def __init__(
        self,
        bus: Bus,
        *,
        timeout_s: float = STALL_TIMEOUT_S,
        on_change: Callable[[str, bool, float], None] | None = None,
        services: tuple[str, ...] = (),
    ) -> None:
        if timeout_s <= 0:
            raise ValueError(f"HealthMonitor timeout_s must be > 0, got {timeout_s}")
        self.timeout_ns = int(timeout_s * 1e9)
        self._watched = frozenset(services)
        self._last_ns: dict[str, int] = {}
        self._timeout_of: dict[str, int] = {}
        self._healthy: dict[str, bool] = {}
        self.stalls: dict[str, int] = {}  # stall transitions per service
        self.self_pauses = 0  # checks that found the monitor itself paused (verdicts deferred)
        self._last_check_ns = 0
        self._grace_until_ns = 0
        self._paused_ns = int(SELF_PAUSE_S * 1e9)
        self._grace_ns = int(BLIND_GRACE_S * 1e9)
        self._on_change = on_change
        self._stop = threading.Event()
        self._lock = threading.Lock()
        for name in services or ("*",):
            bus.subscribe(topics.heartbeat(name), self._on_heartbeat)
        self._thread: threading.Thread | None = None
        if on_change is not None:
            self._thread = threading.Thread(target=self._check_loop, name="health-monitor", daemon=True)
            self._thread.start()

    def _on_heartbeat(self, hb: msgs.Heartbeat) -> bool:
        if not hb.service or (self._watched and hb.service not in self._watched):
            return False  # counted as a drop by the subscriber
        if not 0.0 < hb.period_s <= MAX_HEARTBEAT_PERIOD_S:
            return False  # a period no service uses: counted, not trusted to stretch the verdict
        self._timeout_of[hb.service] = max(self.timeout_ns, int(STALL_PERIODS * hb.period_s * 1e9))
        self._last_ns[hb.service] = time.monotonic_ns()
        return True

    def timeout_s(self, name: str) -> float:
        """The silence after which ``name`` is stalled (from the period its heartbeats carry)."""
        return self._timeout_of.get(name, self.timeout_ns) * 1e-9

    # -- queries (any thread) ---------------------------------------------------
    def seen(self, name: str) -> bool:
        return name in self._last_ns

    def silence_s(self, name: str, now_ns: int | None = None) -> float:
        """Seconds since the last heartbeat of ``name`` (inf if never seen)."""
        last = self._last_ns.get(name)
        if last is None:
            return float("inf")
        return ((now_ns if now_ns is not None else time.monotonic_ns()) - last) * 1e-9

    def stale(self, name: str, now_ns: int | None = None) -> bool:
        """True if ``name`` was seen and has been silent for longer than the timeout."""
        last = self._last_ns.get(name)
        if last is None:
            return False
        timeout = self._timeout_of.get(name, self.timeout_ns)
        return (now_ns if now_ns is not None else time.monotonic_ns()) - last > timeout

    def healthy(self) -> dict[str, bool]:
        with self._lock:
            return dict(self._healthy)

    # -- transitions (checker thread) ---------------------------------------------
    def check(self, now_ns: int | None = None) -> list[tuple[str, bool, float]]:
        """Transitions since the last check: (name, healthy, silence_s).

        If the monitor itself did not run for a while (its process paused: a GC pass, the GIL,
        preemption), heartbeats that arrived meanwhile may not have been delivered yet, and
        every service would look silent at once: no verdict until ``BLIND_GRACE_S`` after it
        runs again. A real stall is then reported that much later, a false one not at all.
        """
        now = now_ns if now_ns is not None else time.monotonic_ns()
        if self._last_check_ns and now - self._last_check_ns > self._paused_ns:
            self._grace_until_ns = now + self._grace_ns
            self.self_pauses += 1
        self._last_check_ns = now
        if now < self._grace_until_ns:
            return []
        changes = []
        with self._lock:
            for name, last in list(self._last_ns.items()):
                ok = now - last <= self._timeout_of.get(name, self.timeout_ns)
                if self._healthy.get(name) != ok:
                    self._healthy[name] = ok
                    if not ok:
                        self.stalls[name] = self.stalls.get(name, 0) + 1
                    changes.append((name, ok, (now - last) * 1e-9))
        return changes

    def _check_loop(self) -> None:
        assert self._on_change is not None
        while not self._stop.wait(CHECK_PERIOD_S):
            for name, ok, silence in self.check():
                try:
                    self._on_change(name, ok, silence)
                except Exception:  # noqa: BLE001 - a reporting callback must not end supervision
                    pass

    def close(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=1.0)

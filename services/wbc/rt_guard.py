"""Real-time guard: the WBC stands still while the 1 kHz loop is losing its deadlines.

A walking biped needs a torque every millisecond that answers the state it measured. On this
machine kind the host deschedules a busy vCPU for 25-180 ms and a saturated machine makes the
sim's states arrive late. The controller then answers old states, and the steps go wrong: the
robot stepped in place and fell. Standing on both feet tolerates late torques much better than
single support does. So while too many states arrive stale, the service stops passing step
commands on and asks the controller to stand: two steps in place, then double support
(WalkingController.request_stand). When the loop has been healthy again for a while, commands flow again.

The judgement is made per window of ``window_s`` of wall time:
- the window is **bad** if more than ``bad_fraction`` of its states were older than the age limit
  on arrival, or if it holds an input gap longer than ``max_gap_s``;
- the guard **trips** after one bad window;
- it **clears** after ``recover_windows`` good windows in a row (a good window has at most
  ``good_fraction`` stale states).
Counters: ``rt_trips``, ``rt_degraded_windows``.
"""

from __future__ import annotations

import dataclasses

from shared.config import FRACTION, POSITIVE, Range


@dataclasses.dataclass(frozen=True)
class RtGuardConfig:
    RANGES = {
        "window_s": POSITIVE,
        "bad_fraction": FRACTION,
        "good_fraction": FRACTION,
        "max_gap_s": POSITIVE,
        "recover_windows": Range(ge=1),
    }
    enabled: bool = True
    window_s: float = 0.5
    bad_fraction: float = 0.25
    good_fraction: float = 0.05
    max_gap_s: float = 0.15  # the host alone stalls a vCPU 25-107 ms at times; longer is a real outage
    #: 5 s of good windows before walking again: on this host bad spells come back within seconds,
    #: and a trip while walking has only ~2 steps to stop
    recover_windows: int = 10

    def validate(self) -> None:
        if not self.good_fraction <= self.bad_fraction:
            raise ValueError(
                f"service.rt_guard.good_fraction: must be <= service.rt_guard.bad_fraction "
                f"({self.bad_fraction}), got {self.good_fraction}"
            )


class RtGuard:
    """Feed every state arrival (``observe``); ``degraded`` says whether to hold step commands back."""

    def __init__(self, config: RtGuardConfig) -> None:
        self.config = config
        self._window_ns = int(config.window_s * 1e9)
        self._max_gap_ns = int(config.max_gap_s * 1e9)
        self._start_ns = 0
        self._last_ns = 0
        self._n = 0
        self._stale = 0
        self._gap = False
        self._good_in_a_row = 0
        self.degraded = False
        self.trips = 0
        self.degraded_windows = 0
        self.last_reason = ""

    def observe(self, now_ns: int, stale: bool) -> int:
        """One state arrived at ``now_ns`` (stale: older than the age limit). Returns +1 when the
        guard trips, -1 when it clears, 0 otherwise."""
        if not self.config.enabled:
            return 0
        if self._last_ns and now_ns - self._last_ns > self._max_gap_ns:
            self._gap = True
        self._last_ns = now_ns
        if not self._start_ns:
            self._start_ns = now_ns
        self._n += 1
        self._stale += stale
        if now_ns - self._start_ns < self._window_ns:
            return 0
        return self._close_window(now_ns)

    def _close_window(self, now_ns: int) -> int:
        cfg = self.config
        fraction = self._stale / max(self._n, 1)
        bad = fraction > cfg.bad_fraction or self._gap
        good = fraction <= cfg.good_fraction and not self._gap
        reason = f"{100 * fraction:.0f} % of {self._n} states stale" + (", an input gap" if self._gap else "")
        self._start_ns, self._n, self._stale, self._gap = now_ns, 0, 0, False
        if self.degraded:
            self.degraded_windows += 1
            self._good_in_a_row = self._good_in_a_row + 1 if good else 0
            if self._good_in_a_row >= cfg.recover_windows:
                self.degraded = False
                self._good_in_a_row = 0
                return -1
            return 0
        if bad:
            self.degraded = True
            self.trips += 1
            self.last_reason = reason
            self._good_in_a_row = 0
            return 1
        return 0

"""Zenoh QoS profiles (kept apart from transport.py so topics.py stays light)."""

from __future__ import annotations

import enum

import zenoh


class QoS(enum.Enum):
    CONTROL = (zenoh.Priority.REAL_TIME, True, zenoh.CongestionControl.DROP)
    PLAN = (zenoh.Priority.INTERACTIVE_HIGH, True, zenoh.CongestionControl.BLOCK)
    TELEMETRY = (zenoh.Priority.DATA, False, zenoh.CongestionControl.BLOCK)
    EVENTS = (zenoh.Priority.INTERACTIVE_LOW, True, zenoh.CongestionControl.BLOCK)
    # DROP: a heartbeat must never block on a stopped peer (that would make a healthy
    # sender look stalled); a late one is worthless anyway
    HEALTH = (zenoh.Priority.INTERACTIVE_HIGH, True, zenoh.CongestionControl.DROP)

    @property
    def priority(self) -> zenoh.Priority:
        return self.value[0]

    @property
    def express(self) -> bool:
        return self.value[1]

    @property
    def congestion_control(self) -> zenoh.CongestionControl:
        return self.value[2]

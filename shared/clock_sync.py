"""Clock offsets between hosts, from round trips (docs/ARCHITECTURE.md "Two hosts").

Every stamp in a header is the publisher's CLOCK_MONOTONIC, which means nothing on another
host. Every Bus that declares itself alive also answers ``<ns>/clock/<name>`` queries with its
monotonic time (:func:`answer`). :func:`measure` sends ``samples`` queries and keeps the one with
the shortest round trip, NTP style: with t1 sent, t2 the remote clock in the reply and t3 the
reply received, offset = t2 - (t1 + t3) / 2 (remote minus local), good to within half that
round trip. Zenoh's HLC timestamps would not do: their physical part is CLOCK_REALTIME, only as
good as NTP between the hosts.

Stamps of a service on another host then map into the local clock as ``stamp - offset``.
"""

from __future__ import annotations

import dataclasses
import struct
import time

import zenoh

CLOCK_KEY = "clock/{name}"
_NS = struct.Struct("<q")


@dataclasses.dataclass(frozen=True)
class ClockOffset:
    service: str
    offset_ns: int  # the service's CLOCK_MONOTONIC minus ours
    rtt_ns: int  # round trip of the sample used: the offset is good to within rtt / 2
    samples: int  # replies received

    def to_local(self, stamp_ns: int) -> int:
        """A stamp of that service in our clock."""
        return stamp_ns - self.offset_ns


def answer(session: zenoh.Session, key: str) -> zenoh.Queryable:
    """Answer queries on ``key`` with this process's CLOCK_MONOTONIC (int64 ns, little endian)."""

    def on_query(query: zenoh.Query) -> None:
        query.reply(query.key_expr, _NS.pack(time.monotonic_ns()))

    return session.declare_queryable(key, zenoh.handlers.Callback(on_query, indirect=False))


def measure(session: zenoh.Session, key: str, service: str, samples: int = 16, timeout_s: float = 1.0) -> ClockOffset:
    """Offset of the clock answering at ``key``; ValueError when nothing answers."""
    best: tuple[int, int] | None = None  # rtt, offset
    got = 0
    for _ in range(samples):
        t1 = time.monotonic_ns()
        for reply in session.get(key, timeout=timeout_s):
            t3 = time.monotonic_ns()
            if reply.ok is None:
                continue
            data = reply.ok.payload.to_bytes()
            if len(data) != _NS.size:
                continue  # not a clock answer: never trusted
            got += 1
            rtt = t3 - t1
            offset = _NS.unpack(data)[0] - (t1 + t3) // 2
            if best is None or rtt < best[0]:
                best = (rtt, offset)
            break  # one answer per query: the first is the one the round trip timed
    if best is None:
        raise ValueError(f"no clock answer from {service} on {key} within {timeout_s} s x {samples}")
    return ClockOffset(service, best[1], best[0], got)

"""The one counters type of the stack: named, monotonically increasing event counts.

Every service, transport and tool keeps its counts here (drops by reason, messages in and
out, writer and player counts) so diagnostics, MCAP metadata and tests read them one way.
Increments are plain dict updates without locks: each counter has one writing thread, and a
lost increment under a race would only under-count by one.

Exported values saturate at the largest uint64 (``Diagnostics.counters`` is uint64): a counter
fed by an attacker's numbers (a sequence gap of 2^64) must never make publishing raise.
"""

from __future__ import annotations

UINT64_MAX = 2**64 - 1


def clamp_u64(value: int) -> int:
    """``value`` as a uint64 field accepts it: negatives become 0, huge values saturate."""
    return 0 if value < 0 else (value if value <= UINT64_MAX else UINT64_MAX)


class Counters:
    """Named counters. ``inc`` / ``peak`` / ``get``; ``as_dict`` exports clamped values."""

    __slots__ = ("_values",)

    def __init__(self, *names: str) -> None:
        """``names``: counters that exist (at 0) before their first increment."""
        self._values: dict[str, int] = dict.fromkeys(names, 0)

    def inc(self, name: str, n: int = 1) -> None:
        self._values[name] = self._values.get(name, 0) + n

    def peak(self, name: str, value: int) -> None:
        """Keep the largest ``value`` seen (a high-water mark such as a queue peak)."""
        if value > self._values.get(name, 0):
            self._values[name] = value

    def get(self, name: str) -> int:
        return self._values.get(name, 0)

    def __getitem__(self, name: str) -> int:
        return self._values.get(name, 0)

    def items(self) -> list[tuple[str, int]]:
        return sorted(self._values.items())

    def as_dict(self) -> dict[str, int]:
        return {k: clamp_u64(v) for k, v in self._values.items()}

"""The one counters type: counts, peaks, and exports that a uint64 field always accepts."""

from __future__ import annotations

from shared import msgs
from shared.counters import UINT64_MAX, Counters, clamp_u64


def test_counts_and_peaks() -> None:
    c = Counters("written")
    assert c.as_dict() == {"written": 0}  # declared counters exist before their first event
    c.inc("written")
    c.inc("bytes", 512)
    c.peak("queue_peak", 7)
    c.peak("queue_peak", 3)
    assert (c["written"], c.get("bytes"), c["queue_peak"], c["never"]) == (1, 512, 7, 0)
    assert c.items() == [("bytes", 512), ("queue_peak", 7), ("written", 1)]


def test_an_attackers_sequence_gap_saturates_instead_of_breaking_diagnostics() -> None:
    c = Counters()
    c.inc("gap", 2**64 - 1)
    c.inc("gap", 5)  # a uint64 would wrap; the protobuf field would raise ValueError
    exported = c.as_dict()["gap"]
    assert exported == UINT64_MAX
    d = msgs.Diagnostics()
    d.counters.add(name="gap", value=exported)  # accepted
    assert clamp_u64(-3) == 0 and clamp_u64(12) == 12

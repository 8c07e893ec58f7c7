"""The ordering rule no single message can poison (shared/ordering.py)."""

from __future__ import annotations

import pytest

from shared.ordering import ACCEPT, DUPLICATE, JUMP, OUT_OF_ORDER, RESTART, RESUME, OrderedStream, StreamTable


def test_progress_gaps_and_duplicates() -> None:
    s = OrderedStream(max_jump=100)
    assert [s.check(v) for v in (5, 6, 9)] == [ACCEPT, ACCEPT, ACCEPT]
    assert s.gap == 2 and s.last == 9
    assert s.check(9) == DUPLICATE and s.last == 9


def test_one_huge_value_cannot_lock_the_real_stream_out() -> None:
    s = OrderedStream(max_jump=100)
    s.check(1)
    assert s.check(2**64 - 1) == JUMP  # the attack of issue 14: refused ...
    assert [s.check(v) for v in range(2, 50)] == [ACCEPT] * 48  # ... and the real stream flows on
    assert s.check(0) == OUT_OF_ORDER and s.last == 49  # one value from behind: the same


def test_a_consistent_stream_from_behind_or_far_ahead_is_adopted_after_the_evidence() -> None:
    s = OrderedStream(max_jump=100, evidence=3)
    for v in range(1000, 1010):
        s.check(v)
    assert [s.check(v) for v in (1, 2, 3)] == [OUT_OF_ORDER, OUT_OF_ORDER, RESTART]  # a restarted sender
    assert s.last == 3 and s.check(4) == ACCEPT
    assert [s.check(v) for v in (10_000, 10_001, 10_002)] == [JUMP, JUMP, RESUME]  # a long outage
    # the same value repeated is not evidence of anything
    assert [s.check(v) for v in (7, 7, 7, 7)] == [OUT_OF_ORDER] * 4


def test_a_flood_that_keeps_the_stream_moving_cannot_starve_the_stream_it_displaced() -> None:
    """An attacker alternating with the real sender (same name, no transport identity): neither
    is locked out; each switch needs the evidence again."""
    s = OrderedStream(max_jump=1_000_000, evidence=3)
    s.check(1)
    real, fake, adopted_real = 1, 500_000, 0
    for _ in range(200):
        fake += 1000  # within max_jump of itself: the flood is "in order"
        s.check(fake)
        real += 1
        if s.check(real) in (ACCEPT, RESTART):
            adopted_real += 1
    assert adopted_real > 0


def test_floats_and_bad_parameters() -> None:
    s = OrderedStream(max_jump=5.0)
    assert [s.check(t) for t in (10.0, 10.04, 0.0, 10.08)] == [ACCEPT, ACCEPT, OUT_OF_ORDER, ACCEPT]
    with pytest.raises(ValueError, match="max_jump"):
        OrderedStream(max_jump=0)


def test_a_flood_of_invented_senders_stays_bounded() -> None:
    t = StreamTable(max_jump=10, max_streams=4)
    real = t.stream("sim")
    for i in range(1000):
        t.stream(f"forged-{i}").check(1)
    assert len(t) == 4 and t.evicted == 997
    assert t.stream("sim") is not real  # the real sender was evicted too: it starts afresh, accepted
    assert t.stream("sim").check(77) == ACCEPT

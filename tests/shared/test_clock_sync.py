"""Clock offsets from round trips over a real Zenoh router (shared/clock_sync.py)."""

from __future__ import annotations

import pytest

from shared import clock_sync
from shared.transport import Bus


def test_a_service_on_the_same_clock_is_within_half_a_round_trip(router_endpoint, namespace) -> None:
    robot = Bus("sim", namespace=namespace)
    tool = Bus("tool", namespace=namespace)
    try:
        robot.declare_alive()  # every alive service answers clock queries
        off = tool.clock_offset("sim", samples=8)
        assert off.service == "sim" and off.samples >= 1
        assert 0 < off.rtt_ns < 1_000_000_000
        assert abs(off.offset_ns) <= off.rtt_ns // 2 + 1  # one host, one clock: zero, up to the bound
        assert off.to_local(5_000 + off.offset_ns) == 5_000
        with pytest.raises(ValueError, match="no clock answer from wbc"):
            tool.clock_offset("wbc", samples=2, timeout_s=0.2)
    finally:
        tool.close()
        robot.close()


def test_a_forged_answer_is_not_trusted(router_endpoint, namespace) -> None:
    """A reply that is not 8 bytes of clock is ignored, not parsed."""
    liar = Bus("liar", namespace=namespace)
    tool = Bus("tool", namespace=namespace)
    key = liar.key(clock_sync.CLOCK_KEY.format(name="liar"))
    q = liar.session.declare_queryable(key, lambda query: query.reply(query.key_expr, b"\x00" * 3))
    try:
        with pytest.raises(ValueError, match="no clock answer"):
            tool.clock_offset("liar", samples=3, timeout_s=0.5)
    finally:
        q.undeclare()
        tool.close()
        liar.close()

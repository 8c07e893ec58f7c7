"""Ordering rules that no single message can poison (sequence numbers, ticks, simulation time).

A receiver keeps the last value of a stream (a sender's sequence number, the sim's tick or its
clock). A value a little ahead of it is normal progress. Anything else could be a restart of the
sender, a long outage, or one forged or corrupted message. Adopting it at once would let one
message lock the real stream out for good: with ``seq = 2**64 - 1``, every real message after it
looks old. So a value outside ``(last, last + max_jump]`` is only a *candidate*. It is adopted
after ``evidence`` values in a row that continue it in order. Until then those messages are
refused, and the real stream flows on untouched. Nothing is locked out for longer than
``evidence`` messages of a consistent new stream.

``OrderedStream`` is the rule for one stream. ``StreamTable`` keeps one per sender, for a
bounded number of senders: a flood of invented sender names evicts the least recently seen
stream instead of growing memory.
"""

from __future__ import annotations

from collections import OrderedDict

#: check() verdicts
ACCEPT = 0  # in order (maybe after a gap: see ``gap``)
DUPLICATE = 1  # the last value again
OUT_OF_ORDER = 2  # behind the stream, not (yet) a consistent restart
JUMP = 3  # too far ahead, not (yet) consistent
RESTART = 4  # adopted: a consistent stream behind the old one (the sender restarted)
RESUME = 5  # adopted: a consistent stream far ahead (a long outage)

DROP_REASON = {DUPLICATE: "duplicate", OUT_OF_ORDER: "out_of_order", JUMP: "seq_jump"}


class OrderedStream:
    """One stream's ordering rule (module docstring). Works on ints and floats alike."""

    __slots__ = ("max_jump", "evidence", "last", "gap", "_cand", "_cand_count")

    def __init__(self, max_jump: float, evidence: int = 3) -> None:
        if not max_jump > 0 or evidence < 1:
            raise ValueError(f"max_jump must be > 0 and evidence >= 1 (got {max_jump}, {evidence})")
        self.max_jump = max_jump
        self.evidence = evidence
        self.last: float | None = None
        self.gap = 0  # how far past last + 1 the latest accepted value was (ints: messages missed)
        self._cand: float | None = None
        self._cand_count = 0

    def reset(self) -> None:
        self.last = None
        self._cand = None
        self._cand_count = 0

    def check(self, v: float) -> int:
        """The verdict on value ``v``; the stream moves on only for accepted values."""
        last = self.last
        self.gap = 0
        if last is None:
            self.last = v
            return ACCEPT
        if last < v <= last + self.max_jump:
            self.gap = v - last - 1
            self.last = v
            # the candidate survives accepted values: a flood that keeps the stream moving must not
            # keep resetting the evidence of the stream it displaced (both then alternate, neither
            # is locked out)
            return ACCEPT
        if v == last:
            return DUPLICATE
        cand = self._cand
        if cand is not None and cand < v <= cand + self.max_jump:
            self._cand_count += 1
        else:
            self._cand_count = 1
        self._cand = v
        if self._cand_count < self.evidence:
            return OUT_OF_ORDER if v < last else JUMP
        self._cand = None
        self.last = v
        return RESTART if v < last else RESUME


class StreamTable:
    """One ``OrderedStream`` per sender, for at most ``max_streams`` senders (LRU eviction)."""

    __slots__ = ("max_jump", "evidence", "max_streams", "_streams", "evicted")

    def __init__(self, max_jump: float, evidence: int = 3, max_streams: int = 32) -> None:
        self.max_jump = max_jump
        self.evidence = evidence
        self.max_streams = max_streams
        self._streams: OrderedDict[object, OrderedStream] = OrderedDict()
        self.evicted = 0

    def stream(self, sender: object) -> OrderedStream:
        s = self._streams.get(sender)
        if s is None:
            if len(self._streams) >= self.max_streams:
                self._streams.popitem(last=False)
                self.evicted += 1
            s = self._streams[sender] = OrderedStream(self.max_jump, self.evidence)
        else:
            self._streams.move_to_end(sender)
        return s

    def clear(self) -> None:
        self._streams.clear()

    def __len__(self) -> int:
        return len(self._streams)

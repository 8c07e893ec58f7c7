"""Feed fuzz cases to a real ``shared.transport.Subscriber`` and keep the score.

``Feeder`` owns one isolated Zenoh session (no connect, no listen, no
scouting) only to construct the Subscriber; inputs go straight to its sample
handler through ``FakeSample`` (``.encoding``, ``.payload.to_bytes()``) -
the same code path Zenoh's receive thread runs, minus the network. Per input
it checks: the handler did not raise, exactly one outcome happened (one
delivery or one drop counter), the outcome is one the case allows, and a
delivered message is finite everywhere (checked independently of the
transport's own checker).
"""

from __future__ import annotations

import dataclasses
import itertools
import json
import math
from collections import Counter
from typing import Any

import zenoh
from google.protobuf.descriptor import FieldDescriptor
from google.protobuf.message import Message

from shared.counters import Counters
from shared.topics import Topic
from shared.transport import Subscriber, encoding_for
from tests.fuzz.strategies import Case, Input


def isolated_session() -> zenoh.Session:
    cfg = {
        "mode": "peer",
        "connect": {"endpoints": []},
        "listen": {"endpoints": []},
        "scouting": {"multicast": {"enabled": False}, "gossip": {"enabled": False}},
    }
    return zenoh.open(zenoh.Config.from_json5(json.dumps(cfg)))


class _Payload:
    __slots__ = ("_data",)

    def __init__(self, data: bytes) -> None:
        self._data = data

    def to_bytes(self) -> bytes:
        return self._data


@dataclasses.dataclass
class FakeSample:
    """What Subscriber reads from a zenoh.Sample."""

    encoding: zenoh.Encoding
    payload: _Payload
    attachment: None = None  # a publisher that does not name itself: ordered by header.source

    @classmethod
    def of(cls, inp: Input) -> FakeSample:
        return cls(encoding_for(inp.schema), _Payload(inp.payload))


def all_finite(msg: Message) -> bool:
    """Every double/float anywhere in ``msg`` (header included) is finite."""
    for f, value in msg.ListFields():
        if f.type in (FieldDescriptor.TYPE_DOUBLE, FieldDescriptor.TYPE_FLOAT):
            values = value if f.is_repeated else (value,)
            if not all(math.isfinite(v) for v in values):
                return False
        elif f.type == FieldDescriptor.TYPE_MESSAGE:
            subs = value if f.is_repeated else (value,)
            if not all(all_finite(s) for s in subs):
                return False
    return True


@dataclasses.dataclass
class Score:
    type_name: str
    inputs: int = 0
    delivered: int = 0
    dropped: Counter[str] = dataclasses.field(default_factory=Counter)
    crashes: int = 0
    violations: list[str] = dataclasses.field(default_factory=list)
    kinds: Counter[str] = dataclasses.field(default_factory=Counter)

    @property
    def ok(self) -> bool:
        return self.crashes == 0 and not self.violations


class Feeder:
    """One subscriber of ``topic``; ``feed(case)`` scores every input of the case."""

    def __init__(self, topic: Topic, session: zenoh.Session, key: str | None = None) -> None:
        self.topic = topic
        self.counters = Counters()
        self.delivered: list[Message] = []
        self.sub = Subscriber(session, key or f"fuzz/{topic.key}", topic, self.delivered.append, self.counters)
        self.score = Score(topic.schema.split(".")[-1])
        self._sources = itertools.count()

    def fresh_source(self) -> str:
        return f"fuzz-{next(self._sources)}"

    def _drops(self) -> Counter[str]:
        prefix = self.sub.key + ":"
        return Counter({k[len(prefix) :]: v for k, v in self.counters.as_dict().items() if k.startswith(prefix) and v})

    def outcome(self, before_drops: Counter[str], before_delivered: int) -> tuple[str | None, str]:
        """(the single outcome or None, a description) since the snapshot."""
        new = self._drops() - before_drops
        for note in ("gap", "stream_restart", "stream_resume"):  # not drops: notes on a delivered one
            new.pop(note, None)
        got = len(self.delivered) - before_delivered
        events = sum(new.values()) + got
        if events != 1:
            return None, f"{events} outcomes (delivered {got}, drops {dict(new)})"
        return ("delivered" if got else next(iter(new))), ""

    def feed(self, case: Case, sample_handler: Any = None) -> None:
        handler = sample_handler or self.sub._on_sample
        self.score.kinds[case.kind] += 1
        for inp in case.inputs:
            before_drops, before_n = self._drops(), len(self.delivered)
            self.score.inputs += 1
            try:
                handler(FakeSample.of(inp))
            except Exception as exc:  # the very thing that must never happen
                self.score.crashes += 1
                self.score.violations.append(f"{case.kind}: handler raised {type(exc).__name__}: {exc}")
                continue
            self.check(case.kind, inp, before_drops, before_n)

    def check(self, kind: str, inp: Input, before_drops: Counter[str], before_n: int) -> None:
        result, why = self.outcome(before_drops, before_n)
        if result is None:
            self.score.violations.append(f"{kind}: {why}")
            return
        if result == "delivered":
            self.score.delivered += 1
            if not all_finite(self.delivered[-1]):
                self.score.violations.append(f"{kind}: a non-finite message was delivered")
            del self.delivered[:-1]  # keep memory flat over 10k inputs
        else:
            self.score.dropped[result] += 1
        if result not in inp.allowed:
            self.score.violations.append(f"{kind}: got {result}, allowed {sorted(inp.allowed)}")

    def close(self) -> None:
        self.sub.close()

"""Hypothesis strategies: valid messages of any of our types and the bad inputs built from them.

A ``Case`` is a list of ``Input`` (encoding schema + payload bytes) fed in
order to one subscriber, each with the outcomes it may legitimately have:
``delivered`` or a drop reason of shared.transport.Subscriber. Kinds:

- ``random_bytes``   arbitrary payload under the right encoding
- ``truncated``      a valid message cut short
- ``wrong_encoding`` a valid message of another type, labelled as that type
- ``other_payload``  a valid message of another type under *our* encoding
- ``non_finite``     a valid message with one double (any depth) set to NaN/inf
- ``huge``           repeated fields with thousands of elements
- ``sequence``       a burst from one source with duplicated / reordered seq
- ``stale``          valid messages with stamps from long ago / the far future
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

from google.protobuf.descriptor import Descriptor, FieldDescriptor
from google.protobuf.message import Message
from hypothesis import strategies as st

from shared import topics
from shared.msgs.bounds import BOUNDS
from shared.topics import Topic

FD = FieldDescriptor
U64 = (1 << 64) - 1
TOPICS: tuple[Topic, ...] = (
    topics.ROBOT_STATE,
    topics.JOINT_COMMAND,
    topics.STEP_COMMAND,
    topics.PATH,
    topics.CROWD,
    topics.GOAL,
    topics.GAIT,
    topics.BASE_POSE,
    topics.heartbeat("wbc"),  # the launcher's watchdog subscribes to every service's heartbeat
)
DROPS = (
    "wrong_schema",
    "decode_error",
    "schema_mismatch",
    "oversize",
    "bad_shape",
    "non_finite",
    "unstamped",
    "duplicate",
    "out_of_order",
    "seq_jump",
)
ANY = frozenset({"delivered", *DROPS})
NON_FINITE = (math.nan, math.inf, -math.inf)

_INT_RANGES = {
    FD.TYPE_UINT64: (0, U64),
    FD.TYPE_UINT32: (0, (1 << 32) - 1),
    FD.TYPE_INT32: (-(1 << 31), (1 << 31) - 1),
    FD.TYPE_INT64: (-(1 << 63), (1 << 63) - 1),
}


@dataclasses.dataclass(frozen=True)
class Input:
    schema: str
    payload: bytes
    allowed: frozenset[str]


@dataclasses.dataclass(frozen=True)
class Case:
    kind: str
    inputs: tuple[Input, ...]


def finite_doubles() -> st.SearchStrategy[float]:
    return st.floats(allow_nan=False, allow_infinity=False)


def _scalar(f: FieldDescriptor) -> st.SearchStrategy[Any]:
    if f.type == FD.TYPE_DOUBLE:
        return finite_doubles()
    if f.type == FD.TYPE_FLOAT:
        return st.floats(width=32, allow_nan=False, allow_infinity=False)
    if f.type in _INT_RANGES:
        lo, hi = _INT_RANGES[f.type]
        return st.integers(lo, hi)
    if f.type == FD.TYPE_BOOL:
        return st.booleans()
    if f.type == FD.TYPE_STRING:
        return st.text(max_size=12)
    if f.type == FD.TYPE_ENUM:  # proto3 enums are open: unknown numbers parse too
        return st.sampled_from([v.number for v in f.enum_type.values]) | st.integers(0, 100)
    raise NotImplementedError(f"field type {f.type} of {f.full_name}")


def _fields(descriptor: Descriptor, max_len: int, depth: int) -> st.SearchStrategy[dict[str, Any]]:
    """Field values within the published bounds (shared/msgs/bounds.py is the spec: a field
    with a minimum length is always present, at least that long)."""
    parts: dict[str, st.SearchStrategy[Any]] = {}
    required: dict[str, st.SearchStrategy[Any]] = {}
    bounds = BOUNDS.get(descriptor.full_name, {})
    for f in descriptor.fields:
        lo, hi = bounds.get(f.name, (0, max_len))
        if f.type == FD.TYPE_MESSAGE:
            if depth > 2:
                continue
            elem: st.SearchStrategy[Any] = _fields(f.message_type, max_len, depth + 1)
        elif f.type == FD.TYPE_STRING:
            elem = st.text(max_size=min(hi, 12))
        else:
            elem = _scalar(f)
        if f.is_repeated:
            strategy = st.lists(elem, min_size=lo, max_size=max(lo, min(hi, max_len)))
            (required if lo else parts)[f.name] = strategy
        else:
            parts[f.name] = st.none() | elem
    return st.fixed_dictionaries(required, optional=parts)


def _fill(msg: Message, values: dict[str, Any]) -> None:
    for name, value in values.items():
        if value is None:
            continue
        f = msg.DESCRIPTOR.fields_by_name[name]
        if f.type == FD.TYPE_MESSAGE:
            if f.is_repeated:
                for item in value:
                    _fill(getattr(msg, name).add(), item)
            else:
                _fill(getattr(msg, name), value)
        elif f.is_repeated:
            getattr(msg, name).extend(value)
        else:
            setattr(msg, name, value)


@st.composite
def valid_message(draw: st.DrawFn, cls: type[Message], max_len: int = 8) -> Message:
    """Any message of ``cls`` with finite doubles and header.seq >= 1."""
    msg = cls()
    _fill(msg, draw(_fields(cls.DESCRIPTOR, max_len, 0)))
    msg.header.seq = draw(st.integers(1, U64))
    return msg


def double_slots(msg: Message) -> list[tuple[Message, str, int | None]]:
    """Every place a double can be poked: (owner, field, index or None), nested messages included."""
    slots: list[tuple[Message, str, int | None]] = []
    for f in msg.DESCRIPTOR.fields:
        if f.type == FD.TYPE_DOUBLE:
            if f.is_repeated:
                slots.extend((msg, f.name, i) for i in range(len(getattr(msg, f.name))))
            else:
                slots.append((msg, f.name, None))
        elif f.type == FD.TYPE_MESSAGE:
            subs = getattr(msg, f.name) if f.is_repeated else [getattr(msg, f.name)]
            for sub in subs:
                slots.extend(double_slots(sub))
    return slots


def _one(topic: Topic, payload: bytes, allowed: frozenset[str] | set[str], schema: str | None = None) -> Case:
    return Case("", (Input(schema or topic.schema, payload, frozenset(allowed)),))


def _kind(case: Case, kind: str) -> Case:
    return dataclasses.replace(case, kind=kind)


@st.composite
def non_finite(draw: st.DrawFn, topic: Topic) -> Case:
    msg = draw(valid_message(topic.msg_type))
    slots = double_slots(msg)
    owner, name, index = draw(st.sampled_from(slots))
    bad = draw(st.sampled_from(NON_FINITE))
    if index is None:
        setattr(owner, name, bad)
    else:
        getattr(owner, name)[index] = bad
    return _one(topic, msg.SerializeToString(), {"non_finite"})


@st.composite
def truncated(draw: st.DrawFn, topic: Topic) -> Case:
    data = draw(valid_message(topic.msg_type)).SerializeToString()
    cut = draw(st.integers(0, max(0, len(data) - 1)))
    return _one(topic, data[:cut], ANY)


@st.composite
def other_type(draw: st.DrawFn, topic: Topic, relabel: bool) -> Case:
    other = draw(st.sampled_from([t for t in TOPICS if t.schema != topic.schema]))
    data = draw(valid_message(other.msg_type)).SerializeToString()
    if relabel:  # honest label of the other type: must be refused by schema
        return _one(topic, data, {"wrong_schema"}, schema=other.schema)
    return _one(topic, data, ANY)


@st.composite
def huge(draw: st.DrawFn, topic: Topic, source: str, max_len: int) -> Case:
    """Past a published bound (thousands of elements, or a long string): refused as oversize."""
    msg = draw(valid_message(topic.msg_type, max_len=4))
    msg.header.source = source
    bounds = BOUNDS.get(msg.DESCRIPTOR.full_name, {})
    repeated = [f for f in msg.DESCRIPTOR.fields if f.is_repeated and f.type == FD.TYPE_DOUBLE]
    if not repeated:  # Goal, BasePose, Heartbeat: a long string instead
        msg.header.source = source + "x" * draw(st.integers(1000, max_len))
    else:
        value = draw(finite_doubles())
        for f in draw(st.lists(st.sampled_from(repeated), min_size=1, max_size=3, unique=True)):
            n = bounds[f.name][1] + draw(st.integers(1, max_len))
            field = getattr(msg, f.name)
            field.extend([value] * (n - len(field)))
    return _one(topic, msg.SerializeToString(), {"oversize"})


def expected_sequence(seqs: list[int], max_jump: int = 100_000, evidence: int = 3) -> list[str]:
    """The documented rule (shared/ordering.py), modelled here on its own: a value up to
    ``max_jump`` ahead is delivered; the last value again is a duplicate; a value behind (or too
    far ahead) is refused until ``evidence`` values in a row continue it, and the last of those
    is delivered (a restart)."""
    last, cand, run, out = None, None, 0, []
    for s in seqs:
        if last is None or last < s <= last + max_jump:
            out.append("delivered")
            last = s
            continue
        if s == last:
            out.append("duplicate")
            continue
        run = run + 1 if cand is not None and cand < s <= cand + max_jump else 1
        cand = s
        if run >= evidence:
            out.append("delivered")
            last, cand = s, None
        else:
            out.append("out_of_order" if s < last else "seq_jump")
    return out


@st.composite
def sequence(draw: st.DrawFn, topic: Topic, source: str) -> Case:
    base = draw(st.lists(st.integers(1, 40), min_size=2, max_size=12))
    proto = draw(valid_message(topic.msg_type, max_len=3))
    proto.header.source = source
    inputs = []
    for seq, outcome in zip(base, expected_sequence(base)):
        proto.header.seq = seq
        inputs.append(Input(topic.schema, proto.SerializeToString(), frozenset({outcome})))
    return Case("sequence", tuple(inputs))


@st.composite
def stale(draw: st.DrawFn, topic: Topic, source: str) -> Case:
    msg = draw(valid_message(topic.msg_type))
    msg.header.source = source
    msg.header.seq = 1
    msg.header.stamp_ns = draw(st.sampled_from([0, 1, U64]) | st.integers(0, U64))
    msg.header.cause_stamp_ns = draw(st.integers(0, U64))
    return _one(topic, msg.SerializeToString(), {"delivered"})


def fuzz_case(topic: Topic, source: str, huge_len: int = 5000) -> st.SearchStrategy[Case]:
    """One bad (or borderline) input of any kind for ``topic``; ``source`` keeps sequence
    checks of this case apart from earlier ones (a fresh publisher name)."""
    kinds: list[tuple[str, st.SearchStrategy[Case]]] = [
        ("random_bytes", st.binary(max_size=600).map(lambda b: _one(topic, b, ANY))),
        ("truncated", truncated(topic)),
        ("wrong_encoding", other_type(topic, relabel=True)),
        ("other_payload", other_type(topic, relabel=False)),
        ("non_finite", non_finite(topic)),
        ("huge", huge(topic, source, huge_len)),
        ("sequence", sequence(topic, source)),
        ("stale", stale(topic, source)),
    ]
    return st.one_of([s.map(lambda c, k=k: _kind(c, k)) for k, s in kinds])

"""Typed publish/subscribe over Zenoh under a robot namespace.

``Bus`` owns one Zenoh session for one service. Publishers stamp the common
header (sequence, monotonic publish stamp, cause) and put protobuf bytes with
the encoding ``application/protobuf;<schema>``, so any subscriber (the
recorder above all) can tell what a payload is without a side table.

Subscribers decode on Zenoh's receive thread and hand the message to a
callback; anything that fails (bad bytes, wrong schema, NaN/inf, duplicate or
out-of-order sequence numbers) is dropped and counted by reason, never passed
on and never raised into Zenoh. Callbacks run inline on the receive thread:
that measured as fast as a blocking ``recv`` in the main thread and saves a
thread wake-up per message (docs/ARCHITECTURE.md "Real-time budget").
"""

from __future__ import annotations

import collections
import itertools
import json
import math
import operator
import os
import socket
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any, Generic, TypeVar

import json5

# Zenoh's receive side defaults to 2 worker threads; our callbacks all need the GIL, so a second
# thread only adds GIL hand-offs: with one, the WBC's system time fell from 0.31 to 0.14 vCPU at
# 1 kHz (tests/bench/bench_full_loop.py). Read once, when the first session starts; an explicit
# $ZENOH_RUNTIME wins.
os.environ.setdefault("ZENOH_RUNTIME", "(rx: (worker_threads: 1))")

import zenoh  # noqa: E402
from google.protobuf import unknown_fields
from google.protobuf.descriptor import FieldDescriptor
from google.protobuf.message import DecodeError, Message

from shared import clock_sync, msgs
from shared.counters import Counters
from shared.msgs.bounds import bounds_checker
from shared.ordering import ACCEPT, DROP_REASON, RESTART, RESUME, StreamTable
from shared.topics import Topic, liveliness_key
from shared.transport_qos import QoS

M = TypeVar("M", bound=Message)

DEFAULT_CONFIG = Path(__file__).resolve().parent / "zenoh" / "local.json5"
ROUTER_CONFIG = Path(__file__).resolve().parent / "zenoh" / "router.json5"
REMOTE_CONFIG = Path(__file__).resolve().parent / "zenoh" / "remote.json5"  # a service on another host
ENV_CONFIG = "DIGITNAV_ZENOH_CONFIG"
ENV_ROUTER = "DIGITNAV_ZENOH_ROUTER"
ENV_NAMESPACE = "DIGITNAV_NAMESPACE"
DEFAULT_NAMESPACE = "digit"
PROTOBUF_ENCODING = "application/protobuf"


class TransportError(RuntimeError):
    """The Zenoh configuration is invalid or the session cannot open."""


def free_loopback_port() -> int:
    """A TCP port free on 127.0.0.1 now (for a private router: tests, episodes, benchmarks)."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def encoding_for(schema: str) -> zenoh.Encoding:
    return zenoh.Encoding.APPLICATION_PROTOBUF.with_schema(schema)


def schema_of(encoding: zenoh.Encoding | str) -> str | None:
    """``digitnav.RobotState`` from ``application/protobuf;digitnav.RobotState``; None if not protobuf."""
    text = str(encoding)
    head, sep, schema = text.partition(";")
    if head != PROTOBUF_ENCODING or not sep or not schema:
        return None
    return schema


def load_zenoh_config(path: str | Path | None = None, router: str | None = None) -> zenoh.Config:
    """Zenoh config from a JSON5 file (explicit > $DIGITNAV_ZENOH_CONFIG > local default).

    Multicast scouting is forced off: on these machines it would leave the
    host. ``router`` replaces the connect endpoints; so does $DIGITNAV_ZENOH_ROUTER,
    but only for the default config.
    """
    explicit = path or os.environ.get(ENV_CONFIG)
    path = Path(explicit or DEFAULT_CONFIG)
    try:
        text = path.read_text()
    except OSError as exc:
        raise TransportError(f"{path}: cannot read Zenoh config: {exc.strerror}") from None
    try:
        tree = json5.loads(text)
    except ValueError as exc:
        raise TransportError(f"{path}: invalid JSON5: {exc}") from None
    if not isinstance(tree, dict):
        raise TransportError(f"{path}: expected a JSON5 object at the top level")
    try:
        cfg = zenoh.Config.from_json5(text)
        cfg.insert_json5("scouting/multicast/enabled", "false")
        # $DIGITNAV_ZENOH_ROUTER re-points the default config (tests, the launcher's children) and a
        # config that leaves its endpoints empty to be pointed (shared/zenoh/remote.json5); a config
        # with endpoints of its own (e.g. the secure ones) keeps them.
        blank = not (tree.get("connect") or {}).get("endpoints")
        router = router or (os.environ.get(ENV_ROUTER) if not explicit or blank else None)
        if router:
            cfg.insert_json5("connect/endpoints", json.dumps([router]))
    except zenoh.ZError as exc:
        raise TransportError(f"{path}: rejected by Zenoh: {exc}") from None
    return cfg


def inline(callback: Callable[[Any], Any]) -> zenoh.handlers.Callback:
    """Run ``callback`` directly on Zenoh's receive thread.

    zenoh-python's default hands every sample to a separate Python thread
    first; that hand-off measured ~80 us per message here, as much as the
    whole network round trip. Our callbacks are short (decode, validate,
    store or answer), so they run inline.
    """
    return zenoh.handlers.Callback(callback, indirect=False)


def _finite_checker(descriptor: Any) -> Callable[[Message], bool]:
    """Build a fast check that every float/double field (recursively) is finite.

    All float fields of one message are fetched with one ``attrgetter`` call
    and summed in one C loop: a finite sum proves every value finite. Only a
    non-finite sum (some NaN/inf, or huge finite values overflowing together)
    takes the exact per-value check. The header's ``sim_time_s`` is checked
    on its own. This runs on every received message, so the common path is
    kept to a handful of bytecodes.
    """
    floats: list[str] = []
    nested: list[tuple[str, bool, Callable[[Message], bool]]] = []
    repeated_names: set[str] = set()
    header_floats: list[str] = []  # dotted: header.sim_time_s
    for f in descriptor.fields:
        is_rep = f.is_repeated if hasattr(f, "is_repeated") else f.label == FieldDescriptor.LABEL_REPEATED
        if f.type in (FieldDescriptor.TYPE_DOUBLE, FieldDescriptor.TYPE_FLOAT):
            floats.append(f.name)
            if is_rep:
                repeated_names.add(f.name)
        elif f.type == FieldDescriptor.TYPE_MESSAGE and f.message_type.full_name == "digitnav.Header" and not is_rep:
            header_floats.extend(
                f"{f.name}.{hf.name}"
                for hf in f.message_type.fields
                if hf.type in (FieldDescriptor.TYPE_DOUBLE, FieldDescriptor.TYPE_FLOAT)
            )
        elif f.type == FieldDescriptor.TYPE_MESSAGE:
            nested.append((f.name, is_rep, _finite_checker(f.message_type)))

    isfinite = math.isfinite
    if not floats:
        get_all = None
    elif len(floats) == 1:
        name = floats[0]
        get_all = (lambda m: getattr(m, name)) if name in repeated_names else (lambda m: (getattr(m, name),))
    else:
        getter = operator.attrgetter(*floats)
        scalar_idx = [i for i, n in enumerate(floats) if n not in repeated_names]
        if scalar_idx:

            def get_all(m: Message) -> Any:
                vals = getter(m)
                scalars = [vals[i] for i in scalar_idx]
                return itertools.chain(scalars, *(v for i, v in enumerate(vals) if i not in scalar_idx))
        else:

            def get_all(m: Message) -> Any:
                return itertools.chain.from_iterable(getter(m))

    header_get = operator.attrgetter(*header_floats) if header_floats else None
    header_many = len(header_floats) > 1

    def check(msg: Message) -> bool:
        if header_get is not None:
            hv = header_get(msg)
            if not (all(map(isfinite, hv)) if header_many else isfinite(hv)):
                return False
        if get_all is not None and not isfinite(sum(get_all(msg))) and not all(map(isfinite, get_all(msg))):
            return False
        for name, is_rep, sub in nested:
            if is_rep:
                for item in getattr(msg, name):
                    if not sub(item):
                        return False
            elif msg.HasField(name) and not sub(getattr(msg, name)):
                return False
        return True

    return check


_CHECKERS: dict[str, Callable[[Message], bool]] = {}


def finite_checker(cls: type[Message]) -> Callable[[Message], bool]:
    name = cls.DESCRIPTOR.full_name
    if name not in _CHECKERS:
        _CHECKERS[name] = _finite_checker(cls.DESCRIPTOR)
    return _CHECKERS[name]


DEFERRED_SENDER_PRIORITY = 30  # SCHED_FIFO of a real-time process's sender thread: below its loops
DEFERRED_CAPACITY = 4096  # payloads waiting in one Bus's sender; beyond this they are dropped and counted


class DeferredSender:
    """Sends deferred publishers' payloads from one thread per Bus, so a real-time loop never waits.

    A BLOCK-class put waits while a subscriber's link is congested (a starved or stopped recorder
    or viewer): measured 5 s for a SIGSTOPped subscriber, after which Zenoh closes the link. From a
    1 kHz loop that is a stalled robot. Here the loop only serialises and appends to a deque; the
    wait, if any, happens on this thread. When the deque is full the payload is dropped and counted
    on its publisher (``deferred_dropped``).
    """

    def __init__(self, capacity: int = DEFERRED_CAPACITY) -> None:
        self.capacity = capacity
        self._items: collections.deque[tuple[Publisher, bytes]] = collections.deque()
        self._wake = threading.Event()
        self._busy = False  # a payload is between popleft and put
        self._closing = False
        self._thread: threading.Thread | None = None
        self._start_lock = threading.Lock()

    def submit(self, pub: Publisher, payload: bytes) -> bool:
        if self._closing or len(self._items) >= self.capacity:
            return False
        if self._thread is None:
            self._start()
        self._items.append((pub, payload))
        self._wake.set()
        return True

    def _start(self) -> None:
        with self._start_lock:
            if self._thread is None:
                # created by the first publishing thread: it inherits that thread's scheduling
                self._thread = threading.Thread(target=self._run, name="bus-deferred", daemon=True)
                self._thread.start()

    def _run(self) -> None:
        try:
            if os.sched_getscheduler(0) == os.SCHED_FIFO:  # inherited from a real-time loop: go below it
                os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(DEFERRED_SENDER_PRIORITY))
        except (OSError, AttributeError):
            pass
        items, wake = self._items, self._wake
        while True:
            wake.wait()
            wake.clear()
            while items:
                self._busy = True
                pub, payload = items.popleft()
                try:
                    pub._put(payload)
                    pub.sent += 1
                except Exception:  # noqa: BLE001 - a closed session on shutdown; count, go on
                    pub.deferred_dropped += 1
                self._busy = False
            if self._closing and not items:
                return

    def flush(self, timeout_s: float = 1.0) -> bool:
        """Wait until everything submitted so far was put (True) or ``timeout_s`` passed."""
        deadline = time.monotonic() + timeout_s
        while self._items or self._busy:
            if time.monotonic() >= deadline:
                return False
            time.sleep(0.001)
        return True

    def close(self, timeout_s: float = 1.0) -> None:
        self._closing = True
        self._wake.set()
        if self._thread is not None:
            self._thread.join(timeout_s)


def stamp_header(
    h: Any, seq: int, stamp_ns: int, source: str, cause: Any = None, plan: Any = None, sim_time_s: float | None = None
) -> None:
    """Fill a message's common header for publishing (Publisher, the low-level link)."""
    h.seq = seq
    h.stamp_ns = stamp_ns
    if h.source != source:
        # only when it differs: upb keeps every string assigned to a message in the
        # message's arena until the message dies, so a reused message grew ~7 B/publish
        h.source = source
    if sim_time_s is not None:
        h.sim_time_s = sim_time_s
    if cause is not None:
        h.cause_stamp_ns = cause.stamp_ns
        h.cause_seq = cause.seq
    if plan is not None:
        h.plan_stamp_ns = plan.stamp_ns


class Publisher(Generic[M]):
    """Typed publisher; ``publish`` fills the header and returns its stamp_ns.

    With a ``sender`` (``Bus.publisher(..., deferred=True)``) the put happens on the Bus's
    DeferredSender thread: for BLOCK-class topics published from real-time loops. ``sent`` counts
    puts done, ``deferred_dropped`` payloads the full sender refused.
    """

    __slots__ = (
        "_pub",
        "_entity",
        "_seq",
        "_source",
        "_has_header",
        "_sender",
        "key",
        "topic",
        "sent",
        "deferred_dropped",
    )

    def __init__(
        self, session: zenoh.Session, key: str, topic: Topic, source: str, sender: DeferredSender | None = None
    ) -> None:
        qos = topic.qos
        self._pub = session.declare_publisher(
            key,
            encoding=encoding_for(topic.schema),
            priority=qos.priority,
            express=qos.express,
            congestion_control=qos.congestion_control,
        )
        gid = self._pub.id
        self._entity = f"{gid.zid}/{gid.eid}".encode()
        self._seq = 0
        self._source = source
        self._has_header = msgs.has_header(topic.msg_type)
        self._sender = sender
        self.key = key
        self.topic = topic
        self.sent = 0
        self.deferred_dropped = 0

    @property
    def matched(self) -> bool:
        """Whether some subscriber matches this key now (Zenoh's matching status): what a test
        or tool waits for instead of sleeping until the peers have met."""
        return bool(self._pub.matching_status.matching)

    def publish(
        self,
        msg: M,
        *,
        cause: Any = None,
        plan: Any = None,
        sim_time_s: float | None = None,
    ) -> int:
        """Stamp and send ``msg``. ``cause``/``plan`` are headers of the input that
        triggered it and of the plan in force (for end-to-end latency)."""
        stamp = time.monotonic_ns()
        if self._has_header:
            self._seq += 1
            stamp_header(msg.header, self._seq, stamp, self._source, cause, plan, sim_time_s)
        payload = msg.SerializeToString()
        if self._sender is None:
            self._put(payload)
            self.sent += 1
        elif not self._sender.submit(self, payload):
            self.deferred_dropped += 1
        return stamp

    def _put(self, payload: bytes) -> None:
        # the sample names its publishing entity (Intake orders sequence numbers per entity). An
        # attachment, not zenoh's SourceInfo: reading that costs a subscriber ~6 us per sample here,
        # reading the attachment ~1.5 us
        self._pub.put(payload, attachment=self._entity)

    def put_bytes(self, payload: bytes) -> None:
        """Send pre-encoded bytes unchanged (replay, benchmarks)."""
        self._pub.put(payload)
        self.sent += 1

    def close(self) -> None:
        self._pub.undeclare()


#: ordering of sequence numbers per sender stream (shared/ordering.py): a jump of more than this
#: many messages needs evidence, as does any step back. Losses a publisher really has stay below
#: it (a deferred sender's full queue drops 4096, a congested DROP-class topic a few thousand)
SEQ_MAX_JUMP = 100_000
SEQ_EVIDENCE = 3  # in-order messages that make a new stream (a restart) believable
SEQ_MAX_STREAMS = 32  # senders tracked per topic; a flood of invented names evicts the oldest


class Intake(Generic[M]):
    """Decodes and validates one topic's payloads and forwards good messages to ``callback(msg)``.

    The receive rules of every transport (Zenoh subscriber, low-level link), written once. Drops
    (counted in ``counters`` as ``<key>:<reason>``): ``decode_error``, ``schema_mismatch`` (fields
    this type does not have: another type's payload under its name), ``oversize`` / ``bad_shape``
    (outside shared/msgs/bounds.py), ``non_finite``,
    ``unstamped`` (a headered message with seq 0), ``duplicate``, ``out_of_order``, ``seq_jump``,
    ``rejected`` (the callback returned False), ``handler_error``. ``gap`` counts messages missing
    between consecutive sequence numbers; ``stream_restart`` / ``stream_resume`` count streams
    adopted on consistent evidence.

    Sequence numbers are ordered per sender stream (shared/ordering.py): the publishing Zenoh
    entity when the sample names it (its attachment), else the header's ``source``. One forged or
    corrupted sequence number is refused and cannot lock the real stream out; a stream behind or
    far ahead is adopted only after ``SEQ_EVIDENCE`` messages that continue it in order.
    """

    def __init__(
        self,
        key: str,
        topic: Topic,
        callback: Callable[[M], Any],
        counters: Counters,
        check_sequence: bool = True,
    ) -> None:
        self.key = key
        self.topic = topic
        self._cls = topic.msg_type
        self._callback = callback
        self._counters = counters
        self._finite = finite_checker(topic.msg_type)
        self._bounds = bounds_checker(topic.msg_type.DESCRIPTOR)
        self._strict = topic.msg_type.DESCRIPTOR.full_name.startswith("digitnav.")  # ours: no unknown fields
        self._check_sequence = check_sequence and msgs.has_header(topic.msg_type)
        self._streams = StreamTable(SEQ_MAX_JUMP, SEQ_EVIDENCE, SEQ_MAX_STREAMS)
        self._names = {r: f"{key}:{r}" for r in ("gap", "stream_restart", "stream_resume")}
        self.received = 0
        self.accepted = 0
        self.last_error = ""

    def reset_sequence(self) -> None:
        """Forget the senders' streams (their process was replaced: a liveliness change)."""
        self._streams.clear()

    def drop(self, reason: str, detail: str = "") -> None:
        self._counters.inc(f"{self.key}:{reason}")
        self.last_error = f"{reason}: {detail}" if detail else reason

    def accept(self, payload: bytes, sender: object = None) -> None:
        """Decode, validate and hand on one payload (``received`` counted by the caller).
        ``sender``: the transport's identity of the publishing stream (None: the header's)."""
        try:
            msg = self._cls.FromString(payload)
        except (DecodeError, ValueError, RuntimeError) as exc:
            self.drop("decode_error", str(exc))
            return
        if self._strict and len(unknown_fields.UnknownFieldSet(msg)):
            # another type's payload under this type's name leaves fields this type does not have
            self.drop("schema_mismatch")
            return
        bad = self._bounds(msg)
        if bad:
            self.drop("oversize" if ">" in bad else "bad_shape", bad)
            return
        if not self._finite(msg):
            self.drop("non_finite")
            return
        if self._check_sequence:
            h = msg.header
            seq = h.seq
            if seq == 0:
                self.drop("unstamped")
                return
            stream = self._streams.stream(h.source if sender is None else sender)
            verdict = stream.check(seq)
            if verdict != ACCEPT:
                if verdict == RESTART:
                    self._counters.inc(self._names["stream_restart"])
                elif verdict == RESUME:
                    self._counters.inc(self._names["stream_resume"])
                else:
                    self.drop(DROP_REASON[verdict], f"seq {seq} after {stream.last}")
                    return
            elif stream.gap:
                self._counters.inc(self._names["gap"], stream.gap)
        try:
            ok = self._callback(msg)
        except Exception as exc:  # never let a handler bug kill the receive thread
            self.drop("handler_error", f"{type(exc).__name__}: {exc}")
            return
        if ok is False:
            self.drop("rejected")
            return
        self.accepted += 1


class Subscriber(Intake[M]):
    """An Intake fed by a Zenoh subscription; a payload whose encoding names another schema is
    dropped as ``wrong_schema`` before it is decoded."""

    def __init__(
        self,
        session: zenoh.Session,
        key: str,
        topic: Topic,
        callback: Callable[[M], Any],
        counters: Counters,
        check_sequence: bool = True,
    ) -> None:
        super().__init__(key, topic, callback, counters, check_sequence)
        self._expected_encoding = encoding_for(topic.schema)
        self._sub = session.declare_subscriber(key, inline(self._on_sample))

    def _on_sample(self, sample: zenoh.Sample) -> None:
        self.received += 1
        if sample.encoding != self._expected_encoding:
            self.drop("wrong_schema", str(sample.encoding))
            return
        att = sample.attachment  # set by our publishers: the publishing entity, not a payload field
        self.accept(sample.payload.to_bytes(), None if att is None else att.to_bytes())

    def close(self) -> None:
        self._sub.undeclare()


class Latest(Generic[M]):
    """Keeps the newest valid message and its arrival time (monotonic ns).

    For fixed-rate loops that sample inputs: ``get()`` is a reference read
    (atomic under the GIL), no lock on the receive path.
    """

    __slots__ = ("msg", "arrival_ns", "count", "_validate")

    def __init__(self, validate: Callable[[M], bool] | None = None) -> None:
        self.msg: M | None = None
        self.arrival_ns = 0
        self.count = 0
        self._validate = validate

    def __call__(self, msg: M) -> bool:
        if self._validate is not None and not self._validate(msg):
            return False
        self.msg = msg
        self.arrival_ns = time.monotonic_ns()
        self.count += 1
        return True

    def age_s(self, now_ns: int | None = None) -> float:
        if self.msg is None:
            return math.inf
        return ((now_ns or time.monotonic_ns()) - self.arrival_ns) * 1e-9

    def fresh(self, max_age_s: float, now_ns: int | None = None) -> M | None:
        return self.msg if self.age_s(now_ns) <= max_age_s else None


class Bus:
    """One service's Zenoh session, namespaced keys, liveliness and counters."""

    def __init__(
        self,
        name: str,
        *,
        namespace: str | None = None,
        config: str | Path | None = None,
        router: str | None = None,
        zenoh_config: zenoh.Config | None = None,
    ) -> None:
        self.name = name
        self.namespace = (namespace or os.environ.get(ENV_NAMESPACE) or DEFAULT_NAMESPACE).strip("/")
        cfg = zenoh_config or load_zenoh_config(config, router)
        try:
            self.session = zenoh.open(cfg)
        except zenoh.ZError as exc:
            raise TransportError(f"cannot open Zenoh session: {exc}") from None
        self.counters = Counters()
        self.publishers: list[Publisher] = []  # typed publishers, for sent counts in diagnostics
        self.subscribed: list[str] = []  # keys of typed subscriptions (Service ports checks)
        self.intakes: list[Intake] = []  # every typed input, any transport (diagnostics: rejection)
        self._closables: list[Any] = []
        self._token: zenoh.LivelinessToken | None = None
        self._lock = threading.Lock()
        self.sender = DeferredSender()

    def key(self, relative: str) -> str:
        return f"{self.namespace}/{relative}"

    def publisher(self, topic: Topic, *, key: str | None = None, deferred: bool = False) -> Publisher:
        """``deferred``: put from the Bus's sender thread (see DeferredSender), for BLOCK-class
        topics published from a real-time loop."""
        pub = Publisher(self.session, key or self.key(topic.key), topic, self.name, self.sender if deferred else None)
        self._closables.append(pub)
        self.publishers.append(pub)
        return pub

    def subscribe(
        self,
        topic: Topic,
        callback: Callable[[Any], Any],
        *,
        key: str | None = None,
        check_sequence: bool = True,
    ) -> Subscriber:
        sub = Subscriber(self.session, key or self.key(topic.key), topic, callback, self.counters, check_sequence)
        self._closables.append(sub)
        self.subscribed.append(sub.key)
        self.intakes.append(sub)
        return sub

    def latest(self, topic: Topic, *, validate: Callable[[Any], bool] | None = None, key: str | None = None) -> Latest:
        slot: Latest = Latest(validate)
        self.subscribe(topic, slot, key=key)
        return slot

    def register_input(self, source: Any) -> None:
        """Another input of this service (the low-level link): ``close_subscribers`` calls its
        ``close_inputs()``, ``close`` its ``close()``."""
        with self._lock:
            self._closables.append(source)

    def raw_subscribe(self, key_expr: str, callback: Callable[[zenoh.Sample], Any]) -> zenoh.Subscriber:
        sub = self.session.declare_subscriber(key_expr, inline(callback))
        self._closables.append(sub)
        return sub

    def raw_publisher(self, key: str, schema: str | None, qos: QoS = QoS.TELEMETRY) -> zenoh.Publisher:
        pub = self.session.declare_publisher(
            key,
            encoding=encoding_for(schema) if schema else None,
            priority=qos.priority,
            express=qos.express,
            congestion_control=qos.congestion_control,
        )
        self._closables.append(pub)
        return pub

    # -- liveliness ---------------------------------------------------------
    def declare_alive(self) -> None:
        """Declare ``<ns>/alive/<name>``: others see it vanish when this process dies."""
        if self._token is None:
            self._token = self.session.liveliness().declare_token(self.key(liveliness_key(self.name)))
            # ... and answer clock queries, so a process on another host can map our stamps
            # into its own clock (shared/clock_sync.py)
            self._closables.append(
                clock_sync.answer(self.session, self.key(clock_sync.CLOCK_KEY.format(name=self.name)))
            )

    def clock_offset(self, service: str, samples: int = 16, timeout_s: float = 1.0) -> clock_sync.ClockOffset:
        """``service``'s CLOCK_MONOTONIC relative to ours, from round trips (ValueError: no answer)."""
        key = self.key(clock_sync.CLOCK_KEY.format(name=service))
        return clock_sync.measure(self.session, key, service, samples, timeout_s)

    def watch_alive(self, callback: Callable[[str, bool], None], pattern: str = "*") -> Any:
        """``callback(service, alive)`` for every token under ``<ns>/alive/<pattern>`` (current ones included)."""
        prefix = self.key("alive/")

        def on_sample(sample: zenoh.Sample) -> None:
            service = str(sample.key_expr)[len(prefix) :]
            callback(service, sample.kind == zenoh.SampleKind.PUT)

        sub = self.session.liveliness().declare_subscriber(
            self.key(f"alive/{pattern}"), inline(on_sample), history=True
        )
        self._closables.append(sub)
        return sub

    def alive_services(self, timeout_s: float = 0.5) -> set[str]:
        """Services whose liveliness token is declared now (one-shot, waits ``timeout_s``).

        Uses a history subscriber rather than a liveliness query: the query
        answered from the router only and raced with peer-to-peer token
        propagation, while the subscriber sees the same view as ``watch_alive``.
        """
        state: dict[str, bool] = {}
        prefix = len(self.key("alive/"))

        def on_sample(sample: zenoh.Sample) -> None:
            state[str(sample.key_expr)[prefix:]] = sample.kind == zenoh.SampleKind.PUT

        sub = self.session.liveliness().declare_subscriber(self.key("alive/*"), inline(on_sample), history=True)
        time.sleep(timeout_s)
        sub.undeclare()
        return {name for name, alive in state.items() if alive}

    def close_subscribers(self) -> None:
        """Stop every subscription (no more callbacks), keep publishers: a stopping service
        then publishes its final diagnostics with counts that nothing changes afterwards."""
        with self._lock:
            keep = []
            for c in self._closables:
                if isinstance(c, (Subscriber, zenoh.Subscriber)):
                    try:
                        c.close() if isinstance(c, Subscriber) else c.undeclare()
                    except Exception:  # noqa: BLE001 - best effort on shutdown
                        pass
                elif hasattr(c, "close_inputs"):
                    c.close_inputs()
                    keep.append(c)
                else:
                    keep.append(c)
            self._closables = keep

    def close(self) -> None:
        self.sender.close()  # what the loops published goes out before the publishers close
        with self._lock:
            for c in reversed(self._closables):
                try:
                    c.undeclare() if hasattr(c, "undeclare") else c.close()
                except Exception:  # noqa: S110 - best effort on shutdown
                    pass
            self._closables.clear()
            if self._token is not None:
                try:
                    self._token.undeclare()
                except Exception:  # noqa: S110
                    pass
                self._token = None
            if not self.session.is_closed():
                self.session.close()

    def __enter__(self) -> Bus:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def open_router(listen: str | list[str] | None = None, config: str | Path | None = None) -> zenoh.Session:
    """Open a Zenoh router session in this process (services.router, tests). ``listen``: one
    endpoint or several (a robot's router: loopback for its own services, the link for another host)."""
    path = Path(config or ROUTER_CONFIG)
    try:
        cfg = zenoh.Config.from_json5(path.read_text())
        cfg.insert_json5("scouting/multicast/enabled", "false")
        if listen:
            cfg.insert_json5("listen/endpoints", json.dumps([listen] if isinstance(listen, str) else list(listen)))
        return zenoh.open(cfg)
    except (OSError, zenoh.ZError) as exc:
        raise TransportError(f"cannot start Zenoh router from {path}: {exc}") from None

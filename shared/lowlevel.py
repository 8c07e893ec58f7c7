"""The sim <-> WBC low-level link: the 1 kHz pair over connected UDP on loopback.

Why not Zenoh for these two topics: a Zenoh put wakes the sender's tx thread, and a sample wakes
the receiver's rx thread, takes the GIL from Rust and runs the callback there. At 1 kHz both ways
that measured ~0.26 vCPU per end here, against ~0.07 for a UDP ping-pong of the same bytes
(docs/LOWLEVEL.md); with the recorder as a third party every state and command cost a further
Zenoh delivery. The link does what Digit's own low-level API does (UDP between the robot and its
controller): one ``sendto`` per message, one ``recv`` per message, no extra thread in between.
Everything else stays on Zenoh, and so does the record: each end puts what it sent on
``batch/<key>`` every ``batch_size`` messages (from the Bus's sender thread, never the loop), and
the recorder writes each item on ``<key>``, so the log holds every message as before.

Rendezvous (who is the peer): each end binds a UDP socket on 127.0.0.1 (an ephemeral port by
default, so parallel stacks never collide), publishes ``LinkOffer{address, session}`` on
``link/<own name>`` twice a second over Zenoh and ``connect()``s its socket to the address its
peer offers. A connected UDP socket receives only datagrams from that address: the kernel drops
anything else, so a local process cannot inject commands without first publishing a forged
offer, which the secure mode's ACL refuses (only the ``wbc`` identity may put ``link/wbc``).

Datagram: a 4-byte tag naming the schema, then the protobuf bytes. A wrong tag is dropped as
``wrong_schema``; the rest goes through ``shared.transport.Intake`` (decode, finite check,
sequence rules), the same rules as a Zenoh subscriber, with drops counted under the topic's key.
"""

from __future__ import annotations

import dataclasses
import ipaddress
import os
import socket
import struct
import threading
import time
import zlib
from collections.abc import Callable
from typing import Any

from google.protobuf.message import Message

from shared import msgs, topics
from shared.config import Range, check_ranges
from shared.counters import Counters
from shared.topics import Topic
from shared.transport import Bus, Intake, stamp_header

LINK_PEER = "link-peer"  # the Intake's sender identity for whatever the connected peer sends
MAX_DATAGRAM = 65_507  # the largest UDP payload over IPv4
TAG_BYTES = 4
_TIMESPEC = struct.Struct("@qq")
_ANC_SPACE = socket.CMSG_SPACE(_TIMESPEC.size)
SO_TIMESTAMPNS = getattr(socket, "SO_TIMESTAMPNS", 35)  # Linux asm-generic value; Python 3.11 lacks the name


def schema_tag(topic: Topic) -> bytes:
    """The 4-byte datagram tag of a topic's schema (CRC-32 of its full name)."""
    return zlib.crc32(topic.schema.encode()).to_bytes(TAG_BYTES, "little")


@dataclasses.dataclass(frozen=True)
class LinkConfig:
    RANGES = {
        "batch_size": Range(ge=1, le=1000),
        "offer_period_s": Range(ge=0.01, le=10.0),
        "rcvbuf_bytes": Range(ge=4096, le=64 * 2**20),
    }
    #: carry the 1 kHz pair over the link; false = over Zenoh like every other topic
    enabled: bool = False
    #: where this end receives: "127.0.0.1:0" = an ephemeral port on loopback
    bind: str = "127.0.0.1:0"
    #: messages per batch/<key> put for the recorder (10 = 100 puts/s at 1 kHz)
    batch_size: int = 10
    offer_period_s: float = 0.5
    #: kernel receive buffer: a 50 ms host stall at 1 kHz queues ~50 datagrams of ~0.7 kB
    rcvbuf_bytes: int = 262_144

    def validate(self) -> None:
        host, port = parse_address(self.bind, "link.bind")
        if not ipaddress.ip_address(host).is_loopback:
            raise ValueError(f"link.bind: {self.bind!r} is not a loopback address (the link is host-local)")
        check_ranges(self, "link.")  # the loader checks RANGES; LowLevelLink validates configs built in code


def parse_address(text: str, what: str = "address") -> tuple[str, int]:
    """``("127.0.0.1", 7450)`` from ``"127.0.0.1:7450"``; ValueError naming ``what`` otherwise."""
    host, sep, port_text = text.rpartition(":")
    try:
        port = int(port_text)
        ipaddress.ip_address(host)
    except ValueError:
        raise ValueError(f"{what}: expected HOST:PORT with an IP address, got {text!r}") from None
    if not sep or not 0 <= port <= 65535:
        raise ValueError(f"{what}: expected HOST:PORT with a port in 0..65535, got {text!r}")
    return host, port


class LinkPublisher:
    """Stamps the header like ``shared.transport.Publisher``, sends one datagram to the peer and
    keeps the encoded bytes for the next batch/<key> put. Counters: ``sent`` (messages
    published), ``unconnected`` (no peer yet: not sent, still recorded), ``send_errors``,
    ``deferred_dropped`` (messages of batches the Bus's sender refused)."""

    __slots__ = (
        "_link",
        "_tag",
        "_seq",
        "_source",
        "_has_header",
        "_items",
        "_stamps",
        "_batch_pub",
        "_batch_size",
        "key",
        "topic",
        "sent",
        "unconnected",
        "send_errors",
        "deferred_dropped",
    )

    def __init__(self, link: LowLevelLink, topic: Topic) -> None:
        bus = link.bus
        self._link = link
        self._tag = schema_tag(topic)
        self._seq = 0
        self._source = bus.name
        self._has_header = msgs.has_header(topic.msg_type)
        self._items: list[bytes] = []
        self._stamps: list[int] = []
        self._batch_pub = bus.publisher(topics.batch_of(topic), deferred=True)
        self._batch_size = link.config.batch_size
        self.key = bus.key(topic.key)
        self.topic = topic
        self.sent = 0
        self.unconnected = 0
        self.send_errors = 0
        self.deferred_dropped = 0

    def publish(self, msg: Message, *, cause: Any = None, plan: Any = None, sim_time_s: float | None = None) -> int:
        stamp = time.monotonic_ns()
        if self._has_header:
            self._seq += 1
            stamp_header(msg.header, self._seq, stamp, self._source, cause, plan, sim_time_s)
        payload = msg.SerializeToString()
        link = self._link
        if link.connected:
            try:
                link.sock.send(self._tag + payload)
            except OSError:  # peer gone (ECONNREFUSED after an ICMP) or buffer full: a counted loss
                self.send_errors += 1
        else:
            self.unconnected += 1
        self.sent += 1
        self._items.append(payload)
        self._stamps.append(stamp)
        if len(self._items) >= self._batch_size:
            self.flush()
        return stamp

    def flush(self) -> None:
        """Hand the pending messages to the Bus's sender thread as one Batch (never waits here)."""
        items = self._items
        if not items:
            return
        # a new message each time: upb keeps the bytes ever assigned to a message in its arena
        # until the message dies, so clearing and refilling one Batch grew by every item sent
        b = msgs.Batch(items=items, stamp_ns=self._stamps)
        n = len(items)
        self._items = []
        self._stamps = []
        before = self._batch_pub.deferred_dropped
        self._batch_pub.publish(b)
        if self._batch_pub.deferred_dropped != before:
            self.deferred_dropped += n


class LowLevelLink:
    """One end of the link: a UDP socket, the rendezvous with ``peer``, typed publish/subscribe.

    ``subscribe`` one topic (the peer sends one); receive with ``start_receiver()`` (a thread that
    blocks in ``recv`` and runs the callback, like Zenoh's receive thread) or ``poll()`` from a
    fixed-rate loop (drains what arrived, no thread wake-up at all).
    """

    def __init__(self, bus: Bus, peer: str, config: LinkConfig | None = None) -> None:
        self.bus = bus
        self.peer = peer
        self.config = config or LinkConfig()
        self.config.validate()
        self.counters: Counters = bus.counters
        host, port = parse_address(self.config.bind, "link.bind")
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, self.config.rcvbuf_bytes)
            self.sock.bind((host, port))
            self.sock.setsockopt(socket.SOL_SOCKET, SO_TIMESTAMPNS, 1)
        except OSError as exc:
            self.sock.close()
            raise OSError(f"link: cannot bind {self.config.bind}: {exc.strerror}") from None
        bound = self.sock.getsockname()
        self.address = f"{bound[0]}:{bound[1]}"
        self.session = int.from_bytes(os.urandom(8), "little") >> 1
        self.connected = False
        self.peer_address = ""
        self.peer_session = 0
        self.peer_changes = 0  # connects to a new peer address (a restarted peer counts once)
        self.received = 0
        self.wrong_schema = 0
        #: CLOCK_MONOTONIC ns at which the datagram being delivered arrived (for the callback's
        #: latency figures: with poll() the kernel's receive stamp, not the time of the poll)
        self.arrival_ns = 0
        self.publishers: list[LinkPublisher] = []
        self._intake: Intake | None = None
        self._tag = b""
        self._closed = False
        self._receiver: threading.Thread | None = None
        self._offer = msgs.LinkOffer(address=self.address, session=self.session)
        self._offer_pub = bus.publisher(topics.link_offer(bus.name))
        self._wake = threading.Event()
        bus.subscribe(topics.link_offer(peer), self._on_offer)
        bus.register_input(self)
        self._offerer = threading.Thread(target=self._offer_loop, name=f"link-offer-{bus.name}", daemon=True)
        self._offerer.start()

    # -- rendezvous -------------------------------------------------------------
    def _offer_loop(self) -> None:
        period = self.config.offer_period_s
        while not self._closed:
            try:
                self._offer_pub.publish(self._offer)
            except Exception:  # noqa: BLE001 - a closing session; the next round or close() ends it
                self.counters.inc("link:offer_error")
            self._wake.wait(period)
            self._wake.clear()

    def _on_offer(self, offer: msgs.LinkOffer) -> bool:
        if offer.address == self.peer_address and offer.session == self.peer_session:
            return True
        try:
            host, port = parse_address(offer.address, "link offer")
        except ValueError:
            return False  # counted as rejected by the Intake
        if not ipaddress.ip_address(host).is_loopback or port == 0:
            return False
        try:
            self.sock.connect((host, port))
        except OSError:
            self.counters.inc("link:connect_error")
            return True
        self.peer_address, self.peer_session = offer.address, offer.session
        if self._intake is not None:
            self._intake.reset_sequence()  # a new peer process numbers from 1 again
        self.connected = True
        self.peer_changes += 1
        self._wake.set()  # answer with our own offer now: a restarted peer need not wait a period
        return True

    def wait_connected(self, timeout_s: float) -> bool:
        deadline = time.monotonic() + timeout_s
        while not self.connected and time.monotonic() < deadline:
            time.sleep(0.005)
        return self.connected

    # -- typed ports ------------------------------------------------------------
    def publisher(self, topic: Topic) -> LinkPublisher:
        pub = LinkPublisher(self, topic)
        self.publishers.append(pub)
        self.bus.publishers.append(pub)  # sent:<key> in diagnostics, like any publisher
        return pub

    def subscribe(self, topic: Topic, callback: Callable[[Any], Any], *, check_sequence: bool = True) -> Intake:
        if self._intake is not None:
            raise ValueError("a link end receives one topic (its peer sends one)")
        self._intake = Intake(self.bus.key(topic.key), topic, callback, self.counters, check_sequence)
        self.bus.subscribed.append(self._intake.key)
        self.bus.intakes.append(self._intake)
        self._tag = schema_tag(topic)
        return self._intake

    # -- receiving ----------------------------------------------------------------
    def _deliver(self, data: bytes) -> None:
        self.received += 1
        intake = self._intake
        if intake is None:
            return
        intake.received += 1
        if data[:TAG_BYTES] != self._tag:
            self.wrong_schema += 1
            intake.drop("wrong_schema", data[:TAG_BYTES].hex())
            return
        # one stream: the kernel delivers only the connected peer's datagrams, whatever they claim
        intake.accept(data[TAG_BYTES:], LINK_PEER)

    def start_receiver(self) -> None:
        """Receive on a thread of this process (the callback runs there)."""
        if self._receiver is None:
            self._receiver = threading.Thread(target=self._receive_loop, name=f"link-rx-{self.bus.name}", daemon=True)
            self._receiver.start()

    def _receive_loop(self) -> None:
        recv = self.sock.recv
        deliver = self._deliver
        now = time.monotonic_ns
        while not self._closed:
            try:
                data = recv(MAX_DATAGRAM)
                self.arrival_ns = now()
            except OSError:  # ECONNREFUSED (the peer's port closed) comes back on recv too
                if self._closed:
                    return
                self.counters.inc("link:recv_error")
                time.sleep(0.001)
                continue
            if not data:
                if self._closed:
                    return
                continue
            deliver(data)

    def poll(self) -> int:
        """Deliver every datagram that arrived since the last call, without blocking."""
        n = 0
        recvmsg = self.sock.recvmsg
        flags = socket.MSG_DONTWAIT
        offset = None
        while True:
            try:
                data, anc, _, _ = recvmsg(MAX_DATAGRAM, _ANC_SPACE, flags)
            except BlockingIOError:
                return n
            except OSError:
                self.counters.inc("link:recv_error")
                return n
            if offset is None:  # the kernel stamps CLOCK_REALTIME; the stack's stamps are monotonic
                offset = time.time_ns() - time.monotonic_ns()
            arrival = 0
            for level, kind, payload in anc:
                if level == socket.SOL_SOCKET and kind == SO_TIMESTAMPNS and len(payload) >= _TIMESPEC.size:
                    sec, nsec = _TIMESPEC.unpack_from(payload)
                    arrival = sec * 1_000_000_000 + nsec - offset
            self.arrival_ns = arrival or time.monotonic_ns()
            self._deliver(data)
            n += 1

    # -- lifecycle ----------------------------------------------------------------
    def counters_snapshot(self) -> dict[str, int]:
        out = {
            "link_connected": int(self.connected),
            "link_peer_changes": self.peer_changes,
            "link_received": self.received,
        }
        for p in self.publishers:
            rel = p.topic.key
            out[f"link_unconnected:{rel}"] = p.unconnected
            out[f"link_send_errors:{rel}"] = p.send_errors
        return out

    def close_inputs(self) -> None:
        """Stop receiving and put the last partial batches (Bus.close_subscribers calls this)."""
        if self._closed:
            return
        self._closed = True
        self._wake.set()
        try:
            self.sock.shutdown(socket.SHUT_RDWR)  # wakes a thread blocked in recv
        except OSError:
            pass
        if self._receiver is not None and self._receiver is not threading.current_thread():
            self._receiver.join(1.0)
        for p in self.publishers:
            p.flush()

    def close(self) -> None:
        self.close_inputs()
        self._offerer.join(1.0)
        self.sock.close()

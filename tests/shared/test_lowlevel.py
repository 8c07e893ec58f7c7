"""The low-level link over real UDP sockets and a real Zenoh router: rendezvous, delivery, the
receive rules an attacker tries first, restarts, and the recorder's batched copy."""

from __future__ import annotations

import select
import socket
import time

import pytest

from shared import msgs, topics
from shared.lowlevel import LinkConfig, LowLevelLink, parse_address, schema_tag
from shared.transport import Bus
from tests.conftest import wait_for, wait_matched


def command(n: int = 20) -> msgs.JointCommand:
    m = msgs.JointCommand()
    m.torque_nm.extend([0.5] * n)
    return m


@pytest.fixture
def ends(router_endpoint, namespace):
    """sim and wbc ends on their own Buses, connected to each other."""
    sim_bus, wbc_bus = Bus("sim", namespace=namespace), Bus("wbc", namespace=namespace)
    sim = LowLevelLink(sim_bus, "wbc", LinkConfig(enabled=True, batch_size=4))
    wbc = LowLevelLink(wbc_bus, "sim", LinkConfig(enabled=True, batch_size=4))
    assert sim.wait_connected(5.0) and wbc.wait_connected(5.0), "rendezvous over Zenoh failed"
    yield sim, wbc
    for link in (sim, wbc):
        link.close_inputs()
    sim_bus.close()
    wbc_bus.close()


def test_rendezvous_connects_each_end_to_the_others_address(ends):
    sim, wbc = ends
    assert sim.peer_address == wbc.address and wbc.peer_address == sim.address
    assert parse_address(sim.address)[0] == "127.0.0.1" and parse_address(sim.address)[1] > 0


def test_commands_arrive_in_order_with_the_header_stamped(ends):
    sim, wbc = ends
    got: list[msgs.JointCommand] = []
    sim.subscribe(topics.JOINT_COMMAND, got.append)
    sim.start_receiver()
    pub = wbc.publisher(topics.JOINT_COMMAND)
    cause = msgs.Header(seq=7, stamp_ns=99)
    for _ in range(50):
        pub.publish(command(), cause=cause, sim_time_s=0.25)
    assert wait_for(lambda: len(got) == 50)
    assert [m.header.seq for m in got] == list(range(1, 51))
    h = got[0].header
    assert h.source == "wbc" and h.cause_seq == 7 and h.cause_stamp_ns == 99 and h.sim_time_s == 0.25


def test_poll_drains_without_a_thread(ends):
    sim, wbc = ends
    got = []
    sim.subscribe(topics.JOINT_COMMAND, got.append)
    pub = wbc.publisher(topics.JOINT_COMMAND)
    for _ in range(5):
        pub.publish(command())
    assert wait_for(lambda: (sim.poll() or True) and len(got) == 5)
    assert sim.poll() == 0


def test_a_stranger_socket_cannot_inject(ends):
    """The sim's socket is connected to the WBC's address: the kernel drops other senders."""
    sim, wbc = ends
    got = []
    sim.subscribe(topics.JOINT_COMMAND, got.append)
    host, port = parse_address(sim.address)
    forged = command()
    forged.header.seq, forged.header.source = 10**12, "wbc"  # a forged sender and a huge seq
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        for _ in range(100):
            s.sendto(schema_tag(topics.JOINT_COMMAND) + forged.SerializeToString(), (host, port))
    # canary: the legitimate peer sends after the stranger; once its command is read, the forged
    # datagrams would have been read before it: none of them reached the socket
    wbc.publisher(topics.JOINT_COMMAND).publish(command())
    assert wait_for(lambda: (sim.poll() or True) and len(got) == 1)
    assert [m.header.seq for m in got] == [1] and sim.received == 1
    assert sim.poll() == 0 and len(got) == 1


def _raw_from_peer(wbc: LowLevelLink, data: bytes) -> None:
    wbc.sock.send(data)  # through the peer's own connected socket: what a compromised peer could send


def test_hostile_datagrams_from_the_peer_are_counted_drops(ends):
    sim, wbc = ends
    got = []
    intake = sim.subscribe(topics.JOINT_COMMAND, got.append)
    key = intake.key
    ok = command()
    ok.header.seq, ok.header.source = 5, "wbc"
    tag = schema_tag(topics.JOINT_COMMAND)
    _raw_from_peer(wbc, schema_tag(topics.ROBOT_STATE) + ok.SerializeToString())  # mislabelled schema
    _raw_from_peer(wbc, tag + b"\xff\xff\xff garbage")  # undecodable
    nan = command()
    nan.torque_nm[3] = float("nan")
    nan.header.seq = 6
    _raw_from_peer(wbc, tag + nan.SerializeToString())
    _raw_from_peer(wbc, tag + ok.SerializeToString())  # accepted
    _raw_from_peer(wbc, tag + ok.SerializeToString())  # replayed: duplicate
    old = command()
    old.header.seq, old.header.source = 3, "wbc"
    _raw_from_peer(wbc, tag + old.SerializeToString())  # out of order
    _raw_from_peer(wbc, b"")  # empty datagram
    assert wait_for(lambda: (sim.poll() or True) and sim.received >= 7)
    c = sim.counters
    assert [m.header.seq for m in got] == [5]
    assert c.get(f"{key}:wrong_schema") == 2  # the mislabelled one and the empty one
    assert c.get(f"{key}:decode_error") == 1
    assert c.get(f"{key}:non_finite") == 1
    assert c.get(f"{key}:duplicate") == 1
    assert c.get(f"{key}:out_of_order") == 1


def test_flood_is_bounded_and_the_link_recovers(ends):
    """10,000 datagrams at once: the kernel buffer overflows (drops, never a block) and the
    next messages after the flood are delivered."""
    sim, wbc = ends
    got = []
    sim.subscribe(topics.JOINT_COMMAND, got.append, check_sequence=False)
    pub = wbc.publisher(topics.JOINT_COMMAND)
    t0 = time.monotonic()
    for _ in range(10_000):
        pub.publish(command())
    assert time.monotonic() - t0 < 10.0  # sending never blocked on the receiver
    while sim.poll():
        pass
    assert 0 < len(got) <= 10_000
    n = len(got)
    pub.publish(command())
    assert wait_for(lambda: (sim.poll() or True) and len(got) == n + 1)


def test_a_restarted_peer_is_followed(router_endpoint, namespace):
    sim_bus = Bus("sim", namespace=namespace)
    sim = LowLevelLink(sim_bus, "wbc", LinkConfig(enabled=True))
    got = []
    sim.subscribe(topics.JOINT_COMMAND, got.append)
    sim.start_receiver()
    try:
        addresses = []
        for _ in range(2):  # the WBC process dies and a new one (new port, new session) starts
            wbc_bus = Bus("wbc", namespace=namespace)
            wbc = LowLevelLink(wbc_bus, "sim", LinkConfig(enabled=True))
            assert wbc.wait_connected(5.0)
            assert wait_for(lambda w=wbc: sim.peer_address == w.address)
            addresses.append(wbc.address)
            before = len(got)
            wbc.publisher(topics.JOINT_COMMAND).publish(command())  # seq 1 again: a restart, accepted
            assert wait_for(lambda b=before: len(got) == b + 1)
            wbc.close_inputs()
            wbc_bus.close()
        assert addresses[0] != addresses[1] and sim.peer_changes == 2
    finally:
        sim.close_inputs()
        sim_bus.close()


def test_everything_sent_reaches_the_batch_topic(ends, router_endpoint, namespace):
    """The recorder's copy: every message published, in order, in Batch messages, the partial
    last batch put when the inputs close."""
    sim, wbc = ends
    obs = Bus("observer", namespace=namespace)
    batches: list[msgs.Batch] = []
    obs.subscribe(topics.batch_of(topics.JOINT_COMMAND), batches.append)
    pub = wbc.publisher(topics.JOINT_COMMAND)
    wait_matched(pub._batch_pub)
    stamps = [pub.publish(command()) for _ in range(10)]  # 2 full batches of 4 + 2 pending
    wbc.close_inputs()
    try:
        assert wait_for(lambda: sum(len(b.items) for b in batches) == 10)
        items = [msgs.JointCommand.FromString(i) for b in batches for i in b.items]
        assert [m.header.seq for m in items] == list(range(1, 11))
        assert [s for b in batches for s in b.stamp_ns] == stamps
        assert pub.sent == 10 and pub.deferred_dropped == 0
    finally:
        obs.close()


def test_config_is_checked():
    with pytest.raises(ValueError, match="loopback"):
        LinkConfig(bind="10.0.0.1:0").validate()
    with pytest.raises(ValueError, match="link.bind"):
        LinkConfig(bind="localhost").validate()
    with pytest.raises(ValueError, match="batch_size"):
        LinkConfig(batch_size=0).validate()


def test_poll_reports_when_a_datagram_arrived_not_when_it_was_read(ends):
    sim, wbc = ends
    arrivals = []
    sim.subscribe(topics.JOINT_COMMAND, lambda m: arrivals.append(sim.arrival_ns))
    t_send = time.monotonic_ns()
    wbc.publisher(topics.JOINT_COMMAND).publish(command())
    assert select.select([sim.sock], [], [], 5.0)[0], "the datagram never arrived"
    time.sleep(0.05)  # timing under test: the loop reads it 50 ms after it arrived
    t_read = time.monotonic_ns()
    assert sim.poll() == 1
    assert t_send <= arrivals[0] < t_send + 20_000_000 < t_read  # within 20 ms of the send, before the read


def _rss_mb() -> float:
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * 4096 / 2**20


def test_publishing_through_the_link_does_not_grow_memory(ends):
    """A reused Batch message kept every item's bytes in its upb arena: ~0.7 kB per tick."""
    sim, wbc = ends
    pub = sim.publisher(topics.ROBOT_STATE)
    m = msgs.RobotState()
    m.joint_position_rad.extend([0.1] * 20)
    m.joint_velocity_radps.extend([0.2] * 20)
    for _ in range(5_000):
        pub.publish(m)
    sim.bus.sender.flush(5.0)
    before = _rss_mb()
    for _ in range(30_000):  # 30 s of 1 kHz states: the leak was ~20 MB of it
        pub.publish(m)
    sim.bus.sender.flush(5.0)
    assert _rss_mb() - before < 5.0

"""Typed transport over a real Zenoh router: delivery, validation drops, liveliness."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest
import zenoh

from shared import msgs, topics
from shared.transport import Bus, TransportError, load_zenoh_config, schema_of
from tests.conftest import robot_state, wait_for, wait_matched


@pytest.fixture
def pair(router_endpoint, namespace):
    a = Bus("alpha", namespace=namespace)
    b = Bus("beta", namespace=namespace)
    yield a, b
    a.close()
    b.close()


def state_msg():
    return robot_state()


def test_typed_delivery_fills_header(pair):
    a, b = pair
    got = []
    b.subscribe(topics.ROBOT_STATE, got.append)
    pub = a.publisher(topics.ROBOT_STATE)
    wait_matched(pub)
    cause = msgs.Header(seq=41, stamp_ns=123)
    for _ in range(3):
        pub.publish(state_msg(), cause=cause, sim_time_s=1.5)
    assert wait_for(lambda: len(got) == 3)
    assert [m.header.seq for m in got] == [1, 2, 3]
    h = got[0].header
    assert h.source == "alpha" and h.cause_stamp_ns == 123 and h.cause_seq == 41 and h.sim_time_s == 1.5
    assert h.stamp_ns > 0


def _rss_mb() -> float:
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * 4096 / 2**20


def test_republishing_one_message_does_not_grow_memory(pair):
    """The 1 kHz loops reuse one message per topic. upb keeps every string ever assigned to a
    message alive in its arena, so re-assigning the header's source on each publish leaked
    ~7 B per message (0.45 MB/min per 1 kHz publisher in the hour-long soak)."""
    a, _ = pair
    pub = a.publisher(topics.JOINT_COMMAND)
    m = msgs.JointCommand(torque_nm=[0.0] * 20)
    for _ in range(20_000):  # warm-up: allocator pools, zenoh buffers
        pub.publish(m, sim_time_s=0.5)
    before = _rss_mb()
    for i in range(200_000):
        m.for_tick = i
        pub.publish(m, sim_time_s=0.5)
    assert m.header.source == "alpha" and m.header.seq == 220_000
    assert _rss_mb() - before < 0.5  # the leak gave 1.5 MB here


def test_bad_inputs_are_dropped_and_counted(pair):
    a, b = pair
    got = []
    b.subscribe(topics.ROBOT_STATE, got.append)
    key = a.key(topics.ROBOT_STATE.key)
    good = a.publisher(topics.ROBOT_STATE)
    wrong_schema = a.raw_publisher(key, "digitnav.JointCommand")
    no_schema = a.raw_publisher(key, None)
    raw = a.raw_publisher(key, "digitnav.RobotState")
    wait_matched(good, wrong_schema, no_schema, raw)
    good.publish(state_msg())
    bad = state_msg()
    bad.joint_position_rad[3] = float("nan")
    good.publish(bad)
    inf = state_msg()
    inf.gt_base_position_m[2] = float("inf")
    good.publish(inf)
    wrong_schema.put(state_msg().SerializeToString())
    no_schema.put(b"hello")
    raw.put(b"\xff\xff\xff\xff")  # truncated varint: not a protobuf
    dup = state_msg()
    dup.header.seq = 1
    dup.header.source = "alpha"
    # a publisher that does not name itself is ordered by the header's source: its own stream,
    # apart from the good publisher's (entity-named) one; its replay is a duplicate
    raw.put(dup.SerializeToString())
    raw.put(dup.SerializeToString())
    assert wait_for(lambda: b.counters.get(f"{key}:duplicate") == 1)
    c = b.counters
    assert len(got) == 2
    assert c.get(f"{key}:non_finite") == 2
    assert c.get(f"{key}:wrong_schema") == 2
    assert c.get(f"{key}:decode_error") == 1


def test_rejecting_and_crashing_callbacks_are_counted_not_raised(pair):
    a, b = pair
    calls = []

    def handler(m):
        calls.append(m)
        if len(calls) == 1:
            return False
        raise RuntimeError("bug in handler")

    b.subscribe(topics.ROBOT_STATE, handler)
    pub = a.publisher(topics.ROBOT_STATE)
    wait_matched(pub)
    pub.publish(state_msg())
    pub.publish(state_msg())
    key = a.key(topics.ROBOT_STATE.key)
    assert wait_for(lambda: b.counters.get(f"{key}:handler_error") == 1)
    assert b.counters.get(f"{key}:rejected") == 1


def test_namespaces_are_isolated(router_endpoint, namespace):
    a = Bus("a", namespace=namespace + "_one")
    b = Bus("b", namespace=namespace + "_two")
    try:
        got, canary = [], []
        b.subscribe(topics.GOAL, got.append)
        a.subscribe(topics.GOAL, canary.append)  # the publisher's own namespace does hear it
        pub = a.publisher(topics.GOAL)
        wait_matched(pub)
        assert wait_for(lambda: (pub.publish(msgs.Goal(x_m=1.0)), canary)[1])
        assert got == []
    finally:
        a.close()
        b.close()


def test_liveliness_sees_a_killed_process(router_endpoint, namespace):
    b = Bus("watcher", namespace=namespace)
    seen = []
    b.watch_alive(lambda svc, alive: seen.append((svc, alive)))
    code = (
        "import time; from shared.transport import Bus; "
        f"bus = Bus('victim', namespace={namespace!r}); bus.declare_alive(); print('up', flush=True); "
        "time.sleep(60)"  # simulated hang: the child only has to stay alive until the test kills it
    )
    proc = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, text=True)
    try:
        assert proc.stdout.readline().strip() == "up"
        assert wait_for(lambda: ("victim", True) in seen, 5)
        assert "victim" in b.alive_services()
        proc.kill()
        assert wait_for(lambda: ("victim", False) in seen, 5)
    finally:
        proc.kill()
        proc.wait()
        b.close()


def test_config_errors_are_clear(tmp_path):
    bad = tmp_path / "bad.json5"
    bad.write_text("{ mode: ")
    with pytest.raises(TransportError, match="invalid JSON5"):
        load_zenoh_config(bad)
    with pytest.raises(TransportError, match="cannot read"):
        load_zenoh_config(tmp_path / "missing.json5")


def test_multicast_is_forced_off(tmp_path):
    cfg_file = tmp_path / "mc.json5"
    cfg_file.write_text('{ mode: "peer", scouting: { multicast: { enabled: true } } }')
    cfg = load_zenoh_config(cfg_file, router="tcp/127.0.0.1:1")
    assert cfg.get_json("scouting/multicast/enabled") == "false"


def test_shipped_configs_keep_payloads_off_shared_memory(tmp_path, router_endpoint):
    """Zenoh's shared-memory transport is off in every shipped config (docs/ARCHITECTURE.md "How
    processes talk"): a payload over its 3 KB threshold between two local sessions still goes over
    the link, and no pool appears in /dev/shm."""
    from shared.transport import DEFAULT_CONFIG

    shipped = sorted(DEFAULT_CONFIG.parent.glob("*.json5")) + sorted((DEFAULT_CONFIG.parent / "secure").glob("*.json5"))
    assert len(shipped) >= 14
    for path in shipped:
        assert load_zenoh_config(path, router=router_endpoint).get_json("transport/shared_memory/enabled") == "false", (
            path
        )
    before = set(Path("/dev/shm").glob("*.zenoh"))
    a, b = zenoh.open(load_zenoh_config(router=router_endpoint)), zenoh.open(load_zenoh_config(router=router_endpoint))
    try:
        got: list[int] = []
        b.declare_subscriber("shmcheck/x", lambda s: got.append(len(s.payload.to_bytes())))
        pub = a.declare_publisher("shmcheck/x")
        assert wait_for(lambda: (pub.put(b"x" * 5000), bool(got))[1], 5, poll_s=0.1)
        assert set(got) == {5000}
        assert set(Path("/dev/shm").glob("*.zenoh")) <= before
    finally:
        a.close()
        b.close()


def test_router_env_points_blank_configs_only(tmp_path, monkeypatch):
    """$DIGITNAV_ZENOH_ROUTER points the default config and the remote template (shared/zenoh/
    remote.json5, endpoints left empty); a config with its own endpoints keeps them."""
    from shared.transport import ENV_CONFIG, ENV_ROUTER, REMOTE_CONFIG

    monkeypatch.setenv(ENV_ROUTER, "tcp/10.77.2.1:7447")
    monkeypatch.delenv(ENV_CONFIG, raising=False)
    assert json.loads(load_zenoh_config().get_json("connect/endpoints")) == ["tcp/10.77.2.1:7447"]
    remote = load_zenoh_config(REMOTE_CONFIG)
    assert json.loads(remote.get_json("connect/endpoints")) == ["tcp/10.77.2.1:7447"]
    assert json.loads(remote.get_json("mode")) == "client"
    assert json.loads(remote.get_json("scouting/gossip/enabled")) is False
    own = tmp_path / "own.json5"
    own.write_text('{ mode: "client", connect: { endpoints: ["tcp/127.0.0.1:9"] } }')
    assert json.loads(load_zenoh_config(own).get_json("connect/endpoints")) == ["tcp/127.0.0.1:9"]


def test_schema_of_parses_encodings():
    assert schema_of("application/protobuf;digitnav.RobotState") == "digitnav.RobotState"
    assert schema_of("application/octet-stream") is None
    assert schema_of("application/protobuf") is None


@pytest.mark.realtime
def test_deferred_publisher_never_waits_on_a_stopped_subscriber(router_endpoint, namespace):
    """A BLOCK-class put waits while a subscriber's link is congested (Zenoh closes the link after
    5 s): from a 1 kHz loop that is a stalled robot. A deferred publisher hands the payload to the
    Bus's sender thread instead; a full sender refuses and counts, and nothing accepted is lost."""
    import os
    import signal

    code = (
        "import sys; from shared import topics; from shared.transport import Bus; "
        f"bus = Bus('slow', namespace={namespace!r}); n = [0]; last = [0]; "
        "bus.subscribe(topics.CROWD, lambda m: n.__setitem__(0, n[0] + 1) or last.__setitem__(0, m.header.seq)); "
        "print('up', flush=True)\n"
        "for line in sys.stdin: print(n[0], last[0], flush=True)"
    )
    proc = subprocess.Popen([sys.executable, "-c", code], stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
    bus = Bus("rt", namespace=namespace)

    def counts() -> tuple[int, int]:
        """(messages received, seq of the last one) in the subscriber."""
        proc.stdin.write("?\n")
        proc.stdin.flush()
        n, last = proc.stdout.readline().split()
        return int(n), int(last)

    def received() -> int:
        return counts()[0]

    try:
        assert proc.stdout.readline().strip() == "up"
        pub = bus.publisher(topics.CROWD, deferred=True)
        k = 250  # ~10 kB a message: a few thousand overflow the loopback buffers
        msg = msgs.CrowdState(id=range(k), x_m=[1.0] * k, y_m=[2.0] * k, vx_mps=[0.1] * k, vy_mps=[0.2] * k)
        msg.radius_m.extend([0.3] * k)
        assert wait_for(lambda: (pub.publish(msg), received())[1] > 0, 5)  # matched
        # puts before the route existed went nowhere: count them out of the balance. The sender
        # thread counts a put after it returns, so flush first; then wait until the last put so
        # far has arrived: the route is FIFO, so every earlier one that was routed arrived too
        assert bus.sender.flush(5.0)
        sent0, canary = pub.sent, msg.header.seq
        assert sent0 == canary and pub.deferred_dropped == 0
        assert wait_for(lambda: counts()[1] == canary, 5)
        got = received()
        before_match = sent0 - got
        assert 0 <= before_match < sent0, (sent0, got)
        os.kill(proc.pid, signal.SIGSTOP)
        # more than the sender's queue (4096) on top of what the links buffer (~2000 here, with
        # 4 MiB socket buffers): 6000 left the queue just short of full in 1 of 6 loaded runs
        n = 10_000
        for _ in range(n):
            pub.publish(msg)  # returns at once: the sender, not this loop, waits on the link
        assert pub.deferred_dropped > 0, (pub.sent, len(bus.sender._items))  # the sender was stuck
        assert pub.sent + len(bus.sender._items) + pub.deferred_dropped <= n + 100
        os.kill(proc.pid, signal.SIGCONT)
        assert bus.sender.flush(10.0)
        assert wait_for(lambda: received() == pub.sent - before_match, 10), (received(), pub.sent, before_match)
    finally:
        os.kill(proc.pid, signal.SIGCONT)
        proc.kill()
        proc.wait()
        bus.close()

"""The recorder process on a real Zenoh router: bad input, SIGTERM, SIGKILL + recover."""

from __future__ import annotations

import contextlib
import signal
import struct
import subprocess
import sys
import time
from pathlib import Path

from mcap.exceptions import EndOfFile
from mcap.records import Chunk, Message
from mcap.stream_reader import StreamReader, breakup_chunk

from shared import msgs, topics
from shared.mcap_io import McapFile, header_of, read_messages
from shared.topics import Topic
from shared.transport import Bus
from shared.transport_qos import QoS
from tests.recorder.util import REPO, start_recorder, stop, wait_received, wait_subscribed

BLOCKING_STATE = Topic("state/robot", msgs.RobotState, QoS.TELEMETRY)  # BLOCK: the test counts every message


def test_records_everything_and_counts_bad_payloads(router_endpoint: str, namespace: str, tmp_path: Path) -> None:
    rec = start_recorder(namespace, tmp_path)
    bus = Bus("test_pub", namespace=namespace)
    try:
        wait_subscribed(bus, bus.key("state/robot"), rec)
        good = bus.publisher(BLOCKING_STATE)
        cmd = bus.publisher(topics.JOINT_COMMAND)
        for i in range(50):
            h = msgs.RobotState(tick=i)
            good.publish(h)
            cmd.publish(msgs.JointCommand(torque_nm=[0.1] * 4, for_tick=i))
            time.sleep(0.001)  # pacing: commands are CONTROL (DROP): a rate, not a burst the link sheds
        bad = bus.raw_publisher(bus.key("state/robot"), "digitnav.RobotState", QoS.TELEMETRY)
        bad.put(b"\xff\xff\xff\xff not protobuf")
        # wrong type on a known key, and its field 1 is not a Header: recorded, counted bad_header
        bus.raw_publisher(bus.key("cmd/joint"), "digitnav.Diagnostics", QoS.TELEMETRY).put(b"\x08\x01")
        bus.raw_publisher(bus.key("vendor/blob"), "vendor.Unknown", QoS.TELEMETRY).put(b"\x08\x01\x10\x02")
        bus.session.put(bus.key("log/text"), "hello", encoding="text/plain")
        bus.session.put(bus.key("raw/empty"), b"")
        # heartbeats are excluded by configuration (counted, not recorded)
        bus.publisher(topics.heartbeat("test")).publish(msgs.Heartbeat(service="test"))
        wait_received(bus, 2 * 50 + 5)  # everything above but the (excluded) heartbeat has landed
    finally:
        out, err = stop(rec)
        bus.close()
    assert rec.returncode == 0, err
    assert "Traceback" not in err
    (path,) = sorted(tmp_path.glob("*.mcap"))
    got = read_messages(path)
    by_topic: dict[str, list] = {}
    for m in got:
        by_topic.setdefault(m.topic.removeprefix(namespace + "/"), []).append(m)
    assert [header_of(m.data).seq for m in by_topic["state/robot"][:50]] == list(range(1, 51))
    assert by_topic["state/robot"][-1].data == b"\xff\xff\xff\xff not protobuf"
    assert len(by_topic["cmd/joint"]) == 51
    assert {m.zenoh_encoding for m in by_topic["cmd/joint"]} == {
        "application/protobuf;digitnav.JointCommand",
        "application/protobuf;digitnav.Diagnostics",
    }
    assert by_topic["vendor/blob"][0].data == b"\x08\x01\x10\x02"
    assert by_topic["log/text"][0].data == b"hello" and by_topic["log/text"][0].zenoh_encoding == "text/plain"
    assert by_topic["raw/empty"][0].data == b""
    assert "diag/recorder" in by_topic  # it records its own diagnostics like everyone else's
    assert not any(t.startswith("health/") for t in by_topic)
    with McapFile(path) as f:
        counts = {k: int(v) for k, v in f.metadata()["digitnav.recorder"].items()}
    assert counts["received"] == counts["written"] == len(got)
    assert counts["dropped"] == 0
    assert counts["excluded"] >= 2  # the test's heartbeat and the recorder's own
    assert counts["bad_header"] == 2 and counts["unknown_schema"] == 1 and counts["non_protobuf"] == 2
    # header stamps became publish_time, receive time became log_time
    m = by_topic["state/robot"][0]
    assert m.publish_time_ns == header_of(m.data).stamp_ns <= m.log_time_ns


def largest_chunk(path: Path) -> int:
    """Messages in the fullest complete chunk of a (truncated) recording."""
    most = 0
    with path.open("rb") as fh, contextlib.suppress(EndOfFile, struct.error):
        for rec in StreamReader(fh, emit_chunks=True).records:
            if isinstance(rec, Chunk):
                most = max(most, sum(isinstance(r, Message) for r in breakup_chunk(rec)))
    return most


def test_sigkill_then_recover_loses_at_most_one_chunk(router_endpoint: str, namespace: str, tmp_path: Path) -> None:
    rate_hz = 2000
    flush_s = 0.1
    rec = start_recorder(namespace, tmp_path, "--quiet", "--set", f"flush_period_s={flush_s}")
    bus = Bus("test_pub", namespace=namespace)
    try:
        wait_subscribed(bus, bus.key("state/robot"), rec)
        pub = bus.publisher(BLOCKING_STATE)
        msg = msgs.RobotState()
        msg.joint_position_rad.extend([0.5] * 30)  # ~ 400 B
        t0 = time.monotonic()
        sent = 0
        while time.monotonic() - t0 < 1.5:
            due = int((time.monotonic() - t0) * rate_hz)
            while sent < due:
                pub.publish(msg)
                sent += 1
            time.sleep(0.001)  # pacing: publish at rate_hz on a 1 ms grid
        rec.send_signal(signal.SIGKILL)  # mid-stream: the publisher is still going at full rate
        rec.wait(timeout=10)
        sent_at_kill = sent
    finally:
        stop(rec)
        bus.close()
    (path,) = sorted(tmp_path.glob("*.mcap"))
    fixed = tmp_path / "fixed.mcap"
    done = subprocess.run(
        [sys.executable, "-m", "services.recorder", "recover", str(path), "-o", str(fixed)],
        cwd=REPO,
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert done.returncode == 0, done.stderr
    assert done.stdout.startswith("recovered ") and "messages" in done.stdout
    seqs = [header_of(m.data).seq for m in read_messages(fixed) if m.topic.endswith("/state/robot")]
    assert seqs == list(range(1, len(seqs) + 1)), "recovered messages must be a gap-free prefix"
    lost = sent_at_kill - len(seqs)
    bound = rate_hz * flush_s + largest_chunk(path)  # messages in 100 ms + one chunk of the killed file
    print(f"sent {sent_at_kill} recovered {len(seqs)} lost {lost} (bound {bound:.0f}); {done.stdout.strip()}")
    assert 0 <= lost <= bound

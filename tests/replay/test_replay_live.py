"""Record live, replay into another namespace, get the same message sequence back (real Zenoh)."""

from __future__ import annotations

import os
import subprocess
import sys
import threading
import time
from pathlib import Path

from shared import msgs
from shared.mcap_io import read_messages
from shared.topics import Topic
from shared.transport import Bus
from shared.transport_qos import QoS
from tests.conftest import wait_for
from tests.recorder.util import REPO, start_recorder, stop, wait_received, wait_subscribed

STATE = Topic("state/robot", msgs.RobotState, QoS.TELEMETRY)
COMMAND = Topic("cmd/joint", msgs.JointCommand, QoS.TELEMETRY)


def record_sample(namespace: str, outdir: Path) -> Path:
    """~0.4 s of robot state at 500 Hz and commands at 100 Hz, recorded by the real recorder."""
    rec = start_recorder(namespace, outdir, "--quiet")
    bus = Bus("test_pub", namespace=namespace)
    try:
        wait_subscribed(bus, bus.key("state/robot"), rec)
        state, cmd = bus.publisher(STATE), bus.publisher(COMMAND)
        for i in range(200):
            s = msgs.RobotState(tick=i)
            s.joint_position_rad.extend([i * 0.001] * 8)
            stamp = state.publish(s, sim_time_s=i * 0.002)
            if i % 5 == 0:
                c = msgs.JointCommand(for_tick=i, torque_nm=[0.5] * 8)
                c.header.cause_stamp_ns = stamp
                cmd.publish(c)
            time.sleep(0.002)  # pacing: states at 500 Hz, the recording's timing
        wait_received(bus, 240)
    finally:
        _, err = stop(rec)
        bus.close()
    assert rec.returncode == 0, err
    (path,) = sorted(outdir.glob("*.mcap"))
    return path


def test_replay_into_remapped_namespace_reproduces_the_sequence(
    router_endpoint: str, namespace: str, tmp_path: Path
) -> None:
    path = record_sample(namespace, tmp_path)
    recorded = [m for m in read_messages(path) if not m.topic.endswith("/diag/recorder")]
    assert len(recorded) == 240
    target = f"{namespace}_rp"
    got: list[tuple[str, str, bytes]] = []
    clocks: list[msgs.Clock] = []
    lock = threading.Lock()
    bus = Bus("test_sub", namespace=target)

    def on_sample(sample) -> None:
        key = str(sample.key_expr)
        with lock:
            if key.endswith("/clock"):
                clocks.append(msgs.Clock.FromString(sample.payload.to_bytes()))
            # everything but the replay's own diagnostics, events and heartbeats
            elif not key.startswith(tuple(f"{target}/{k}/" for k in ("diag", "events", "health"))):
                got.append((key, str(sample.encoding), sample.payload.to_bytes()))

    bus.raw_subscribe(f"{target}/**", on_sample)
    expected = [(m.topic.replace(namespace, target, 1), m.zenoh_encoding, m.data) for m in recorded]
    try:
        # the subscription reaches the router before the replay starts publishing: another
        # session (as the replay will be) sees it
        with Bus("probe", namespace=target) as probe:
            wait_subscribed(probe, probe.key("state/robot"))
        done = subprocess.run(
            [sys.executable, "-m", "services.replay", str(path), "--remap", f"{namespace}/={target}/",
             "--exclude", "*/diag/*", "--rate", "2", "--clock-hz", "50"],
            cwd=REPO, env=dict(os.environ, PYTHONPATH=str(REPO)), capture_output=True, text=True, timeout=60,
        )  # fmt: skip
        assert done.returncode == 0, done.stderr
        assert wait_for(lambda: len(got) >= len(expected)), (len(got), len(expected))
    finally:
        bus.close()
    assert "published 240 messages" in done.stdout
    for key in {k for k, _, _ in expected}:  # per key: exactly the recorded bytes, in order
        assert [x for x in got if x[0] == key] == [x for x in expected if x[0] == key]
    assert got == expected  # and across keys: both are CONTROL priority, so one ordered stream
    # the clock ran at the recording's sim time (0 .. 0.4 s) with the playback rate
    assert clocks and all(c.rate == 2.0 for c in clocks)
    sims = [c.sim_time_s for c in clocks]
    assert sims == sorted(sims) and 0.0 <= sims[-1] <= 0.5


def test_corrupt_chunk_mid_file_stops_with_one_line(router_endpoint: str, namespace: str, tmp_path: Path) -> None:
    from tests.replay.test_player import make_log

    path = make_log(tmp_path)
    data = bytearray(path.read_bytes())
    data[len(data) // 3] ^= 0xFF  # inside the chunk: the summary still reads, the chunk CRC fails
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(bytes(data))
    done = subprocess.run(
        [sys.executable, "-m", "services.replay", str(bad), "--namespace", namespace, "--rate", "20", "--quiet"],
        cwd=REPO, env=dict(os.environ, PYTHONPATH=str(REPO)), capture_output=True, text=True, timeout=60,
    )  # fmt: skip
    assert done.returncode != 0
    assert len(done.stderr.strip().splitlines()) == 1 and "Traceback" not in done.stderr, done.stderr
    assert "corrupt" in done.stderr or "crc" in done.stderr.lower()

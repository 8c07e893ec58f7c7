"""Recorder file side without Zenoh: schemas, channels, timestamps, rotation, recover, header decode."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from mcap.reader import make_reader
from mcap_protobuf.decoder import DecoderFactory

from services.recorder.config import RecorderConfig
from services.recorder.recover import RecoverError, recover
from services.recorder.writer import LogWriter
from shared import msgs
from shared.mcap_io import McapFile, McapReadError, file_descriptor_set, header_of, read_messages

ENC_STATE = "application/protobuf;digitnav.RobotState"
ENC_SCENE = "application/protobuf;foxglove.SceneUpdate"


def state_bytes(seq: int, stamp_ns: int, n_joints: int = 12) -> bytes:
    m = msgs.RobotState(tick=seq)
    m.header.seq = seq
    m.header.stamp_ns = stamp_ns
    m.header.source = "sim"
    m.joint_position_rad.extend([0.01 * seq] * n_joints)
    return m.SerializeToString()


def cfg_for(tmp_path: Path, **kw) -> RecorderConfig:
    return dataclasses.replace(RecorderConfig(output_dir=tmp_path), **kw)


def test_schemas_embedded_and_decodable_without_project_code(tmp_path: Path) -> None:
    w = LogWriter(cfg_for(tmp_path), "digit")
    for i in range(1, 11):
        w.write("digit/state/robot", state_bytes(i, 1000 + i), ENC_STATE, 5000 + i)
    scene = msgs.SceneUpdate()
    scene.entities.add(id="ped1", frame_id="world")
    w.write("digit/viz/scene", scene.SerializeToString(), ENC_SCENE, 6000)
    w.close()
    with open(w.path, "rb") as fh:
        reader = make_reader(fh, decoder_factories=[DecoderFactory()])
        decoded = list(reader.iter_decoded_messages())
        summary = reader.get_summary()
    assert [d.channel.topic for d in decoded] == ["digit/state/robot"] * 10 + ["digit/viz/scene"]
    first = decoded[0]
    assert first.schema.encoding == "protobuf" and first.channel.message_encoding == "protobuf"
    # The decoder built the classes from the embedded FileDescriptorSet (dependencies included).
    assert first.decoded_message.header.seq == 1
    assert decoded[-1].decoded_message.entities[0].id == "ped1"
    assert first.message.log_time == 5001 and first.message.publish_time == 1001 and first.message.sequence == 1
    assert summary is not None and summary.statistics.message_count == 11
    names = [f.name for f in file_descriptor_set(msgs.RobotState).file]
    assert names.index("shared/msgs/header.proto") < names.index("shared/msgs/robot.proto")


def test_foreign_and_garbage_payloads_are_recorded_and_counted(tmp_path: Path) -> None:
    w = LogWriter(cfg_for(tmp_path), "digit")
    w.write("digit/state/robot", b"\xff\xfe garbage", ENC_STATE, 10)  # bad bytes, known schema
    w.write("digit/x", b"\x08\x01", "application/protobuf;vendor.Unknown", 11)
    w.write("digit/log", b"hello", "text/plain", 12)
    w.write("digit/j", b'{"a": 1}', "application/json", 13)
    w.write("digit/raw", b"", "zenoh/bytes", 14)
    w.close()
    c = w.counters
    assert (c["written"], c["bad_header"], c["unknown_schema"], c["non_protobuf"]) == (5, 1, 1, 3)
    got = read_messages(w.path)
    assert [m.data for m in got] == [b"\xff\xfe garbage", b"\x08\x01", b"hello", b'{"a": 1}', b""]
    assert [m.zenoh_encoding for m in got] == [
        ENC_STATE,
        "application/protobuf;vendor.Unknown",
        "text/plain",
        "application/json",
        "zenoh/bytes",
    ]
    assert got[0].publish_time_ns == 10  # no parseable stamp: publish_time falls back to log_time


def test_rotation_by_size_keeps_every_message(tmp_path: Path) -> None:
    w = LogWriter(cfg_for(tmp_path, max_file_mb=0.02), "digit")
    for i in range(1, 2001):
        w.write("digit/state/robot", state_bytes(i, i), ENC_STATE, i)
        if i % 100 == 0:
            w.flush()
            w.rotate_if_due(i)
    w.close()
    assert len(w.files) > 3
    seqs = [header_of(m.data).seq for p in w.files for m in read_messages(p)]
    assert seqs == list(range(1, 2001))
    assert all(p.name.startswith("digit_") and p.suffix == ".mcap" for p in w.files)


def test_rotation_by_duration(tmp_path: Path) -> None:
    now = [0]
    w = LogWriter(cfg_for(tmp_path, max_file_duration_s=1.0), "digit", clock_ns=lambda: now[0])
    w.write("digit/a", state_bytes(1, 1), ENC_STATE, 1)
    assert not w.rotate_if_due(int(0.5e9))
    assert w.rotate_if_due(int(1.0e9))
    w.write("digit/a", state_bytes(2, 2), ENC_STATE, 2)
    w.close()
    assert [len(read_messages(p)) for p in w.files] == [1, 1]


def _chunked_file(tmp_path: Path, n: int, per_chunk: int) -> tuple[Path, list[int]]:
    """A finished file of ``n`` messages, a chunk closed every ``per_chunk``; returns (path, chunk record ends)."""
    w = LogWriter(cfg_for(tmp_path), "digit")
    for i in range(1, n + 1):
        w.write("digit/state/robot", state_bytes(i, i), ENC_STATE, i)
        if i % per_chunk == 0:
            w.flush()
    w.close()
    with McapFile(w.path) as f:
        ends = sorted(c.chunk_start_offset + c.chunk_length for c in f.summary.chunk_indexes)
    return w.path, ends


def test_recover_truncated_file_keeps_all_complete_chunks(tmp_path: Path) -> None:
    path, ends = _chunked_file(tmp_path, 500, 50)
    data = path.read_bytes()
    with pytest.raises(McapReadError, match="recover"):
        McapFile(_write(tmp_path / "cut.mcap", data[: ends[3] + 17]))
    for k, cut in enumerate([ends[0] - 1, ends[0] + 5, ends[3] + 17, ends[-1] - 3, ends[-1], len(data) - 1]):
        src = _write(tmp_path / f"cut{k}.mcap", data[:cut])
        res = recover(src, tmp_path / f"fixed{k}.mcap")
        expect = 50 * sum(1 for e in ends if e <= cut)  # every chunk whose record is whole
        assert res.messages == expect, (cut, res)
        assert res.complete == (cut == len(data) - 1)  # only the closing magic missing: footer read
        got = [header_of(m.data).seq for m in read_messages(tmp_path / f"fixed{k}.mcap")]
        assert got == list(range(1, expect + 1))
    res = recover(path, tmp_path / "intact.mcap")
    assert res.complete and res.messages == 500


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(cut=st.floats(0.0, 1.0), flip=st.integers(0, 2**31))
def test_recover_never_crashes_on_damage(tmp_path: Path, cut: float, flip: int) -> None:
    path = tmp_path / "base.mcap"
    if not path.exists():
        _chunked_file(tmp_path, 200, 20)[0].rename(path)
    data = bytearray(path.read_bytes())
    data = data[: max(8, int(len(data) * cut))]
    if len(data) > 40:  # flip one byte past the magic
        data[8 + flip % (len(data) - 8)] ^= 0xA5
    src = _write(tmp_path / "damaged.mcap", bytes(data))
    res = recover(src, tmp_path / "out.mcap")
    assert 0 <= res.messages <= 200
    assert len(read_messages(tmp_path / "out.mcap")) == res.messages


def test_recover_survives_a_chunk_claiming_an_impossible_length(tmp_path: Path) -> None:
    """A flipped byte once made a chunk's records length 1.2e19: the reader's read() raised
    OverflowError, which recover did not expect (found by the test above)."""
    import struct

    path, _ = _chunked_file(tmp_path, 200, 20)
    data = bytearray(path.read_bytes())
    pos = 8  # after the magic: opcode (1 byte), length (u64), content
    while data[pos] != 0x06:  # the first Chunk record
        pos += 9 + struct.unpack_from("<Q", data, pos + 1)[0]
    body = pos + 9
    comp_len = struct.unpack_from("<I", data, body + 28)[0]  # start, end, size (u64 x3), crc (u32)
    struct.pack_into("<Q", data, body + 32 + comp_len, 0xA500_0000_0000_00F2)  # records length
    res = recover(_write(tmp_path / "huge.mcap", bytes(data)), tmp_path / "out.mcap")
    assert res.stop_reason and res.messages == 0
    assert read_messages(tmp_path / "out.mcap") == []


def test_recover_rejects_non_mcap(tmp_path: Path) -> None:
    with pytest.raises(RecoverError, match="not an MCAP"):
        recover(_write(tmp_path / "x.mcap", b"hello world, not mcap"), tmp_path / "y.mcap")


def _write(path: Path, data: bytes) -> Path:
    path.write_bytes(data)
    return path


# -- header-only decode --------------------------------------------------------
@given(
    seq=st.integers(0, 2**64 - 1),
    stamp=st.integers(0, 2**64 - 1),
    cause=st.integers(0, 2**64 - 1),
    source=st.text(max_size=40),
    joints=st.lists(st.floats(allow_nan=True), max_size=30),
)
def test_header_of_matches_full_decode(seq: int, stamp: int, cause: int, source: str, joints: list[float]) -> None:
    m = msgs.JointCommand(torque_nm=joints, for_tick=seq)
    m.header.seq, m.header.stamp_ns, m.header.cause_stamp_ns, m.header.source = seq, stamp, cause, source
    h = header_of(m.SerializeToString())
    assert h == m.header


@given(st.binary(max_size=200))
def test_header_of_never_raises(data: bytes) -> None:
    h = header_of(data)
    assert h is None or isinstance(h, msgs.Header)


def test_header_of_field_order_independent() -> None:
    h = msgs.Header(seq=3, stamp_ns=99)
    tail = msgs.JointCommand(for_tick=4).SerializeToString()
    data = tail + b"\x0a" + bytes([h.ByteSize()]) + h.SerializeToString()  # header last on the wire
    assert header_of(data) == h
    assert header_of(msgs.JointCommand(for_tick=1).SerializeToString()) is None  # no header at all


def test_corrupt_inputs_raise_one_line_read_errors(tmp_path: Path) -> None:
    for name, data in {"empty": b"", "text": b"not an mcap file at all", "magic_only": b"\x89MCAP0\r\n"}.items():
        with pytest.raises(McapReadError) as info:
            McapFile(_write(tmp_path / f"{name}.mcap", data))
        assert "\n" not in str(info.value)
    with pytest.raises(McapReadError, match="cannot open"):
        McapFile(tmp_path / "missing.mcap")


ENC_BATCH = "application/protobuf;digitnav.Batch"


def test_a_batch_is_written_as_its_items_on_their_own_topic(tmp_path: Path) -> None:
    """The low-level link's batch/state/robot: each item a RobotState on state/robot, publish
    time from its header, log time spaced like the publish stamps, ending at the arrival."""
    w = LogWriter(cfg_for(tmp_path), "digit")
    b = msgs.Batch()
    for i in range(1, 6):
        b.items.append(state_bytes(i, 1_000_000 * i))
        b.stamp_ns.append(1_000_000 * i)
    w.write("digit/batch/state/robot", b.SerializeToString(), ENC_BATCH, 9_000_000)
    w.write("digit/batch/state/robot", b"\xff not a batch", ENC_BATCH, 9_500_000)  # kept as it came
    short = msgs.Batch(items=[state_bytes(9, 9)])  # no stamps: mismatched, kept as it came
    w.write("digit/batch/state/robot", short.SerializeToString(), ENC_BATCH, 9_600_000)
    w.close()
    got = list(read_messages(w.path))
    states = [m for m in got if m.topic == "digit/state/robot"]
    assert [msgs.RobotState.FromString(m.data).header.seq for m in states] == [1, 2, 3, 4, 5]
    assert [m.publish_time_ns for m in states] == [1_000_000 * i for i in range(1, 6)]
    assert [m.log_time_ns for m in states] == [5_000_000, 6_000_000, 7_000_000, 8_000_000, 9_000_000]
    assert states[0].schema_name == "digitnav.RobotState"
    assert [m.topic for m in got if m.topic != "digit/state/robot"] == ["digit/batch/state/robot"] * 2
    assert w.counters["batches"] == 1 and w.counters["bad_batch"] == 2 and w.counters["written"] == 7


def test_sequence_gaps_say_what_never_arrived(tmp_path: Path) -> None:
    """A gap in one publisher's header sequence is counted as missed and listed in the file; a
    restart (lower seq) starts the stream again; a forged jump is counted apart, not as loss."""
    w = LogWriter(cfg_for(tmp_path), "digit")
    for seq in (1, 2, 3, 7, 8):  # 4, 5, 6 lost on the way
        w.write("digit/state/robot", state_bytes(seq, 1000 + seq), ENC_STATE, 2000 + seq)
    for seq in (1, 2, 4):  # the publisher restarted, then lost 3
        w.write("digit/state/robot", state_bytes(seq, 5000 + seq), ENC_STATE, 6000 + seq)
    w.write("digit/state/robot", state_bytes(4 + 10**9, 9000, 1), ENC_STATE, 9001)  # an attacker's seq
    c = w.counters.as_dict()
    assert c["missed"] == 4 and c["seq_jumps"] == 1 and c["written"] == 9
    assert w.missed_by_stream == {("digit/state/robot", "sim"): 4}
    w.close({"written": c["written"]})
    meta = McapFile(w.files[0]).metadata()["digitnav.recorder.gaps"]
    assert meta["digit/state/robot from sim"] == "4"
    assert meta["gap 000"] == "digit/state/robot from sim: seq 4 x 3 before log_time 2007"
    assert meta["gap 001"].startswith("digit/state/robot from sim: seq 3 x 1")


def test_clock_offsets_go_into_the_file_for_the_latency_tool(tmp_path: Path) -> None:
    """What the recorder measured of other hosts' clocks is in every file it closes, and
    tools.latency maps those services' stamps with it (a damaged entry is skipped, not trusted)."""
    from tools.latency.__main__ import recorded_offsets

    w = LogWriter(cfg_for(tmp_path), "digit")
    w.write("digit/state/robot", state_bytes(1, 1000), ENC_STATE, 2000)
    w.clock_offsets.update({"sim": (-1_000_000_000_000, 3_000_000), "planner": (12, 400)})
    w.close({"written": 1})
    with McapFile(w.files[0]) as f:
        assert recorded_offsets(f) == {"sim": -1_000_000_000_000, "planner": 12}

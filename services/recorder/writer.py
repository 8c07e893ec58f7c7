"""The recorder's file side: rotating, chunked, compressed MCAP files (no threads, no Zenoh).

``LogWriter.write`` takes what the Zenoh callback captured (key, payload
bytes, encoding string, receive time) and appends it to the open chunk with
``log_time`` = receive time and ``publish_time`` = header stamp. ``flush``
force-closes the open chunk (the service calls it every ``flush_period_s``)
so a SIGKILL loses at most that chunk. Payloads are never decoded beyond the
header and never re-encoded.
"""

from __future__ import annotations

import os
import socket
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import IO

from mcap.writer import CompressionType, Writer

from services.recorder.config import RecorderConfig
from shared import topics
from shared.counters import Counters
from shared.mcap_io import CLOCK_METADATA, ZENOH_ENCODING_KEY, channel_spec, header_of, schema_data
from shared.msgs import Batch, has_header
from shared.transport import encoding_for

_COMPRESSION = {"zstd": CompressionType.ZSTD, "lz4": CompressionType.LZ4, "none": CompressionType.NONE}
PROFILE = "digitnav"  # MCAP profile string; the per-channel zenoh_encoding metadata is ours


@dataclass(slots=True)
class _Channel:
    id: int
    has_header: bool  # known schema with a digitnav.Header: publish_time from its stamp
    kind: str  # channel_spec kind: protobuf / unknown_schema / non_protobuf
    inner_key: str = ""  # a batch/<key> channel: its items are written on <ns>/<key> ...
    inner_encoding: str = ""  # ... with this encoding


#: the writer's counts, present (at 0) from the start so the diagnostics always list them
MAX_GAP = 1_000_000  # a larger seq jump is no loss this recorder could have seen (forged / corrupt)
MAX_GAPS_KEPT = 10_000  # gap records kept in memory (counts are always kept)
MAX_GAPS_LISTED = 100  # gap records in a file's metadata
GAPS_METADATA = "digitnav.recorder.gaps"
CLOCK_OFFSETS_METADATA = "digitnav.clock_offsets"  # service -> "offset_ns rtt_ns" (its clock minus log time's)
WRITER_COUNTERS = (
    "written",
    "bytes_in",
    "unknown_schema",
    "non_protobuf",
    "bad_header",
    "missed",  # messages a publisher sent that never arrived: gaps in its header sequence
    "seq_jumps",  # sequence jumps too large to be losses (a forged or corrupt seq): not counted as missed
    "write_errors",
    "files",
    "batches",  # batch/<key> messages unpacked into their items
    "bad_batch",  # batch/<key> messages recorded as they came (undecodable, mismatched)
)


def log_file_name(prefix: str, index: int, wall_time_s: float) -> str:
    """``<prefix>_<YYYY-mm-dd_HH-MM-SS.mmm>_<index>.mcap`` in local time (sortable)."""
    stamp = time.strftime("%Y-%m-%d_%H-%M-%S", time.localtime(wall_time_s))
    ms = int((wall_time_s % 1) * 1000)
    return f"{prefix}_{stamp}.{ms:03d}_{index:03d}.mcap"


class LogWriter:
    """One recording session: a sequence of MCAP files in ``cfg.output_dir``."""

    def __init__(
        self,
        cfg: RecorderConfig,
        namespace: str,
        *,
        clock_ns: Callable[[], int] = time.monotonic_ns,
        on_new_file: Callable[[Path], None] | None = None,
    ) -> None:
        self.cfg = cfg
        self.namespace = namespace
        self.prefix = cfg.file_prefix or namespace.replace("/", "_")
        self.counters = Counters(*WRITER_COUNTERS)
        self.files: list[Path] = []
        self._clock_ns = clock_ns
        self._on_new_file = on_new_file
        self._max_bytes = int(cfg.max_file_mb * 2**20)
        self._max_duration_ns = int(cfg.max_file_duration_s * 1e9)
        self._writer: Writer | None = None
        self._fh: IO[bytes] | None = None
        self._channels: dict[tuple[str, str], _Channel] = {}
        self._schemas: dict[str, int] = {}
        self._file_start_ns = 0
        self._file_messages = 0
        #: (key, publisher) -> last header seq; and what went missing: (key, publisher) -> messages
        self._last_seq: dict[tuple[str, str], int] = {}
        self.missed_by_stream: dict[tuple[str, str], int] = {}
        self.gaps: list[tuple[str, str, int, int, int]] = []  # key, publisher, first missing seq, count, recv_ns
        #: service -> (offset_ns, rtt_ns) of its clock against this process's (set by the recorder)
        self.clock_offsets: dict[str, tuple[int, int]] = {}
        cfg.output_dir.mkdir(parents=True, exist_ok=True)
        self._open()

    # -- files ----------------------------------------------------------------
    def _open(self) -> None:
        index = len(self.files)
        path = self.cfg.output_dir / log_file_name(self.prefix, index, time.time())
        n = 1
        while path.exists():  # two recorders with one prefix in the same millisecond
            path = path.with_name(f"{path.stem}-{n}.mcap")
            n += 1
        self._fh = path.open("wb")
        self._writer = Writer(
            self._fh, chunk_size=self.cfg.chunk_size_bytes, compression=_COMPRESSION[self.cfg.compression]
        )
        self._writer.start(profile=PROFILE, library="digitnav-recorder")
        self._writer.add_metadata(
            CLOCK_METADATA,
            {
                "log_time_clock": "CLOCK_MONOTONIC",
                "publish_time": "header stamp_ns (CLOCK_MONOTONIC), else log_time",
                "unix_minus_monotonic_ns": str(time.time_ns() - time.monotonic_ns()),
                "namespace": self.namespace,
                "key_expr": f"{self.namespace}/{self.cfg.key_expr}",
                "host": socket.gethostname(),
                "pid": str(os.getpid()),
                "file_index": str(index),
            },
        )
        self._fh.flush()
        self._channels.clear()
        self._schemas.clear()
        self._file_start_ns = self._clock_ns()
        self._file_messages = 0
        self.files.append(path)
        self.counters.inc("files")
        if self._on_new_file is not None:
            self._on_new_file(path)

    def _close(self, final_counters: dict[str, int] | None = None) -> None:
        if self._writer is None:
            return
        assert self._fh is not None
        try:
            if final_counters:
                self._writer.add_metadata("digitnav.recorder", {k: str(v) for k, v in final_counters.items()})
            if self.missed_by_stream:
                self._writer.add_metadata(GAPS_METADATA, self.gap_summary())
            if self.clock_offsets:
                offsets = dict(self.clock_offsets)  # set from another thread: a copy
                self._writer.add_metadata(CLOCK_OFFSETS_METADATA, {k: f"{o} {r}" for k, (o, r) in offsets.items()})
            self._writer.finish()
            self._fh.flush()
            if self.cfg.fsync:
                os.fsync(self._fh.fileno())
        finally:
            self._fh.close()
            self._writer = None
            self._fh = None

    def rotate_if_due(self, now_ns: int) -> bool:
        """Start a new file when the size or duration limit is reached; True if it rotated."""
        if self._fh is None or self._file_messages == 0:
            return False
        too_big = self._max_bytes and self._fh.tell() >= self._max_bytes
        too_old = self._max_duration_ns and now_ns - self._file_start_ns >= self._max_duration_ns
        if too_big or too_old:
            self._close()
            self._open()
            return True
        return False

    @property
    def path(self) -> Path:
        return self.files[-1]

    # -- messages -------------------------------------------------------------
    def _register(self, key: str, encoding: str) -> _Channel:
        assert self._writer is not None
        spec = channel_spec(encoding)
        schema_id = 0
        if spec.schema_cls is not None and spec.schema_name is not None:
            schema_id = self._schemas.get(spec.schema_name, 0)
            if not schema_id:
                schema_id = self._writer.register_schema(spec.schema_name, "protobuf", schema_data(spec.schema_cls))
                self._schemas[spec.schema_name] = schema_id
        cid = self._writer.register_channel(
            topic=key,
            message_encoding=spec.message_encoding,
            schema_id=schema_id,
            metadata={ZENOH_ENCODING_KEY: encoding},
        )
        ch = _Channel(cid, spec.schema_cls is not None and has_header(spec.schema_cls), spec.kind)
        prefix = f"{self.namespace}/"
        inner = topics.batched_topic(key[len(prefix) :]) if key.startswith(prefix) else None
        if inner is not None and spec.schema_cls is Batch:
            ch.inner_key = f"{prefix}{inner.key}"
            ch.inner_encoding = str(encoding_for(inner.schema))
        self._channels[(key, encoding)] = ch
        return ch

    def _write_batch(self, ch: _Channel, payload: bytes, recv_ns: int) -> bool:
        """Write a batch's items on their own topic; False = not a valid batch (recorded as is).

        Log time of item i: the batch's arrival minus how much earlier than the last item it was
        published (clipped to the last 10 s): the arrival it would have had as its own message.
        """
        try:
            batch = Batch.FromString(payload)
        except Exception:  # noqa: BLE001 - any decode failure: keep the bytes, count it
            return False
        items, stamps = batch.items, batch.stamp_ns
        if len(items) != len(stamps) or not items:
            return False
        last = stamps[-1]
        key, enc = ch.inner_key, ch.inner_encoding
        for item, stamp in zip(items, stamps, strict=True):
            self.write(key, item, enc, recv_ns - min(max(last - stamp, 0), 10_000_000_000))
        self.counters.inc("batches")
        return True

    def write(self, key: str, payload: bytes, encoding: str, recv_ns: int) -> None:
        """Append one received message to the open chunk (OSError propagates to the caller)."""
        ch = self._channels.get((key, encoding))
        if ch is None:
            ch = self._register(key, encoding)
        if ch.inner_key:
            if self._write_batch(ch, payload, recv_ns):
                return
            self.counters.inc("bad_batch")
        c = self.counters
        publish_ns = recv_ns
        seq = 0
        if ch.has_header:
            h = header_of(payload)
            if h is None or h.stamp_ns == 0:
                c.inc("bad_header")
            else:
                publish_ns = h.stamp_ns
                seq = h.seq & 0xFFFFFFFF
                self._track(key, h.source, h.seq, recv_ns)
        elif ch.kind == "unknown_schema":
            c.inc("unknown_schema")
        elif ch.kind == "non_protobuf":
            c.inc("non_protobuf")
        assert self._writer is not None
        self._writer.add_message(ch.id, recv_ns, payload, publish_ns, seq)
        self._file_messages += 1
        c.inc("written")
        c.inc("bytes_in", len(payload))

    def _track(self, key: str, source: str, seq: int, recv_ns: int) -> None:
        """Count what a gap in one publisher's sequence says was lost before it reached us.
        A lower seq is that publisher restarted (or a replay): the stream starts again."""
        stream = (key, source)
        last = self._last_seq.get(stream)
        self._last_seq[stream] = seq
        if last is None or seq <= last + 1:
            return
        missing = seq - last - 1
        if missing > MAX_GAP:
            self.counters.inc("seq_jumps")
            return
        self.counters.inc("missed", missing)
        self.missed_by_stream[stream] = self.missed_by_stream.get(stream, 0) + missing
        if len(self.gaps) < MAX_GAPS_KEPT:
            self.gaps.append((key, source, last + 1, missing, recv_ns))

    def gap_summary(self) -> dict[str, str]:
        """MCAP metadata ``digitnav.recorder.gaps``: per stream, the messages that never arrived,
        and the first gaps (first missing seq x count @ the receive time of the one after)."""
        out = {f"{key} from {src or '?'}": str(n) for (key, src), n in sorted(self.missed_by_stream.items())}
        for i, (key, src, first, n, recv_ns) in enumerate(self.gaps[:MAX_GAPS_LISTED]):
            out[f"gap {i:03d}"] = f"{key} from {src or '?'}: seq {first} x {n} before log_time {recv_ns}"
        return out

    def flush(self) -> None:
        """Close the open chunk and hand everything to the OS (survives a process kill)."""
        if self._writer is None:
            return
        assert self._fh is not None
        self._writer.flush()
        if self.cfg.fsync:
            os.fsync(self._fh.fileno())

    def close(self, final_counters: dict[str, int] | None = None) -> None:
        self._close(final_counters)

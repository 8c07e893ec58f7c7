"""MCAP helpers shared by the recorder, the replay and the latency tool.

- Schemas: a protobuf message class becomes an MCAP schema whose data is a
  ``FileDescriptorSet`` holding its .proto file and every dependency
  (topologically ordered), so Foxglove and the ``mcap`` CLI decode the log
  without this project's code.
- Channels: one per (key, Zenoh encoding). The Zenoh encoding string is kept
  in the channel metadata (``zenoh_encoding``) so a replay republishes the
  bytes exactly as they were received.
- Headers: ``header_of`` decodes only field 1 (``digitnav.Header``) of a
  payload, without parsing the rest (a 1 kHz RobotState is mostly doubles the
  tools never look at).
- Reading: ``open_mcap`` / ``iter_messages`` turn every failure of the
  ``mcap`` package (bad magic, truncated records, bad compression, CRC) into
  one ``McapReadError`` with a one-line message.

Time base: the recorder writes ``log_time`` = receive time and
``publish_time`` = header ``stamp_ns``, both CLOCK_MONOTONIC ns (the clock of
every header), so latencies are differences within one clock. The file's
``digitnav.clock`` metadata record carries the offset to UNIX time.
"""

from __future__ import annotations

import dataclasses
import struct
import zlib
from collections.abc import Iterable, Iterator
from pathlib import Path
from typing import IO

import zstandard
from google.protobuf.descriptor_pb2 import FileDescriptorSet
from google.protobuf.message import DecodeError, Message
from mcap.exceptions import McapError
from mcap.reader import make_reader
from mcap.records import Channel, Schema
from mcap_protobuf.schema import build_file_descriptor_set

from shared import msgs
from shared.msgs.header_pb2 import Header

PROTOBUF = "protobuf"  # MCAP well-known schema and message encoding
ZENOH_ENCODING_KEY = "zenoh_encoding"  # channel metadata: the encoding the payload arrived with
CLOCK_METADATA = "digitnav.clock"
MCAP_MAGIC = b"\x89MCAP0\r\n"

# Zenoh encoding -> MCAP message encoding for the non-protobuf formats MCAP knows.
_WELL_KNOWN = {"application/json": "json", "application/cbor": "cbor", "application/cdr": "cdr"}


class McapReadError(ValueError):
    """An MCAP file is missing, unreadable, truncated or corrupt (one-line message)."""


# ---------------------------------------------------------------------------
# schemas
# ---------------------------------------------------------------------------
def file_descriptor_set(cls: type[Message]) -> FileDescriptorSet:
    """The .proto file of ``cls`` and all its imports, dependencies first (mcap_protobuf's builder)."""
    return build_file_descriptor_set(cls)


_SCHEMA_CACHE: dict[str, bytes] = {}


def schema_data(cls: type[Message]) -> bytes:
    """Serialized FileDescriptorSet for ``cls`` (cached: built once per type)."""
    name = cls.DESCRIPTOR.full_name
    data = _SCHEMA_CACHE.get(name)
    if data is None:
        data = _SCHEMA_CACHE[name] = file_descriptor_set(cls).SerializeToString()
    return data


@dataclasses.dataclass(frozen=True)
class ChannelSpec:
    """How one Zenoh encoding is written to MCAP."""

    message_encoding: str
    schema_name: str | None  # None: no schema (schema_id 0)
    schema_cls: type[Message] | None
    kind: str  # "protobuf" | "unknown_schema" | "non_protobuf"


def channel_spec(zenoh_encoding: str) -> ChannelSpec:
    """Map a Zenoh encoding string onto an MCAP channel.

    Known protobuf schemas get ``protobuf`` + embedded schema. A protobuf
    schema we have no descriptor for, or any other encoding, is still recorded
    but with schema_id 0 and the raw encoding string as the message encoding:
    claiming ``protobuf`` without a schema would make readers reject the file.
    """
    head, sep, schema = zenoh_encoding.partition(";")
    if head == "application/protobuf" and sep and schema:
        cls = msgs.MESSAGE_TYPES.get(schema)
        if cls is not None:
            return ChannelSpec(PROTOBUF, schema, cls, "protobuf")
        return ChannelSpec(zenoh_encoding, None, None, "unknown_schema")
    return ChannelSpec(_WELL_KNOWN.get(head, zenoh_encoding or "application/octet-stream"), None, None, "non_protobuf")


# ---------------------------------------------------------------------------
# header-only decode
# ---------------------------------------------------------------------------
_HEADER_TAG = 0x0A  # field 1, wire type 2 (length-delimited)


def _varint(data: bytes, i: int) -> tuple[int, int]:
    """Decode a varint at ``data[i]``; returns (value, next index). IndexError/ValueError if malformed."""
    shift = 0
    value = 0
    while True:
        b = data[i]
        i += 1
        value |= (b & 0x7F) << shift
        if b < 0x80:
            return value, i
        shift += 7
        if shift > 63:
            raise ValueError("varint too long")


def _find_field1(data: bytes) -> tuple[int, int] | None:
    """(start, end) of field 1 (length-delimited) by walking the wire format; None if absent."""
    i = 0
    n = len(data)
    found = None
    while i < n:
        tag, i = _varint(data, i)
        field, wire = tag >> 3, tag & 7
        if field == 0:
            raise ValueError("field number 0")
        if wire == 0:
            _, i = _varint(data, i)
        elif wire == 1:
            i += 8
        elif wire == 5:
            i += 4
        elif wire == 2:
            length, i = _varint(data, i)
            if field == 1:
                found = (i, i + length)  # last one wins, as protobuf merges
            i += length
        else:
            raise ValueError(f"wire type {wire}")
        if i > n:
            raise ValueError("truncated")
    return found


def header_of(data: bytes) -> Header | None:
    """The ``digitnav.Header`` (field 1) of a payload, without decoding the rest.

    None when the payload is malformed or has no header. Serializers write
    fields in number order, so the fast path is: tag 0x0A at byte 0, one
    varint length, parse those bytes only. Anything else falls back to a walk
    over the wire format.
    """
    try:
        if len(data) >= 2 and data[0] == _HEADER_TAG and data[1] < 0x80:
            start, end = 2, 2 + data[1]
            if end > len(data):
                return None
        else:
            span = _find_field1(data)
            if span is None:
                return None
            start, end = span
            if end > len(data):
                return None
        return Header.FromString(data[start:end])
    except (IndexError, ValueError, DecodeError, RuntimeError):
        return None


def stamp_of(data: bytes) -> int:
    """Header ``stamp_ns`` of a payload, 0 when there is none or it does not parse."""
    h = header_of(data)
    return h.stamp_ns if h is not None else 0


# ---------------------------------------------------------------------------
# reading
# ---------------------------------------------------------------------------
@dataclasses.dataclass(frozen=True)
class RecordedMessage:
    """One message of a log, as the tools need it."""

    topic: str
    zenoh_encoding: str  # what to republish it with
    schema_name: str | None
    log_time_ns: int
    publish_time_ns: int
    data: bytes


def zenoh_encoding_of(channel: Channel, schema: Schema | None) -> str:
    """The Zenoh encoding a channel's messages were received with (also for foreign MCAPs)."""
    enc = channel.metadata.get(ZENOH_ENCODING_KEY)
    if enc:
        return enc
    if channel.message_encoding == PROTOBUF and schema is not None:
        return f"application/protobuf;{schema.name}"
    for zenoh_enc, mcap_enc in _WELL_KNOWN.items():
        if channel.message_encoding == mcap_enc:
            return zenoh_enc
    return channel.message_encoding or "zenoh/bytes"


def _describe(exc: BaseException) -> str:
    text = str(exc).strip().splitlines()[0] if str(exc).strip() else ""
    name = type(exc).__name__
    if name == "EndOfFile" or isinstance(exc, struct.error):
        return "truncated (unexpected end of file); try 'python -m services.recorder recover'"
    return f"{name}: {text}" if text else name


# Everything the mcap package (and zstd/lz4/struct underneath) raises on bad data.
READ_ERRORS: tuple[type[BaseException], ...] = (
    McapError,
    zstandard.ZstdError,
    struct.error,
    zlib.error,
    ValueError,
    OverflowError,  # a length field beyond any index ("cannot fit 'int' into an index-sized integer")
    KeyError,
    IndexError,
    EOFError,
    OSError,
    RuntimeError,
    UnicodeDecodeError,
    AssertionError,
    MemoryError,
)


class McapFile:
    """A readable MCAP log opened and checked up front (magic, summary, footer)."""

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        try:
            self._fh: IO[bytes] = self.path.open("rb")
        except OSError as exc:
            raise McapReadError(f"{self.path}: cannot open: {exc.strerror}") from None
        try:
            head = self._fh.read(len(MCAP_MAGIC))
            if head != MCAP_MAGIC:
                what = "empty file" if not head else "bad magic"
                raise McapReadError(f"{self.path}: not an MCAP file ({what})")
            self._fh.seek(0)
            self._reader = make_reader(self._fh, validate_crcs=True)
            self.summary = self._reader.get_summary()
        except McapReadError:
            self._fh.close()
            raise
        except READ_ERRORS as exc:
            self._fh.close()
            raise McapReadError(f"{self.path}: unreadable MCAP: {_describe(exc)}") from None
        if self.summary is None:
            self._fh.close()
            raise McapReadError(
                f"{self.path}: MCAP has no summary (recording cut short?); "
                "repair it with 'python -m services.recorder recover'"
            )

    def close(self) -> None:
        self._fh.close()

    def __enter__(self) -> McapFile:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    @property
    def topics(self) -> list[str]:
        assert self.summary is not None
        return sorted({c.topic for c in self.summary.channels.values()})

    @property
    def message_count(self) -> int:
        stats = self.summary.statistics if self.summary else None
        return stats.message_count if stats else 0

    @property
    def time_range_ns(self) -> tuple[int, int]:
        stats = self.summary.statistics if self.summary else None
        if stats is None or stats.message_count == 0:
            return 0, 0
        return stats.message_start_time, stats.message_end_time

    def metadata(self) -> dict[str, dict[str, str]]:
        """Metadata records by name (a later record with the same name wins)."""
        out: dict[str, dict[str, str]] = {}
        try:
            for m in self._reader.iter_metadata():
                out[m.name] = dict(m.metadata)
        except READ_ERRORS as exc:
            raise McapReadError(f"{self.path}: unreadable metadata: {_describe(exc)}") from None
        return out

    def messages(
        self,
        topics: Iterable[str] | None = None,
        start_ns: int | None = None,
        end_ns: int | None = None,
    ) -> Iterator[RecordedMessage]:
        """Messages in log-time order; ``[start_ns, end_ns)`` on log time."""
        enc_cache: dict[int, tuple[str, str | None]] = {}
        try:
            it = self._reader.iter_messages(
                topics=list(topics) if topics is not None else None,
                starting_at=start_ns,
                ending_before=end_ns,
                log_time_order=True,
            )
            for schema, channel, message in it:
                info = enc_cache.get(channel.id)
                if info is None:
                    info = enc_cache[channel.id] = (
                        zenoh_encoding_of(channel, schema),
                        schema.name if schema is not None else None,
                    )
                yield RecordedMessage(
                    channel.topic, info[0], info[1], message.log_time, message.publish_time, message.data
                )
        except READ_ERRORS as exc:
            raise McapReadError(f"{self.path}: corrupt MCAP data: {_describe(exc)}") from None


def iter_messages(path: str | Path, topics: Iterable[str] | None = None) -> Iterator[RecordedMessage]:
    """All messages of a file in log-time order (McapReadError on any problem)."""
    with McapFile(path) as f:
        yield from f.messages(topics)


def read_messages(path: str | Path, topics: Iterable[str] | None = None) -> list[RecordedMessage]:
    return list(iter_messages(path, topics))


def decode(msg: RecordedMessage) -> Message | None:
    """Full protobuf decode of a recorded message with a known schema; None if it does not parse."""
    cls = msgs.MESSAGE_TYPES.get(msg.schema_name or "")
    if cls is None:
        return None
    try:
        return cls.FromString(msg.data)
    except (DecodeError, ValueError, RuntimeError):
        return None


__all__ = [
    "CLOCK_METADATA",
    "PROTOBUF",
    "READ_ERRORS",
    "ZENOH_ENCODING_KEY",
    "ChannelSpec",
    "McapFile",
    "McapReadError",
    "RecordedMessage",
    "channel_spec",
    "decode",
    "file_descriptor_set",
    "header_of",
    "iter_messages",
    "read_messages",
    "schema_data",
    "stamp_of",
    "zenoh_encoding_of",
]

"""Episode digest: one sha256 that says whether two recorded runs of an episode are identical.

A deterministic episode (lockstep) run twice must produce the same messages. The MCAP files of
the two runs still differ byte for byte (wall-clock stamps, arrival order, a random namespace per
episode, chunking, file names), so the digest hashes what the episode computed and nothing else.

What it covers:

- Every recorded topic, named by its key relative to the namespace (``state/robot``, not
  ``<namespace>/state/robot``), except those in ``EXCLUDED_TOPICS``: per-process bookkeeping
  whose content is wall-clock by nature (diagnostics, heartbeats, link offers, clocks, batch
  wrappers, lockstep joins, the launcher's and the recorder's events).
- Every message of those topics, decoded with its recorded schema and re-serialized
  deterministically after clearing the fields in ``WALL_CLOCK_FIELDS``: in the ``header``
  (``digitnav.Header``) of every message that has one, ``stamp_ns``, ``cause_stamp_ns`` and
  ``plan_stamp_ns``; ``digitnav.GaitStatus.compute_time_us``;
  ``digitnav.StepCommand.solve_time_us``. Everything else counts, the rest of the header
  included (``seq``, ``sim_time_s``, ``cause_seq``, ``source``), and so do the Foxglove
  SceneUpdate entity timestamps, which the sim sets from simulation time.
- A message whose schema is known but whose bytes do not parse is hashed as its raw bytes and
  counted in ``EpisodeDigest.undecodable``; a message without a known schema (foreign protobuf,
  JSON, text) is hashed as its raw bytes.

Order: on a topic, messages with a digitnav header and ``seq > 0`` are sorted by
(``header.source``, ``header.seq``), so the interleaving of several publishers in arrival order
does not matter, but a lost, duplicated or changed message does. The others follow in log order.

Hashes: a topic's digest is sha256 over its messages, each as its length (8 bytes little-endian)
then its bytes. The episode digest is sha256 over the topics sorted by relative name, each as
the name's UTF-8 bytes, ``b"\\0"``, its message count (8 bytes little-endian), its 32-byte digest.

What it leaves out: the excluded topics; the cleared fields; MCAP log and publish times, channel
ids, chunking, compression, file names and metadata records; the namespace.
"""

from __future__ import annotations

import dataclasses
import hashlib
from collections.abc import Iterator, Sequence
from pathlib import Path

from google.protobuf.message import Message

from shared import msgs
from shared.mcap_io import CLOCK_METADATA, McapFile, McapReadError, decode

#: Relative keys left out of the digest. An entry ending in "/" is a prefix; any other entry is
#: a key, matched as itself or as the parent of deeper keys ("clock" matches "clock/sim").
EXCLUDED_TOPICS: tuple[str, ...] = (
    "diag/",  # Diagnostics: loop timing, latency percentiles, RSS, pid: the host, not the episode
    "health/",  # Heartbeats: sent on a wall-clock timer, so their count and progress are timing
    "link/",  # LinkOffer: a UDP port and a random session id per process start
    "clock",  # Clock and clock/<service> answers: some process's clock, not the episode's
    "batch/",  # Batch wrappers (the recorder writes their items on the item's own key; one kept as it came
    # is a wall-clock grouping carrying publish stamps)
    "lockstep/join/",  # LockstepJoin: repeated until the first tick, so its count is how long startup took
    "events/launcher",  # the launcher's supervision: process starts, exits, stalls
    "events/recorder",  # the recorder's lag alarms: its own wall-clock backlog
)

#: Fields cleared before hashing because they hold wall-clock time or a measured duration, by
#: full message name. The "digitnav.Header" entry applies to the ``header`` field of any message.
#: Types that are wholly wall-clock bookkeeping (Diagnostics, Heartbeat, Clock, LinkOffer, Batch,
#: LockstepJoin) need no entry: their topics are in EXCLUDED_TOPICS.
WALL_CLOCK_FIELDS: dict[str, tuple[str, ...]] = {
    "digitnav.Header": ("stamp_ns", "cause_stamp_ns", "plan_stamp_ns"),  # CLOCK_MONOTONIC publish times
    "digitnav.GaitStatus": ("compute_time_us",),  # the WBC's measured compute time
    "digitnav.StepCommand": ("solve_time_us",),  # the MPC's measured solve time
}

HEADER_TYPE = "digitnav.Header"


@dataclasses.dataclass(frozen=True)
class EpisodeDigest:
    """The digest of one episode's log: equal ``hex`` = the same episode, message for message."""

    hex: str  # sha256 of the episode, 64 hex digits
    topics: dict[str, tuple[int, str]]  # relative topic -> (message count, sha256 hex)
    messages: int  # messages hashed (excluded topics not counted)
    undecodable: int  # messages with a known schema whose bytes did not parse (hashed raw)

    @property
    def short(self) -> str:
        """First 16 hex digits: enough to tell episodes apart in a listing."""
        return self.hex[:16]

    def diff(self, other: EpisodeDigest) -> list[str]:
        """One line per topic whose count or content differs between ``self`` and ``other``."""
        out = []
        for topic in sorted(self.topics.keys() | other.topics.keys()):
            a, b = self.topics.get(topic), other.topics.get(topic)
            if a == b:
                continue
            if a is None:
                out.append(f"{topic}: only in the second ({b[0]} messages)")
            elif b is None:
                out.append(f"{topic}: only in the first ({a[0]} messages)")
            elif a[0] != b[0]:
                out.append(f"{topic}: {a[0]} vs {b[0]} messages")
            else:
                out.append(f"{topic}: same count ({a[0]}), different content")
        return out


def is_excluded(relative_key: str) -> bool:
    """True for a relative key that ``EXCLUDED_TOPICS`` leaves out of the digest."""
    for entry in EXCLUDED_TOPICS:
        if entry.endswith("/"):
            if relative_key.startswith(entry):
                return True
        elif relative_key == entry or relative_key.startswith(entry + "/"):
            return True
    return False


def log_files(paths: str | Path | Sequence[str | Path]) -> list[Path]:
    """The files of an episode: one file, every ``*.mcap`` of a folder by name (the recorder
    rotates files and their names sort in order), or a list of either, in that order."""
    items = [paths] if isinstance(paths, str | Path) else list(paths)
    out: list[Path] = []
    for item in items:
        p = Path(item)
        if p.is_dir():
            found = sorted(p.glob("*.mcap"))
            if not found:
                raise McapReadError(f"{p}: no *.mcap files in this folder")
            out.extend(found)
        elif p.exists():
            out.append(p)
        else:
            raise McapReadError(f"{p}: no such file or folder")
    if not out:
        raise McapReadError("no MCAP file given")
    return out


_CLEAR_CACHE: dict[type[Message], tuple[tuple[str, ...], bool]] = {}


def _clear_plan(cls: type[Message]) -> tuple[tuple[str, ...], bool]:
    """(fields of ``cls`` to clear, whether it has a ``header`` of type digitnav.Header)."""
    plan = _CLEAR_CACHE.get(cls)
    if plan is None:
        field = cls.DESCRIPTOR.fields_by_name.get("header")
        has_header = (
            field is not None and field.message_type is not None and field.message_type.full_name == HEADER_TYPE
        )
        plan = _CLEAR_CACHE[cls] = (WALL_CLOCK_FIELDS.get(cls.DESCRIPTOR.full_name, ()), has_header)
    return plan


def canonical(message: Message) -> tuple[bytes, tuple[str, int] | None]:
    """The message's bytes with the wall-clock fields cleared, and its (source, seq) when it has a
    digitnav header with seq > 0 (its place on the topic), else None. Modifies ``message``."""
    fields, has_header = _clear_plan(type(message))
    for name in fields:
        message.ClearField(name)
    key = None
    if has_header and message.HasField("header"):
        h = message.header
        if h.seq > 0:
            key = (h.source, h.seq)
        for name in WALL_CLOCK_FIELDS[HEADER_TYPE]:
            h.ClearField(name)
    return message.SerializeToString(deterministic=True), key


def _relative(topic: str, namespace: str | None) -> str:
    """The key below the namespace: the file's recorded namespace when the topic is under it,
    else everything after the first path component."""
    if namespace and topic.startswith(namespace + "/"):
        return topic[len(namespace) + 1 :]
    return topic.split("/", 1)[1] if "/" in topic else topic


@dataclasses.dataclass
class _Topic:
    sequenced: list[tuple[str, int, bytes]] = dataclasses.field(default_factory=list)  # source, seq, bytes
    unsequenced: list[bytes] = dataclasses.field(default_factory=list)  # log order

    def ordered(self) -> Iterator[bytes]:
        # ties (a restarted publisher repeats seqs) broken by content: no dependence on arrival order
        for _, _, data in sorted(self.sequenced):
            yield data
        yield from self.unsequenced


def _topic_digest(datas: Iterator[bytes]) -> tuple[int, bytes]:
    h = hashlib.sha256()
    n = 0
    for data in datas:
        h.update(len(data).to_bytes(8, "little"))
        h.update(data)
        n += 1
    return n, h.digest()


def episode_digest(paths: str | Path | Sequence[str | Path]) -> EpisodeDigest:
    """Digest of one episode's log: an MCAP file, a folder of rotated files, or a list of files.

    McapReadError (one line) when a path is missing, a folder holds no ``*.mcap`` or a file is
    not a readable MCAP.
    """
    by_topic: dict[str, _Topic] = {}
    undecodable = 0
    for path in log_files(paths):
        with McapFile(path) as f:
            namespace = f.metadata().get(CLOCK_METADATA, {}).get("namespace")
            for rec in f.messages():
                key = _relative(rec.topic, namespace)
                if is_excluded(key):
                    continue
                slot = by_topic.get(key)
                if slot is None:
                    slot = by_topic[key] = _Topic()
                if msgs.MESSAGE_TYPES.get(rec.schema_name or "") is None:
                    slot.unsequenced.append(rec.data)  # no schema of ours: the bytes are all there is
                    continue
                message = decode(rec)
                if message is None:
                    undecodable += 1
                    slot.unsequenced.append(rec.data)
                    continue
                data, order = canonical(message)
                if order is None:
                    slot.unsequenced.append(data)
                else:
                    slot.sequenced.append((order[0], order[1], data))
    episode = hashlib.sha256()
    table: dict[str, tuple[int, str]] = {}
    total = 0
    for key in sorted(by_topic):
        count, digest = _topic_digest(by_topic[key].ordered())
        episode.update(key.encode())
        episode.update(b"\0")
        episode.update(count.to_bytes(8, "little"))
        episode.update(digest)
        table[key] = (count, digest.hex())
        total += count
    return EpisodeDigest(episode.hexdigest(), table, total, undecodable)


__all__ = ["EXCLUDED_TOPICS", "WALL_CLOCK_FIELDS", "EpisodeDigest", "episode_digest", "is_excluded", "log_files"]

"""Recorder configuration (``services/recorder/config.toml``)."""

from __future__ import annotations

import dataclasses
from pathlib import Path

from shared.config import NON_NEGATIVE, Range

CONFIG_PATH = Path(__file__).with_name("config.toml")
COMPRESSIONS = ("zstd", "lz4", "none")


@dataclasses.dataclass(frozen=True)
class RecorderConfig:
    RANGES = {
        "chunk_size_bytes": Range(ge=1024),
        "flush_period_s": Range(ge=0.001, le=10.0),
        "max_file_mb": NON_NEGATIVE,  # 0 = never rotate by size
        "max_file_duration_s": NON_NEGATIVE,  # 0 = never rotate by duration
        "max_backlog": Range(ge=1),
        "clock_sync_period_s": NON_NEGATIVE,  # 0 = off
    }
    output_dir: Path = Path("logs")
    file_prefix: str = ""  # "" -> the namespace
    key_expr: str = "**"  # below the namespace; "**" = everything
    compression: str = "zstd"
    chunk_size_bytes: int = 1 << 20  # a chunk closes when full or at the flush timer, whichever first
    flush_period_s: float = 0.1  # force-close the open chunk this often: bounds the loss on SIGKILL
    fsync: bool = False  # flush() reaches the OS page cache, which survives a process kill; fsync for power loss
    max_file_mb: float = 0.0  # rotate when the file reaches this size (0: never)
    max_file_duration_s: float = 0.0  # rotate after this long (0: never)
    max_backlog: int = 500_000  # queued messages beyond this are dropped (bounds memory, ~200 MB at 400 B)
    # key prefixes (below the namespace) not recorded: heartbeats are best-effort supervision
    # chatter (DROP under congestion); what they reveal is recorded as events/launcher
    exclude: tuple[str, ...] = ("health/",)
    # measure every alive service's clock against ours this often (shared/clock_sync.py) and
    # write the offsets into each file (digitnav.clock_offsets): stamps from another host then
    # map into the log time's clock (tools.latency reads them). 0 = off: on one host every stamp
    # is already in the log's clock; a two-host stack turns it on for its recorder
    clock_sync_period_s: float = 0.0

    def validate(self) -> None:
        if self.compression not in COMPRESSIONS:
            raise ValueError(f"compression: must be one of {', '.join(COMPRESSIONS)}, got {self.compression!r}")
        for prefix in self.exclude:
            if not prefix or prefix.startswith("/"):
                raise ValueError(f"exclude: entries must be relative key prefixes, got {prefix!r}")
        if not self.key_expr or self.key_expr.startswith("/"):
            raise ValueError(f"key_expr: must be a relative key expression, got {self.key_expr!r}")

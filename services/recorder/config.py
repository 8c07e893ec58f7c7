"""Recorder configuration (``services/recorder/config.toml``)."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

CONFIG_PATH = Path(__file__).with_name("config.toml")
COMPRESSIONS = ("zstd", "lz4", "none")


@dataclasses.dataclass(frozen=True)
class RecorderConfig:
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

    def validate(self) -> None:
        if self.compression not in COMPRESSIONS:
            raise ValueError(f"compression must be one of {', '.join(COMPRESSIONS)}, got {self.compression!r}")
        if not (0.001 <= self.flush_period_s <= 10.0):
            raise ValueError(f"flush_period_s must be in [0.001, 10], got {self.flush_period_s}")
        if self.chunk_size_bytes < 1024:
            raise ValueError(f"chunk_size_bytes must be >= 1024, got {self.chunk_size_bytes}")
        for name in ("max_file_mb", "max_file_duration_s"):
            v = getattr(self, name)
            if v < 0 or not math.isfinite(v):
                raise ValueError(f"{name} must be >= 0 (0 disables), got {v}")
        if self.max_backlog < 1:
            raise ValueError(f"max_backlog must be >= 1, got {self.max_backlog}")
        for prefix in self.exclude:
            if not prefix or prefix.startswith("/"):
                raise ValueError(f"exclude entries must be relative key prefixes, got {prefix!r}")
        if not self.key_expr or self.key_expr.startswith("/"):
            raise ValueError(f"key_expr must be a relative key expression, got {self.key_expr!r}")

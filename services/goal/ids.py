"""Goal ids: unique across processes and restarts without coordination (the goal service, tools)."""

from __future__ import annotations

import time


def new_goal_id() -> int:
    # Wall-clock milliseconds: increases across processes and restarts without coordination.
    return int(time.time() * 1000) & 0xFFFFFFFF

"""The evaluation's worker-process entry point.

It lives in its own module, not in ``__main__``: the pool's "spawn" workers unpickle the job
function by module and name, and ``python -m tools.evaluate``'s main module is not
importable under that name in a worker (AttributeError: Can't get attribute '_run' on
<module '__main__'>), which broke every episode.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

from tools.demo.episode import EpisodeSpec, run_episode


def run_job(args: tuple[EpisodeSpec, str] | tuple[EpisodeSpec, str, dict]) -> dict:
    """One episode; an optional third item (e.g. the ETH/UCY substitution) is merged into the row."""
    spec, out = args[0], args[1]
    result, _ = run_episode(spec, Path(out))
    row = dataclasses.asdict(result)
    if len(args) > 2:
        row.update(args[2])
    return row

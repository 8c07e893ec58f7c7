"""The evaluation's worker-process entry point.

It lives in its own module, not in ``__main__``: the pool's "spawn" workers unpickle the job
function by module and name, and ``python -m tools.evaluate``'s main module is not
importable under that name in a worker (AttributeError: Can't get attribute '_run' on
<module '__main__'>), which broke every episode.
"""

from __future__ import annotations

import dataclasses
import os
import signal
from pathlib import Path

from tools.demo.episode import EpisodeSpec, run_episode
from tools.launch.launcher import die_with_parent

_stopping = False  # set by SIGINT/SIGTERM: finish (stop) the running episode, then exit


def _on_stop(_signum: int, _frame: object) -> None:
    global _stopping
    _stopping = True


def worker_init() -> None:
    """Pool worker start-up: die with the evaluation (even by SIGKILL), and on SIGINT/SIGTERM
    stop the running episode's stack and exit instead of taking the next job."""
    die_with_parent()
    signal.signal(signal.SIGTERM, _on_stop)
    signal.signal(signal.SIGINT, _on_stop)


def run_job(args: tuple[EpisodeSpec, str] | tuple[EpisodeSpec, str, dict]) -> dict:
    """One episode; an optional third item (e.g. the ETH/UCY substitution) is merged into the row."""
    if _stopping:
        os._exit(0)
    row = _episode_row(args)  # run_episode chains its own signal handler to _on_stop
    if _stopping:
        os._exit(0)  # the evaluation is being stopped: no next job (its episode.json is written)
    return row


def ray_job(args: tuple[EpisodeSpec, str] | tuple[EpisodeSpec, str, dict]) -> dict:
    """The Ray task (tools/evaluate/backends.py): the same episode and row as :func:`run_job`.
    No stop protocol of its own: Ray cancels a task with SIGINT, which ends the episode as
    ``interrupted`` and stops its stack; each task has a fresh worker process.

    Ray starts its workers at nice 15; the episode (and the stack it launches, which inherits it)
    goes back to nice 0, so both backends run the stack at the same weights (where lowering the
    nice value is not permitted, the whole episode stays at 15, every process alike)."""
    try:
        os.setpriority(os.PRIO_PROCESS, 0, 0)
    except OSError:
        pass
    return _episode_row(args)


def _episode_row(args: tuple) -> dict:
    """One episode; an optional third item (e.g. the ETH/UCY substitution) is merged into the row."""
    result, _ = run_episode(args[0], Path(args[1]))
    row = dataclasses.asdict(result)
    if len(args) > 2:
        row.update(args[2])
    return row

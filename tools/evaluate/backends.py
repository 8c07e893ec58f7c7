"""Where the episodes run: a local process pool (default) or Ray tasks (``--ray [ADDRESS]``).

Both run the same job function (``runner.run_job``: one episode, its own stack on its own router
port and namespace) and hand back the same result rows; ``run_jobs`` owns everything else (the
progress bar, ``results.jsonl`` written as episodes finish, failure rows, SIGINT/SIGTERM).

Ray is an optional extra (``pip install .[ray]``). Without an address a local Ray instance is
started with ``--workers`` CPUs; with one (``ray://host:10001`` or ``host:6379``), the episodes
go to that cluster. Every node must have this repository installed at the same commit with the
same dependencies (``./stack setup``), since a task imports ``tools.evaluate.runner`` and
launches the stack's services from there. The episode folders (logs, MCAP, traces) are written
on the node that ran the episode: point ``--out`` at a shared file system to collect them.
"""

from __future__ import annotations

import concurrent.futures as cf
import json
import multiprocessing as mp
import os
import signal
import sys
import threading
import time
from collections.abc import Iterable
from pathlib import Path
from typing import Any, Protocol

from tqdm import tqdm

from tools.evaluate.runner import ray_job, run_job, worker_init

STOP_GRACE_S = 4.0  # SIGINT/SIGTERM: workers get this long to stop their stacks, then they are killed
WAIT_S = 0.2


class Backend(Protocol):
    def submit(self, job: tuple) -> Any: ...
    def wait(self, pending: set, timeout: float) -> tuple[set, set]: ...
    def result(self, handle: Any) -> dict: ...
    def stop(self, pending: Iterable[Any]) -> None: ...
    def close(self, stopped: bool) -> None: ...


class PoolBackend:
    """``workers`` spawned processes on this machine."""

    def __init__(self, workers: int) -> None:
        self.pool = cf.ProcessPoolExecutor(
            max_workers=workers, mp_context=mp.get_context("spawn"), initializer=worker_init
        )

    def submit(self, job: tuple) -> cf.Future:
        return self.pool.submit(run_job, job)

    def wait(self, pending: set, timeout: float) -> tuple[set, set]:
        done, rest = cf.wait(pending, timeout=timeout, return_when=cf.FIRST_COMPLETED)
        return set(done), set(rest)

    def result(self, handle: cf.Future) -> dict:
        return handle.result()

    def stop(self, pending: Iterable[Any]) -> None:
        """Each worker is told to stop (its episode ends ``interrupted``, its stack is stopped),
        and killed after STOP_GRACE_S (its launchers' stacks follow through PDEATHSIG)."""
        procs = list(getattr(self.pool, "_processes", {}).values())
        for p in procs:
            if p.is_alive():
                os.kill(p.pid, signal.SIGTERM)
        end = time.monotonic() + STOP_GRACE_S
        for p in procs:
            p.join(max(0.0, end - time.monotonic()))
        for p in procs:
            if p.is_alive():
                p.kill()
                p.join(1.0)

    def close(self, stopped: bool) -> None:
        self.pool.shutdown(wait=not stopped, cancel_futures=True)


class RayBackend:
    """One Ray task per episode, each in a fresh worker process (``max_calls=1``: no state of one
    episode's process, such as signal handlers, leaks into the next)."""

    def __init__(self, address: str, workers: int, cpus_per_episode: float = 1.0) -> None:
        try:
            import ray
        except ImportError as exc:  # the optional extra
            raise RuntimeError("--ray needs Ray: pip install '.[ray]' (or ./stack setup-ray)") from exc
        self.ray = ray
        if address:
            ray.init(address=address, include_dashboard=False, log_to_driver=False)
        else:
            ray.init(address="local", num_cpus=workers, include_dashboard=False, log_to_driver=False)
        self.task = ray.remote(num_cpus=cpus_per_episode, max_retries=0, max_calls=1)(ray_job)

    def submit(self, job: tuple) -> Any:
        return self.task.remote(job)

    def wait(self, pending: set, timeout: float) -> tuple[set, set]:
        if not pending:
            return set(), set()
        done, rest = self.ray.wait(list(pending), num_returns=1, timeout=timeout)
        return set(done), set(rest)

    def result(self, handle: Any) -> dict:
        try:
            return self.ray.get(handle)
        except self.ray.exceptions.RayTaskError as exc:  # the episode's own exception, unwrapped
            raise (exc.cause if isinstance(exc.cause, Exception) else exc) from None

    def stop(self, pending: Iterable[Any]) -> None:
        """Running episodes get SIGINT-like cancellation (their stacks stop), then force."""
        refs = list(pending)
        for ref in refs:
            self.ray.cancel(ref, force=False)
        end = time.monotonic() + STOP_GRACE_S
        while refs and time.monotonic() < end:
            _, refs = self.ray.wait(refs, num_returns=len(refs), timeout=WAIT_S)
        for ref in refs:
            self.ray.cancel(ref, force=True)

    def close(self, stopped: bool) -> None:
        self.ray.shutdown()


signalled: list[int] = []  # the signal that stopped the evaluation, if one did


def run_jobs(jobs: list[tuple], out: Path, backend: Backend, append: bool = False) -> list[dict]:
    """Every job on ``backend``, one progress bar; ``results.jsonl`` written (``append``: added
    to) as they finish.

    SIGINT/SIGTERM stop the whole tree within ~5 s (8 s measured on a local Ray, with its own
    shutdown): pending episodes are cancelled and running ones stopped (``Backend.stop``)."""
    results: list[dict] = []
    stop = threading.Event()

    def on_signal(signum: int, _frame: object) -> None:
        signalled.append(signum)
        stop.set()

    previous = {sig: signal.signal(sig, on_signal) for sig in (signal.SIGINT, signal.SIGTERM)}
    pending: set = set()
    try:
        with (out / "results.jsonl").open("a" if append else "w") as fh:
            handles = {backend.submit(job): job for job in jobs}
            pending = set(handles)
            bar = tqdm(total=len(handles), desc="episodes", unit="ep")
            while pending and not stop.is_set():
                done, pending = backend.wait(pending, WAIT_S)
                for h in done:
                    results.append(_row(backend, h, handles[h]))
                    fh.write(json.dumps(results[-1], default=float) + "\n")
                    fh.flush()
                    bar.update(1)
                    ok = sum(1 for x in results if x.get("success"))
                    bar.set_postfix(success=f"{ok}/{len(results)}")
            bar.close()
    finally:
        if stop.is_set():
            backend.stop(pending)
            print(f"evaluation stopped: {len(results)} of {len(jobs)} episodes done", file=sys.stderr)
        backend.close(stop.is_set())
        for sig, handler in previous.items():
            signal.signal(sig, handler)
    return results


def _row(backend: Backend, handle: Any, job: tuple) -> dict:
    try:
        return backend.result(handle)
    except Exception as exc:  # noqa: BLE001 - one broken episode must not lose the others
        r = {"error": f"{type(exc).__name__}: {exc}", "success": False, "planner": job[0].planner}
        r["end_reason"] = "error"
        if len(job) > 2:
            r.update(job[2])
        return r

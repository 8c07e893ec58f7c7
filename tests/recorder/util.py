"""Helpers shared by the recorder / replay tests: run the real recorder as a subprocess."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
from pathlib import Path

from shared import msgs, topics
from shared.transport import Bus
from tests.conftest import wait_for

REPO = Path(__file__).resolve().parents[2]


def start_recorder(namespace: str, outdir: Path, *extra: str) -> subprocess.Popen:
    """``python -m services.recorder`` on the test router ($DIGITNAV_ZENOH_ROUTER)."""
    env = dict(os.environ, PYTHONPATH=str(REPO))
    return subprocess.Popen(
        [sys.executable, "-m", "services.recorder", "--namespace", namespace, "--output-dir", str(outdir), *extra],
        cwd=REPO,
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )


def wait_subscribed(bus: Bus, key: str, proc: subprocess.Popen | None = None, timeout_s: float = 15.0) -> None:
    """Block until some subscriber matches ``key`` (the recorder's ``<ns>/**`` has reached us)."""
    probe = bus.session.declare_publisher(key)

    def matched() -> bool:
        if proc is not None and proc.poll() is not None:
            raise AssertionError(f"recorder exited early: {proc.communicate()}")
        return bool(probe.matching_status.matching)

    try:
        if not wait_for(matched, timeout_s):
            raise AssertionError(f"no subscriber for {key} after {timeout_s} s")
    finally:
        probe.undeclare()


def wait_received(bus: Bus, n: int, timeout_s: float = 10.0) -> None:
    """Block until the recorder's diagnostics (1 Hz) show that ``n`` samples other than its own
    diagnostics reached it: what a test waits for before it stops the recorder.

    Its ``received`` also counts its own diagnostics coming back, at most ``seq - 1`` of them
    when it publishes the diagnostics with ``seq`` (it publishes nothing else that is not excluded).
    """
    seen: list[int] = []

    def on_diag(d: msgs.Diagnostics) -> None:
        received = next((c.value for c in d.counters if c.name == "received"), 0)
        seen.append(received - (d.header.seq - 1))

    sub = bus.subscribe(topics.diagnostics("recorder"), on_diag)
    try:
        if not wait_for(lambda: seen and max(seen) >= n, timeout_s):
            raise AssertionError(f"the recorder did not receive {n} samples in {timeout_s} s: {seen}")
    finally:
        sub.close()


def stop(proc: subprocess.Popen, sig: int = signal.SIGTERM, timeout_s: float = 20.0) -> tuple[str, str]:
    if proc.poll() is None:
        proc.send_signal(sig)
    try:
        return proc.communicate(timeout=timeout_s)
    except subprocess.TimeoutExpired:
        proc.kill()
        return proc.communicate()

"""Shared fixtures: a real Zenoh router on a free loopback port per test session."""

from __future__ import annotations

import contextlib
import os
import sys
import threading
import time
from collections.abc import Callable
from pathlib import Path

import pytest

from shared import msgs

REPO = Path(__file__).resolve().parent.parent
if str(REPO) not in sys.path:
    sys.path.insert(0, str(REPO))

from shared.transport import ENV_ROUTER, free_loopback_port, open_router  # noqa: E402


def _load_text() -> str:
    one, five, _ = os.getloadavg()
    return f"load average {one:.2f} (1 min) / {five:.2f} (5 min) on {os.cpu_count()} CPUs"


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_makereport(item, call):
    """A failed real-time test says how loaded the machine was: on this kind of 2-vCPU host a
    1 kHz loop loses deadlines as soon as both vCPUs are busy, whatever the code does."""
    outcome = yield
    rep = outcome.get_result()
    if rep.failed and item.get_closest_marker("realtime") is not None:
        load = _load_text()
        busy = os.getloadavg()[0] > (os.cpu_count() or 1) - 0.5
        verdict = "the machine was too loaded for 1 kHz real time" if busy else "the machine was not overloaded"
        rep.sections.append(("machine load (real-time test)", f"{load}: {verdict}"))


@pytest.fixture(scope="session")
def router_endpoint() -> str:
    """A Zenoh router in this process; subprocesses find it through $DIGITNAV_ZENOH_ROUTER."""
    endpoint = f"tcp/127.0.0.1:{free_loopback_port()}"
    session = open_router(endpoint)
    old = os.environ.get(ENV_ROUTER)
    os.environ[ENV_ROUTER] = endpoint
    yield endpoint
    if old is None:
        os.environ.pop(ENV_ROUTER, None)
    else:
        os.environ[ENV_ROUTER] = old
    session.close()


@pytest.fixture
def namespace(request) -> str:
    """A namespace unique to the test, so tests on one router never see each other's traffic."""
    name = request.node.name.replace("[", "_").replace("]", "").replace("-", "_")
    return f"test_{os.getpid()}_{name}"[:80]


def robot_state(**fields: object) -> msgs.RobotState:
    """A RobotState within its bounds (shared/msgs/bounds.py): every array at its length."""
    from shared.msgs.bounds import minimal_message

    m = minimal_message(msgs.RobotState)
    m.gt_base_position_m[2] = 1.0
    m.gt_base_quat_wxyz[0] = 1.0
    for k, v in fields.items():
        setattr(m, k, v)
    return m


def hold_stand_pd(model, data, seconds: float = 0.5) -> None:
    """Hold the stand pose by a stiff joint PD for ``seconds`` of physics (docs/ROBOT.md
    "Standing": 800-1400 Nm/rad holds a stand for a while): a robot at rest for contact checks."""
    import mujoco
    import numpy as np

    import robot_model as rm

    q_des = np.asarray(rm.STAND_JOINT_Q)
    for _ in range(int(seconds / model.opt.timestep)):
        data.ctrl[:] = 1200.0 * (q_des - data.qpos[7:]) - 40.0 * data.qvel[6:]
        mujoco.mj_step(model, data)


def wait_for(pred: Callable[[], object], timeout: float = 5.0, poll_s: float = 0.01) -> bool:
    """Poll ``pred`` until it is truthy or ``timeout`` passed; its last value decides."""
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if pred():
            return True
        time.sleep(poll_s)  # pacing: the poll interval of this wait helper itself
    return bool(pred())


def wait_matched(*publishers: object, timeout: float = 5.0) -> None:
    """Wait until each publisher (ours or a raw zenoh one) has a matching subscriber: the event
    a test needs before it publishes, instead of a fixed sleep."""

    def matched(p: object) -> bool:
        return bool(p.matched) if hasattr(p, "matched") else bool(p.matching_status.matching)

    assert wait_for(lambda: all(matched(p) for p in publishers), timeout), "no subscriber matched"


@pytest.fixture
def cpu_hog():
    """One competing CPU-bound process for the test's duration: the load the stack must hold
    real time under (the "slow end" check of the developers' guide)."""
    import subprocess

    proc = subprocess.Popen([sys.executable, "-c", "while True: pass"])
    try:
        yield proc
    finally:
        proc.kill()
        proc.wait()


@contextlib.contextmanager
def running(service):
    """Run a Service's lifecycle on a thread (as its process would), stop and close it after."""
    th = threading.Thread(target=service.run, kwargs={"install_signals": False}, daemon=True)
    th.start()
    try:
        yield service
    finally:
        service.stop()
        th.join(10)
        service.bus.close()

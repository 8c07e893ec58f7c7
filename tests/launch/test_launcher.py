"""Launcher with real processes and real liveliness: order, logs, restart, ordered stop."""

from __future__ import annotations

import dataclasses
import os
import signal
import sys
import textwrap
import time
from pathlib import Path

import pytest

from shared import topics
from shared.config import ConfigError
from shared.transport import Bus
from tests.conftest import wait_for, wait_matched
from tools.launch.launcher import Launcher
from tools.launch.spec import load_launch

WORKER = textwrap.dedent(
    """
    import sys, time
    from shared.service import Service, run_service

    class Worker(Service):
        name = sys.argv[1]
        def on_shutdown(self):
            print("bye from", self.name, time.monotonic_ns(), flush=True)

    name = sys.argv.pop(1)
    Worker.name = name
    sys.exit(run_service(name, "worker", None, None, lambda bus, cfg, args: Worker(bus, 50.0)))
    """
)


@pytest.fixture
def worker_module(tmp_path, monkeypatch):
    pkg = tmp_path / "workerpkg"
    pkg.mkdir()
    (pkg / "__init__.py").write_text("")
    (pkg / "worker.py").write_text(WORKER)
    monkeypatch.setenv("PYTHONPATH", f"{tmp_path}{os.pathsep}{os.environ.get('PYTHONPATH', '')}")
    return "workerpkg.worker"


def write_launch(tmp_path, body: str):
    p = tmp_path / "stack.toml"
    p.write_text(body)
    return p


def test_start_restart_and_ordered_stop(tmp_path, worker_module, router_endpoint, namespace):
    path = write_launch(
        tmp_path,
        f"""
[launch]
name = "t"
shutdown_timeout_s = 5.0

[[service]]
name = "first"
module = "{worker_module}"
args = ["first"]

[[service]]
name = "second"
module = "{worker_module}"
args = ["second"]
restart = "always"
max_restarts = 1
""",
    )
    launcher = Launcher(load_launch(path), tmp_path / "logs", namespace=namespace, quiet=True)
    try:
        launcher.start()
        assert launcher.alive.get("first") and launcher.alive.get("second")
        second = launcher.process("second")
        pid = second.pid
        os.killpg(pid, signal.SIGKILL)
        # the loss is seen through liveliness, then the policy restarts it
        assert wait_for(
            lambda: (launcher.poll(), second.restarts == 1 and launcher.alive.get("second"))[1], 10, poll_s=0.05
        )
        assert second.restarts == 1 and second.pid != pid
        assert launcher.alive.get("second")
        assert "second" in launcher.lost_at
    finally:
        codes = launcher.stop()
    assert codes == {"second": 0, "first": 0}
    # reverse order: second said bye before first
    bye = {}
    for name in ("first", "second"):
        log = (tmp_path / "logs" / f"{name}.log").read_text()
        line = [ln for ln in log.splitlines() if ln.startswith("bye from")][-1]
        bye[name] = int(line.split()[-1])
    assert bye["second"] < bye["first"]


@pytest.mark.realtime
def test_sigstopped_service_is_reported_stalled_then_resumed(tmp_path, worker_module, router_endpoint, namespace):
    """SIGSTOP keeps the Zenoh session open (liveliness stays), but the heartbeats stop: the
    launcher publishes ``stalled:<name>`` and, after SIGCONT, ``resumed:<name>``."""
    path = write_launch(
        tmp_path,
        f'[launch]\nname = "s"\n[[service]]\nname = "w"\nmodule = "{worker_module}"\nargs = ["w"]\n',
    )
    events: list[tuple[float, str]] = []
    watcher = Bus("watcher", namespace=namespace, router=router_endpoint)
    watcher.subscribe(topics.events("launcher"), lambda e: events.append((time.monotonic(), e.text)))
    launcher = Launcher(load_launch(path), tmp_path / "logs", namespace=namespace, quiet=True)
    try:
        launcher.start()
        # its events reach the watcher, and it has judged w healthy: now a silence is a stall
        wait_matched(launcher._events)
        assert wait_for(lambda: launcher.health.healthy().get("w") is True)
        pid = launcher.process("w").pid
        t_stop = time.monotonic()
        os.killpg(pid, signal.SIGSTOP)
        try:
            wait_for(lambda: any(t == "stalled:w" for _, t in events), 5, poll_s=0.005)
        finally:
            os.killpg(pid, signal.SIGCONT)
        wait_for(lambda: any(t == "resumed:w" for _, t in events), 5)
        texts = [t for _, t in events]
        assert "stalled:w" in texts and "resumed:w" in texts
        assert texts.index("stalled:w") < texts.index("resumed:w")
        assert "lost:w" not in texts  # the session stayed open: only the heartbeat saw it
        assert next(t for t, x in events if x == "stalled:w") > t_stop
        assert launcher.alive.get("w")
    finally:
        launcher.stop()
        watcher.close()


def test_service_that_dies_at_start_is_reported(tmp_path, router_endpoint, namespace):
    path = write_launch(
        tmp_path,
        """
[[service]]
name = "broken"
module = "no_such_module_here"
restart = "never"
""".replace("[[service]]", "[launch]\nname = 'b'\n\n[[service]]"),
    )
    launcher = Launcher(load_launch(path), tmp_path / "logs", namespace=namespace, quiet=True)
    with pytest.raises(RuntimeError, match="exited during start-up"):
        launcher.start()
    launcher.stop()
    assert "No module named" in (tmp_path / "logs" / "broken.log").read_text()


@pytest.mark.parametrize(
    "body, message",
    [
        ('[launch]\nname = "x"\n[[service]]\nname = "a"\nmodule = "m"\nrestart = "sometimes"\n', "key 'restart'"),
        ('[launch]\nname = "x"\n[[service]]\nname = "a"\n', "key 'service[0].module': missing"),
        ('[launch]\nname = "x"\n[[service]]\nname = "a"\nmodule = "m"\nmax_restarts = "3"\n', "expected int"),
        ('[launch]\nname = "x"\n[[service]]\nname = "a"\nmodule = "m"\nnice = -40\n', "key 'nice'"),
    ],
)
def test_bad_launch_files(tmp_path, body, message):
    with pytest.raises(ConfigError, match=message.replace("[", r"\[").replace("]", r"\]")):
        load_launch(write_launch(tmp_path, body))


def test_services_get_their_stop_signal_though_the_launcher_blocks_it(
    tmp_path, worker_module, router_endpoint, namespace
):
    """A launcher run from a process that blocks SIGINT and ignores SIGQUIT (a Ray worker does
    both; the mask and SIG_IGN survive exec) still stops its services by signal, not SIGKILL."""
    path = write_launch(
        tmp_path,
        f'[launch]\nname = "b"\nshutdown_timeout_s = 3.0\n'
        f'[[service]]\nname = "w"\nmodule = "{worker_module}"\nargs = ["w"]\n',
    )
    launcher = Launcher(load_launch(path), tmp_path / "logs", namespace=namespace, quiet=True)
    mask = signal.pthread_sigmask(signal.SIG_BLOCK, [signal.SIGINT])
    quit_handler = signal.signal(signal.SIGQUIT, signal.SIG_IGN)
    try:
        launcher.start()
        (w,) = launcher.procs
        status = Path(f"/proc/{w.pid}/status").read_text()
        blocked = int(next(ln.split()[1] for ln in status.splitlines() if ln.startswith("SigBlk:")), 16)
        assert not blocked & (1 << (signal.SIGINT - 1))
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, mask)
        signal.signal(signal.SIGQUIT, quit_handler)
        codes = launcher.stop()
    assert codes == {"w": 0} and launcher.killed_on_stop == []
    assert "bye from w" in (tmp_path / "logs" / "w.log").read_text()


def test_service_runs_at_its_nice_value(tmp_path, worker_module, router_endpoint, namespace):
    """``nice`` reaches the child process (a positive value needs no privilege)."""
    path = write_launch(
        tmp_path,
        f'[launch]\nname = "n"\n[[service]]\nname = "w"\nmodule = "{worker_module}"\nargs = ["w"]\nnice = 7\n',
    )
    launcher = Launcher(load_launch(path), tmp_path / "logs", namespace=namespace, quiet=True)
    launcher.start()
    try:
        (w,) = launcher.procs
        assert os.getpriority(os.PRIO_PROCESS, w.pid) == 7
    finally:
        launcher.stop()


def test_cli_runs_for_a_duration(tmp_path, worker_module, router_endpoint, namespace):
    import subprocess

    path = write_launch(
        tmp_path,
        f'[launch]\nname = "cli"\n[[service]]\nname = "w"\nmodule = "{worker_module}"\nargs = ["w"]\n',
    )
    out = subprocess.run(
        [
            sys.executable,
            "-m",
            "tools.launch",
            str(path),
            "--duration",
            "1.5",
            "--log-dir",
            str(tmp_path / "l"),
            "--namespace",
            namespace,
        ],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert out.returncode == 0, out.stderr
    assert "stopped: w=0" in out.stdout


def test_a_dumped_launch_file_reads_back_the_same(tmp_path):
    """dump_launch writes what load_launch reads, escapes included; subset keeps one host's part."""
    from tools.demo.episode import STACK_FILE
    from tools.launch.spec import dump_launch, load_launch, subset

    spec = load_launch(STACK_FILE)
    tricky = dataclasses.replace(
        spec.service[1], args=["--set", 'model_path="a \\\\ b"', "x=[1, 2]"], env={"A": "1", "B C": 'q"'}
    )
    spec = dataclasses.replace(spec, service=[spec.service[0], tricky, *spec.service[2:]])
    path = tmp_path / "dump.toml"
    path.write_text(dump_launch(spec))
    assert load_launch(path) == spec
    robot = subset(spec, ["wbc", "router", "sim"])
    assert [s.name for s in robot.service] == ["router", "sim", "wbc"]  # the stack's order
    with pytest.raises(ValueError, match="not in the launch spec"):
        subset(spec, ["sim", "cloud"])

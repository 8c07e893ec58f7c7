"""Start a set of services as processes, watch them, restart them, stop them in order.

Each service is ``python -m <module> <args>`` in its own process group with
stdout+stderr in ``<log_dir>/<name>.log``. Liveliness comes from the
services' Zenoh tokens (``<ns>/alive/<name>``) and their heartbeats
(``<ns>/health/<name>``, shared/health.py): a service silent for 75 ms is reported
stalled (SIGSTOP, a hung loop) long before its session lease would expire. Both
kinds of transition are printed and published on ``<ns>/events/launcher``
(``stalled:<name>`` EVENT_FAULT, ``resumed:<name>`` / ``alive:<name>`` EVENT_PEER_JOINED,
``lost:<name>`` EVENT_PEER_LOST). A process that exits is
restarted according to its policy (with a delay and a cap); Ctrl-C stops
services in reverse start order: stop signal, then SIGKILL after the timeout.
"""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Callable
from pathlib import Path

import psutil

from shared import msgs, topics
from shared.health import HealthMonitor
from shared.loop import promote_other_threads, quiet_gc
from shared.transport import ENV_NAMESPACE, ENV_ROUTER, Bus, Publisher
from tools.launch.spec import LaunchSpec, ServiceSpec

SUPERVISOR_PRIORITY = 20  # SCHED_FIFO; control loops run at 50, their workers at 45


def die_with_parent() -> None:
    """Child-side: get SIGTERM if the launcher dies, even by SIGKILL (Linux prctl PDEATHSIG),
    so a killed launcher never leaves a headless robot stack behind."""
    try:
        import ctypes

        ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, signal.SIGTERM)  # PR_SET_PDEATHSIG = 1
    except (OSError, AttributeError):
        pass


#: signals a service must be able to receive and handle itself, whatever its launcher inherited
STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM, signal.SIGQUIT, signal.SIGHUP)


def reset_signals() -> None:
    """Child-side: an empty signal mask and default dispositions for the stop signals. Both are
    inherited across exec: a launcher started from a Ray worker (which blocks SIGINT and ignores
    SIGQUIT) would otherwise start services that never see their stop signal, so each would be
    SIGKILLed after the shutdown timeout, a recorder's file left without its summary."""
    signal.pthread_sigmask(signal.SIG_SETMASK, [])
    for sig in STOP_SIGNALS:
        signal.signal(sig, signal.SIG_DFL)


def _child_setup(cpus: list[int], nice: int = 0):
    def setup() -> None:
        reset_signals()
        die_with_parent()
        if cpus:
            # a pinned control process keeps its caches warm between 1 kHz ticks
            os.sched_setaffinity(0, set(cpus))
        if nice:
            try:
                os.setpriority(os.PRIO_PROCESS, 0, nice)
            except OSError as exc:  # no CAP_SYS_NICE: run at the default weight, visibly
                os.write(2, f"[launch] nice {nice} refused ({exc.strerror}); running at nice 0\n".encode())

    return setup


class ManagedProcess:
    def __init__(self, spec: ServiceSpec, log_dir: Path, env: dict[str, str]) -> None:
        self.spec = spec
        self.log_path = log_dir / f"{spec.name}.log"
        self.env = env
        self.proc: subprocess.Popen | None = None
        self.restarts = 0
        self.exit_codes: list[int] = []
        self.gave_up = False
        self._log = None

    def start(self) -> None:
        self._log = self.log_path.open("ab")
        self._log.write(f"--- start {time.strftime('%Y-%m-%d %H:%M:%S')} (restart {self.restarts})\n".encode())
        self._log.flush()
        cmd = [sys.executable, "-m", self.spec.module, *self.spec.args]
        env = dict(self.env)
        env.update(self.spec.env)
        self.proc = subprocess.Popen(
            cmd,
            stdout=self._log,
            stderr=subprocess.STDOUT,
            stdin=subprocess.DEVNULL,
            env=env,
            start_new_session=True,
            preexec_fn=_child_setup(self.spec.cpus, self.spec.nice),
        )

    @property
    def pid(self) -> int | None:
        return self.proc.pid if self.proc else None

    def poll(self) -> int | None:
        return self.proc.poll() if self.proc else None

    def running(self) -> bool:
        return self.proc is not None and self.proc.poll() is None

    def signal(self, sig: int) -> None:
        if self.running():
            try:
                os.killpg(self.proc.pid, sig)  # type: ignore[union-attr]
            except ProcessLookupError:
                pass

    def close_log(self) -> None:
        if self._log:
            self._log.close()
            self._log = None


class Launcher:
    def __init__(
        self,
        spec: LaunchSpec,
        log_dir: Path,
        *,
        namespace: str | None = None,
        env: dict[str, str] | None = None,
        quiet: bool = False,
    ) -> None:
        self.spec = spec
        self.log_dir = Path(log_dir)
        self.log_dir.mkdir(parents=True, exist_ok=True)
        self.namespace = namespace or spec.launch.namespace or os.environ.get(ENV_NAMESPACE) or "digit"
        base_env = dict(os.environ if env is None else env)
        base_env[ENV_NAMESPACE] = self.namespace
        repo = str(Path(__file__).resolve().parents[2])
        base_env["PYTHONPATH"] = repo + os.pathsep + base_env.get("PYTHONPATH", "")
        self.procs = [ManagedProcess(s, self.log_dir, base_env) for s in spec.service]
        self.router = base_env.get(ENV_ROUTER)  # the launcher watches the same Zenoh network
        self.alive: dict[str, bool] = {}
        self.alive_since: dict[str, float] = {}
        self.lost_at: dict[str, float] = {}
        self.quiet = quiet
        self._bus: Bus | None = None
        self._events: Publisher | None = None
        self.events_sent = 0  # supervision events published (stall / lost / resumed)
        self.health: HealthMonitor | None = None
        self._stopping = threading.Event()
        self._cpu_seen: dict[str, float] = {}  # service -> CPU seconds when last seen running
        self.killed_on_stop: list[str] = []  # services SIGKILLed by stop(): no exit within the timeout

    def say(self, text: str) -> None:
        if not self.quiet:
            print(f"[launch] {text}", flush=True)

    def _report(self, kind: int, text: str, value: float = 0.0) -> None:
        pub = self._events
        if pub is not None and not self._stopping.is_set():
            try:
                pub.publish(msgs.Event(type=kind, text=text, value=value))
                self.events_sent = pub.sent
            except Exception:  # noqa: BLE001 - reporting must not end supervision (bus closing)
                pass

    def _on_alive(self, name: str, alive: bool) -> None:
        self.alive[name] = alive
        now = time.monotonic()
        if alive:
            self.alive_since[name] = now
        else:
            self.lost_at[name] = now
        if not self._stopping.is_set():
            self._report(
                msgs.EventType.EVENT_PEER_JOINED if alive else msgs.EventType.EVENT_PEER_LOST,
                f"{'alive' if alive else 'lost'}:{name}",
            )

    def _on_health(self, name: str, healthy: bool, silence_s: float) -> None:
        if self._stopping.is_set():
            return
        if healthy:
            if self.health is not None and self.health.stalls.get(name):
                self.say(f"{name}: heartbeats resumed")
                self._report(msgs.EventType.EVENT_PEER_JOINED, f"resumed:{name}")
            return
        self.say(f"{name}: STALLED (no heartbeat for {silence_s * 1e3:.0f} ms)")
        self._report(msgs.EventType.EVENT_FAULT, f"stalled:{name}", silence_s)

    def _ensure_bus(self) -> None:
        if self._bus is None:
            self._bus = Bus("launcher", namespace=self.namespace, router=self.router)
            self._events = self._bus.publisher(topics.events("launcher"))
            self._bus.watch_alive(self._on_alive)
            self.health = HealthMonitor(self._bus, on_change=self._on_health)
            # Supervision must not wait behind ordinary jobs on a loaded machine: the watchdog and
            # Zenoh's receive threads get SCHED_FIFO (where permitted) below every control loop.
            promote_other_threads(SUPERVISOR_PRIORITY)

    def _wait_ready(self, mp: ManagedProcess) -> bool:
        deadline = time.monotonic() + mp.spec.start_timeout_s
        while time.monotonic() < deadline:
            if not mp.running():
                return False
            if mp.spec.ready_port:
                with socket.socket() as s:
                    s.settimeout(0.2)
                    if s.connect_ex(("127.0.0.1", mp.spec.ready_port)) == 0:
                        return True
            elif mp.spec.wait_alive:
                self._ensure_bus()
                if self.alive.get(mp.spec.name):
                    return True
            else:
                return True
            time.sleep(0.05)
        return False

    def start(self, on_ready: Callable[[str], None] | None = None) -> None:
        """Start every service in order; ``on_ready(name)`` after each one is ready (e.g. an
        episode's monitor subscribes right after the router, before any publisher exists)."""
        for mp in self.procs:
            mp.start()
            if mp.spec.ready_port == 0 and mp.spec.wait_alive:
                self._ensure_bus()
            ok = self._wait_ready(mp)
            state = "ready" if ok else ("exited" if not mp.running() else "not ready (timeout)")
            self.say(f"{mp.spec.name}: pid {mp.pid} {state} (log {mp.log_path})")
            if not ok and not mp.running():
                raise RuntimeError(f"service '{mp.spec.name}' exited during start-up; see {mp.log_path}")
            if on_ready is not None:
                on_ready(mp.spec.name)
        self._ensure_bus()
        # a full GC pass over this process's start-up objects (matplotlib, numpy, ...) paused the
        # watchdog ~130 ms in the soak; frozen objects are not traversed again
        quiet_gc()

    def poll(self) -> None:
        """Restart exited services per policy. Call periodically."""
        if self._stopping.is_set():
            return
        for mp in self.procs:
            code = mp.poll()
            if code is None or mp.gave_up:
                continue
            mp.exit_codes.append(code)
            policy = mp.spec.restart
            want = policy == "always" or (policy == "on-failure" and code != 0)
            if want and mp.restarts < mp.spec.max_restarts:
                mp.restarts += 1
                self.say(f"{mp.spec.name}: exited with {code}; restart {mp.restarts}/{mp.spec.max_restarts}")
                time.sleep(mp.spec.restart_delay_s)
                mp.close_log()
                mp.start()
            else:
                mp.gave_up = True
                self.say(f"{mp.spec.name}: exited with {code}; not restarting (policy {policy})")

    def process(self, name: str) -> ManagedProcess:
        for mp in self.procs:
            if mp.spec.name == name:
                return mp
        raise KeyError(name)

    def cpu_seconds(self) -> dict[str, float]:
        """CPU time (user + system, s, all threads) each service has used so far, and this
        launching process's own ("launcher": supervision plus whatever else runs in it). A
        service that has exited keeps the figure of the last call that saw it running (a lockstep
        sim ends its episode by exiting): call this often enough for that to be close."""
        out: dict[str, float] = {}
        for mp in self.procs:
            if mp.running() and mp.pid is not None:
                try:
                    t = psutil.Process(mp.pid).cpu_times()
                except psutil.Error:
                    continue
                self._cpu_seen[mp.spec.name] = t.user + t.system
        out.update(self._cpu_seen)
        own = psutil.Process().cpu_times()
        out["launcher"] = own.user + own.system
        return out

    def run(self, duration_s: float | None = None, until=None) -> None:
        """Supervise until Ctrl-C, ``duration_s`` or ``until()`` returns True."""
        end = time.monotonic() + duration_s if duration_s else None
        while not self._stopping.is_set():
            self.poll()
            if end and time.monotonic() >= end:
                break
            if until is not None and until():
                break
            time.sleep(0.1)

    def stop(self) -> dict[str, int | None]:
        """Stop every service in reverse start order; return exit codes."""
        self._stopping.set()
        codes: dict[str, int | None] = {}
        timeout = self.spec.launch.shutdown_timeout_s
        for mp in reversed(self.procs):
            if not mp.running():
                codes[mp.spec.name] = mp.poll()
                mp.close_log()
                continue
            mp.signal(getattr(signal, mp.spec.stop_signal))
            try:
                codes[mp.spec.name] = mp.proc.wait(timeout)  # type: ignore[union-attr]
            except subprocess.TimeoutExpired:
                self.say(f"{mp.spec.name}: no exit after {timeout:.1f} s; SIGKILL")
                self.killed_on_stop.append(mp.spec.name)
                mp.signal(signal.SIGKILL)
                codes[mp.spec.name] = mp.proc.wait(5)  # type: ignore[union-attr]
            mp.close_log()
        if self.health is not None:
            self.health.close()
            self.health = None
        if self._bus is not None:
            self._events = None
            self._bus.close()
            self._bus = None
        return codes

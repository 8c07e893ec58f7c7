"""The stack split over two hosts (tests/multihost/netns.py), each part under its own launcher.

    robot host:    router (loopback + the link address), sim, wbc (the 1 kHz pair, UDP on loopback)
    offboard host: recorder, mpc, planner, viz, goal: Zenoh clients of the robot's router through
                   the relay (shared/zenoh/remote.json5), their CLOCK_MONOTONIC shifted by
                   ``clock_shift_s`` (a time namespace), so any stamp compared across the two
                   hosts as if they shared a clock shows up as a 1000 s error.

The observer (this process, the root namespace) is a Zenoh client of the robot's router over
the robot link: it sees what an operator's tool would, without the relay in between.
Start order: the router, then the offboard part (planner loaded, goal published), then the
robot's sim and WBC, so sim time 0 finds the planning layers up (as EpisodeSpec.start_sim_last).
"""

from __future__ import annotations

import dataclasses
import json
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import json5

from shared import msgs, topics
from shared.transport import ENV_CONFIG, ENV_NAMESPACE, ENV_ROUTER, REMOTE_CONFIG, Bus
from shared.zenoh.secure.make_credentials import Credentials, generate, write_private
from tests.multihost.netns import RELAY_IP, ROBOT_IP, TwoHosts
from tests.multihost.relay import Relay
from tools.demo.episode import EpisodeMonitor, EpisodeSpec, build_launch
from tools.launch.spec import dump_launch, subset

PORT = 7447  # each namespace has its own port space
ROBOT_SERVICES = ("sim", "wbc")
OFFBOARD_SERVICES = ("recorder", "mpc", "planner", "viz", "goal")
STOP_TIMEOUT_S = 20.0
CLOCK_SYNC_S = 5.0  # the offboard recorder measures every service's clock this often


@dataclasses.dataclass
class LinkSettings:
    delay_s: float = 0.002
    jitter_s: float = 0.001
    stall_every_s: float = 0.0  # periodic stalls (0: none)
    stall_s: float = 0.2

    def describe(self) -> str:
        s = f"{1e3 * self.delay_s:.0f} +- {1e3 * self.jitter_s:.0f} ms per chunk"
        if self.stall_every_s:
            s += f", a {1e3 * self.stall_s:.0f} ms stall every {self.stall_every_s:.0f} s"
        return s


class TwoHostStack:
    def __init__(
        self,
        hosts: TwoHosts,
        spec: EpisodeSpec,
        out: Path,
        link: LinkSettings | None = None,
        clock_shift_s: float = 1000.0,
        secure: bool = False,
    ) -> None:
        """``secure``: docs/SECURITY.md's mode across the hosts: one enforcing router (ACL +
        passwords + mutual TLS) on the robot, every service and both launchers its clients with
        their own identity, the offboard ones dialling the router's link address via the relay."""
        self.hosts, self.spec, self.out = hosts, spec, out
        self.secure = secure
        self.creds: Credentials | None = None
        self.link = link or LinkSettings()
        self.clock_shift_s = clock_shift_s
        self.namespace = f"two{os.getpid()}"
        robot = spec.robot()
        self.goal, self.tolerance = tuple(robot.goal_m), robot.goal_tolerance_m
        self.start_xy = tuple(robot.start_m)
        self.procs: dict[str, subprocess.Popen] = {}
        self.relay: Relay | None = None
        self.bus: Bus | None = None
        self.monitor: EpisodeMonitor | None = None

    # ------------------------------------------------------------------ launch files
    def _files(self) -> dict[str, Path]:
        launch = build_launch(self.spec, PORT, self.out / "recording", self.goal, self.tolerance)
        services = []
        for svc in launch.service:
            if svc.name == "router":
                args = ["--listen", f"tcp/127.0.0.1:{PORT}", "--listen", f"tcp/{ROBOT_IP}:{PORT}"]
                if self.creds is not None:  # the enforcing router: endpoints and TLS in its config
                    args = ["--config", str(self.creds.router_config)]
                svc = dataclasses.replace(svc, args=args)
            elif self.creds is not None:  # each service logs in as itself
                svc = dataclasses.replace(svc, env={**svc.env, ENV_CONFIG: str(self.creds.client_config(svc.name))})
            if svc.name == "recorder":  # on the other host: it writes every service's clock offset
                svc = dataclasses.replace(svc, args=[*svc.args, "--set", f"clock_sync_period_s={CLOCK_SYNC_S}"])
            services.append(svc)
        launch = dataclasses.replace(launch, service=services)
        parts = {
            "router": subset(launch, ["router"]),
            "offboard": subset(launch, list(OFFBOARD_SERVICES)),
            "robot": subset(launch, list(ROBOT_SERVICES)),
        }
        files = {}
        for name, part in parts.items():
            files[name] = self.out / f"{name}.toml"
            files[name].write_text(dump_launch(part))
        return files

    def _env(self, offboard: bool) -> dict[str, str]:
        env = dict(os.environ, OMP_NUM_THREADS="1")
        env[ENV_NAMESPACE] = self.namespace
        env.pop(ENV_CONFIG, None)
        if self.creds is not None:  # the launcher's own login, dialling its host's route
            env[ENV_CONFIG] = str(self._launcher_config(offboard))
            # the identity configs carry their endpoints; an inherited router (a test fixture's,
            # in the full suite) would win over them in the launcher and be the wrong one
            env.pop(ENV_ROUTER, None)
            return env
        if offboard:
            env[ENV_CONFIG] = str(REMOTE_CONFIG)
            env[ENV_ROUTER] = f"tcp/{RELAY_IP}:{PORT}"
        else:
            env[ENV_ROUTER] = f"tcp/127.0.0.1:{PORT}"
        return env

    def _launch(self, name: str, file: Path, ns: str, offboard: bool) -> None:
        cmd = [*self.hosts.exec(ns)]
        if offboard and self.clock_shift_s:
            cmd += ["unshare", "--time", "--monotonic", str(int(self.clock_shift_s)), "--fork", "--kill-child=SIGINT"]
        cmd += [sys.executable, "-m", "tools.launch", str(file), "--namespace", self.namespace]
        cmd += ["--log-dir", str(self.out / f"logs-{name}")]
        log = (self.out / f"launch-{name}.log").open("ab")
        self.procs[name] = subprocess.Popen(
            cmd, env=self._env(offboard), stdout=log, stderr=subprocess.STDOUT, start_new_session=True
        )

    def _credentials(self) -> Credentials:
        offboard = {name: f"tcp/{RELAY_IP}:{PORT}" for name in OFFBOARD_SERVICES}
        return generate(
            self.out / "creds",
            namespace=self.namespace,
            router=f"tcp/127.0.0.1:{PORT}",
            listen=[f"tcp/127.0.0.1:{PORT}", f"tcp/{ROBOT_IP}:{PORT}"],
            clients={**offboard, "monitor": f"tcp/{ROBOT_IP}:{PORT}"},
            tls=True,
        )

    def _launcher_config(self, offboard: bool) -> Path:
        """The launcher identity has one config; the offboard launcher's copy dials the relay."""
        base = self.creds.client_config("launcher")
        if not offboard:
            return base
        tree = json5.loads(base.read_text())
        tree["connect"]["endpoints"] = [f"tls/{RELAY_IP}:{PORT}"]
        path = base.with_name("launcher-offboard.json5")
        write_private(path, json.dumps(tree, indent=1))
        return path

    # ------------------------------------------------------------------ lifecycle
    def start(self, timeout_s: float = 150.0) -> None:
        self.out.mkdir(parents=True, exist_ok=True)
        if self.secure:
            self.creds = self._credentials()
        files = self._files()
        l = self.link
        self.relay = Relay(
            (RELAY_IP, PORT), (ROBOT_IP, PORT), l.delay_s, l.jitter_s, stall_every_s=l.stall_every_s, stall_s=l.stall_s
        )
        self._launch("router", files["router"], self.hosts.robot, offboard=False)
        self._wait_port(ROBOT_IP, PORT, 20.0)
        if self.creds is not None:  # an operator's tool: the monitor identity, straight to the robot
            self.bus = Bus("monitor", namespace=self.namespace, config=self.creds.client_config("monitor"))
        else:
            self.bus = Bus("observer", namespace=self.namespace, config=REMOTE_CONFIG, router=f"tcp/{ROBOT_IP}:{PORT}")
        self.monitor = EpisodeMonitor(self.bus, self.goal, self.tolerance)
        self._launch("offboard", files["offboard"], self.hosts.offboard, offboard=True)
        self._wait_diag(OFFBOARD_SERVICES, timeout_s)
        self._launch("robot", files["robot"], self.hosts.robot, offboard=False)
        self._wait_diag(ROBOT_SERVICES, timeout_s)

    def _wait_port(self, host: str, port: int, timeout_s: float) -> None:
        end = time.monotonic() + timeout_s
        while time.monotonic() < end:
            try:
                socket.create_connection((host, port), timeout=0.5).close()
                return
            except OSError:
                time.sleep(0.1)
        raise RuntimeError(f"the robot's router never listened on {host}:{port}")

    def _wait_diag(self, services: tuple[str, ...], timeout_s: float) -> None:
        end = time.monotonic() + timeout_s
        while time.monotonic() < end:
            if all(s in self.monitor.diag for s in services):
                return
            for name, p in self.procs.items():
                if p.poll() is not None:
                    raise RuntimeError(f"the {name} launcher exited ({p.returncode}): see {self.out}/launch-{name}.log")
            time.sleep(0.2)
        missing = [s for s in services if s not in self.monitor.diag]
        raise RuntimeError(f"no diagnostics from {missing} within {timeout_s:.0f} s")

    def run_until(self, done, timeout_s: float) -> bool:
        """Poll ``done(monitor)`` until true (True) or ``timeout_s`` wall seconds pass (False)."""
        end = time.monotonic() + timeout_s
        while time.monotonic() < end:
            if done(self.monitor):
                return True
            if self.monitor.falls:
                return False
            time.sleep(0.1)
        return False

    def stop(self) -> None:
        """The robot part first (the offboard recorder records its last diagnostics), then the
        offboard part, then the router; each launcher stops its services in reverse order."""
        for name in ("robot", "offboard", "router"):
            p = self.procs.get(name)
            if p is None or p.poll() is not None:
                continue
            try:
                os.killpg(p.pid, signal.SIGINT)
            except ProcessLookupError:
                continue
            try:
                p.wait(STOP_TIMEOUT_S)
            except subprocess.TimeoutExpired:
                os.killpg(p.pid, signal.SIGKILL)
                p.wait(5.0)
            if name == "offboard":
                time.sleep(0.5)
        if self.bus is not None:
            self.bus.close()
            self.bus = None
        if self.relay is not None:
            self.relay.close()

    def counters(self, service: str) -> dict[str, int]:
        d: msgs.Diagnostics | None = self.monitor.diag.get(service) if self.monitor else None
        return {c.name: c.value for c in d.counters} if d else {}

    def goal_publisher(self):
        return self.bus.publisher(topics.GOAL)

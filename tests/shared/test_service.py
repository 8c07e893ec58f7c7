"""Service lifecycle in a real subprocess: liveliness, diagnostics, clean SIGTERM/SIGINT."""

from __future__ import annotations

import re
import signal
import subprocess
import sys

import pytest

from shared import msgs, topics
from shared.transport import Bus
from tests.conftest import wait_for

CHILD = """
import sys
from shared.service import Service, run_service

class Ticker(Service):
    name = "ticker"
    def step(self, tick, t_s):
        pass

sys.exit(run_service("ticker", "test service", None, None, lambda bus, cfg, args: Ticker(bus, 200.0)))
"""


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT])
def test_service_diagnostics_liveliness_and_clean_shutdown(router_endpoint, namespace, sig):
    watcher = Bus("watcher", namespace=namespace)
    diags: list[msgs.Diagnostics] = []
    alive: list[tuple[str, bool]] = []
    watcher.subscribe(topics.diagnostics("ticker"), diags.append)
    watcher.watch_alive(lambda s, a: alive.append((s, a)))
    proc = subprocess.Popen([sys.executable, "-c", CHILD, "--namespace", namespace], stderr=subprocess.PIPE, text=True)
    try:
        assert wait_for(lambda: ("ticker", True) in alive)
        assert wait_for(lambda: len(diags) >= 2)
        d = diags[-1]
        assert d.service == "ticker" and d.state == "active"
        assert d.loop.nominal_period_us == pytest.approx(5000)
        assert d.loop.cycles > 100 and d.rss_mb > 10
        proc.send_signal(sig)
        assert proc.wait(timeout=5) == 0, proc.stderr.read()
        assert wait_for(lambda: ("ticker", False) in alive)
        assert diags[-1].state == "stopping"
    finally:
        proc.kill()
        watcher.close()


def test_bad_config_key_exits_with_one_line(tmp_path):
    code = """
import dataclasses, sys
from shared.service import Service, run_service
@dataclasses.dataclass(frozen=True)
class Cfg:
    rate_hz: float
sys.exit(run_service("x", "x", Cfg, None, lambda bus, cfg, args: Service(bus, cfg.rate_hz)))
"""
    cfg = tmp_path / "c.toml"
    cfg.write_text('rate_hz = "fast"\n')
    out = subprocess.run([sys.executable, "-c", code, "--config", str(cfg)], capture_output=True, text=True, timeout=30)
    assert out.returncode == 2
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1 and "key 'rate_hz': expected float, got str" in lines[0] and str(cfg) in lines[0]


def test_wiring_other_topics_than_declared_stops_the_start(router_endpoint, namespace):
    """Declared ports are checked against what configure() wires, before the service runs."""
    from shared.service import Ports, PortsError, Service, check_ports

    class Declared(Service):
        name = "declared"
        ports = Ports(inputs=(topics.GOAL,), outputs=(topics.PATH,), trigger=topics.GOAL)

        def __init__(self, bus, sub, pub):
            super().__init__(bus, None)
            self.sub, self.pub = sub, pub

        def configure(self):
            self.bus.subscribe(self.sub, lambda m: True)
            self.bus.publisher(self.pub)

    for sub, pub, problem in (
        (topics.GOAL, topics.PATH, None),
        (topics.CROWD, topics.PATH, "inputs wired but not declared: ['crowd/state']"),
        (topics.GOAL, topics.STEP_COMMAND, "declared outputs not wired: ['plan/path']"),
    ):
        with Bus("declared", namespace=namespace) as bus:
            svc = Declared(bus, sub, pub)
            svc.configure()
            if problem is None:
                check_ports(svc)
            else:
                with pytest.raises(PortsError, match=re.escape(problem)):
                    check_ports(svc)

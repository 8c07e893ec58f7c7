"""Two "hosts" on this machine: Linux network namespaces made and removed by the test itself.

    robot ns     10.77.1.2/24 --veth-- 10.77.1.1 (this, the root namespace)
    offboard ns  10.77.2.2/24 --veth-- 10.77.2.1 (this, the root namespace)

IP forwarding stays off here, so the two namespaces reach each other only through a relay in
this process (tests/multihost/relay.py: offboard dials 10.77.2.1, the relay dials the robot).
Only addresses inside these namespaces carry traffic. Each side also has its own loopback.
"""

from __future__ import annotations

import dataclasses
import os
import re
import shutil
import signal
import subprocess

ROBOT_IP, ROBOT_PEER_IP = "10.77.1.2", "10.77.1.1"  # robot side, and this end of its link
OFFBOARD_IP, RELAY_IP = "10.77.2.2", "10.77.2.1"
PREFIX = "dnh"  # every namespace and root-side link this module makes starts with it


class UnavailableError(RuntimeError):
    """Namespaces cannot be made here (not root, no iproute2): the test skips, saying why."""


@dataclasses.dataclass(frozen=True)
class TwoHosts:
    robot: str
    offboard: str
    links: tuple[str, ...]  # root-side veth ends

    def exec(self, ns: str) -> list[str]:
        """Command prefix that runs a program inside namespace ``ns``."""
        return ["ip", "netns", "exec", ns]


def _ip(*args: str) -> None:
    done = subprocess.run(["ip", *args], capture_output=True, text=True)
    if done.returncode != 0:
        raise UnavailableError(f"ip {' '.join(args)}: {done.stderr.strip()}")


def _cleanup_stale() -> None:
    """Namespaces and links a killed earlier run left behind (their owner pid is gone)."""
    listed = subprocess.run(["ip", "netns", "list"], capture_output=True, text=True).stdout
    for m in re.finditer(rf"^({PREFIX}[ro](\d+))", listed, re.M):
        if not os.path.exists(f"/proc/{m.group(2)}"):
            remove_namespace(m.group(1))
    links = subprocess.run(["ip", "-o", "link"], capture_output=True, text=True).stdout
    for m in re.finditer(rf"^\d+: ({PREFIX}[ab](\d+))@", links, re.M):
        if not os.path.exists(f"/proc/{m.group(2)}"):
            subprocess.run(["ip", "link", "del", m.group(1)], capture_output=True)


def create() -> TwoHosts:
    """Make both namespaces and links (named after this pid); UnavailableError if this machine cannot."""
    if shutil.which("ip") is None:
        raise UnavailableError("iproute2 (ip) is not installed")
    if os.geteuid() != 0:
        raise UnavailableError("network namespaces need root")
    _cleanup_stale()
    pid = os.getpid()
    hosts = TwoHosts(f"{PREFIX}r{pid}", f"{PREFIX}o{pid}", (f"{PREFIX}a{pid}", f"{PREFIX}b{pid}"))
    try:
        for ns, link, inner, here, there in (
            (hosts.robot, hosts.links[0], "eth0", ROBOT_PEER_IP, ROBOT_IP),
            (hosts.offboard, hosts.links[1], "eth0", RELAY_IP, OFFBOARD_IP),
        ):
            _ip("netns", "add", ns)
            _ip("link", "add", link, "type", "veth", "peer", "name", inner, "netns", ns)
            _ip("addr", "add", f"{here}/24", "dev", link)
            _ip("link", "set", link, "up")
            _ip("-n", ns, "addr", "add", f"{there}/24", "dev", inner)
            _ip("-n", ns, "link", "set", inner, "up")
            _ip("-n", ns, "link", "set", "lo", "up")
    except UnavailableError:
        remove(hosts)
        raise
    return hosts


def remove_namespace(ns: str) -> None:
    """Kill whatever still runs inside ``ns``, then delete it (its veth end goes with it)."""
    pids = subprocess.run(["ip", "netns", "pids", ns], capture_output=True, text=True).stdout.split()
    for p in pids:
        try:
            os.kill(int(p), signal.SIGKILL)
        except (ProcessLookupError, ValueError):
            pass
    subprocess.run(["ip", "netns", "del", ns], capture_output=True)


def remove(hosts: TwoHosts) -> None:
    for ns in (hosts.robot, hosts.offboard):
        remove_namespace(ns)
    for link in hosts.links:
        subprocess.run(["ip", "link", "del", link], capture_output=True)

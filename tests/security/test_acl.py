"""Only the WBC's joint commands reach the sim; intruders are refused or dropped by the router.

Setup (one enforcing router per module, see conftest): a "sim" subscriber in
its own process with the sim login, the legitimate "wbc" publisher, and
intruders: (1) a valid login without the right ("mpc"), also spoofing
header.source="wbc"; (2) the wbc login with a wrong password; (3) no
credentials; (4) a peer that listens and gossips, trying to get a direct link
to the sim instead of going through the router. Senders tag ``for_tick``
(``tag * 1e6 + i``) so the sim can tell who got through.
"""

from __future__ import annotations

import copy
import dataclasses
import json
import time
from pathlib import Path
from typing import Any

import json5
import psutil
import pytest
import zenoh

import robot_model as rm
from shared import msgs, topics
from shared.transport import Bus, Publisher, TransportError
from shared.transport import free_loopback_port as free_port
from shared.transport_qos import QoS
from tests.conftest import wait_for
from tests.security.conftest import SecureNet
from tests.security.procs import Child
from tests.security.sim_probe import TAG

# Same keys and types as the stack, but congestion BLOCK instead of CONTROL's DROP: on a
# loaded 2-core CI box DROP may shed a few commands, and this test counts ACL decisions only.
JOINT_COMMAND = dataclasses.replace(topics.JOINT_COMMAND, qos=QoS.PLAN)
ROBOT_STATE = dataclasses.replace(topics.ROBOT_STATE, qos=QoS.PLAN)
N_LEGIT = 200
N_INTRUDER = 100
CMD_KEY = "digit/cmd/joint"


def start_sim(net: SecureNet, config: Path, name: str = "sim_probe") -> Child:
    sim = Child("tests.security.sim_probe", ["--config", str(config)], net.tmp / f"{name}.log")
    sim.expect("READY")
    return sim


def wait_matching(pub: Publisher, timeout_s: float = 5.0) -> bool:
    return wait_for(lambda: pub.matched, timeout_s)


def wait_delivered(sim: Child, tag: int, n: int, timeout_s: float = 10.0) -> bool:
    """Until the sim has received ``n`` commands tagged ``tag`` (it answers ``count``)."""
    return wait_for(lambda: sim.request_json("count")["by_tag"].get(str(tag), 0) >= n, timeout_s, poll_s=0.05)


def wait_denied(net: SecureNet, before: Any, user: str, key: str, n: int, timeout_s: float = 10.0) -> bool:
    """Until the router has logged ``n`` denied puts of ``user`` on ``key`` since ``before``."""
    return wait_for(lambda: (net.denials() - before).get((user, "Put", "ingress", key), 0) >= n, timeout_s, 0.05)


def command(tag: int, i: int) -> msgs.JointCommand:
    return msgs.JointCommand(torque_nm=[0.1 * tag] * rm.NUM_JOINTS, for_tick=tag * TAG + i)


def spoofed(i: int) -> bytes:
    """A command claiming to come from the WBC, with a plausible next sequence number."""
    cmd = command(5, i)
    cmd.header.source = "wbc"
    cmd.header.seq = N_LEGIT + 1 + i
    cmd.header.stamp_ns = time.monotonic_ns()
    return cmd.SerializeToString()


def variant(net: SecureNet, name: str, change: dict[str, Any]) -> Path:
    """A copy of ``name``'s client config with top-level sections replaced (None: removed)."""
    tree = json5.loads(net.config(name).read_text())
    for key, value in change.items():
        if value is None:
            tree.pop(key, None)
        else:
            tree[key] = value
    path = net.tmp / f"{name}-{len(list(net.tmp.iterdir()))}.json5"
    path.write_text(json.dumps(tree))
    return path


def bad_password(net: SecureNet) -> Path:
    tree = json5.loads(net.config("wbc").read_text())
    auth = copy.deepcopy(tree["transport"])
    auth["auth"]["usrpwd"]["password"] = "guessed-" + auth["auth"]["usrpwd"]["password"][:4]
    return variant(net, "wbc", {"transport": auth})


def test_only_wbc_joint_commands_reach_the_sim(secure_net: SecureNet) -> None:
    net = secure_net
    before = net.denials()
    sim = start_sim(net, net.config("sim"))
    opened: list[Bus] = []
    try:
        wbc = Bus("wbc", config=net.config("wbc"))
        opened.append(wbc)
        legit = wbc.publisher(JOINT_COMMAND)
        assert wait_matching(legit), "the WBC never saw the sim's subscription"

        # (1) a valid login without the right: it sees the subscriber, so its puts do reach the router.
        mpc = Bus("mpc", config=net.config("mpc"))
        opened.append(mpc)
        wrong_right = mpc.publisher(JOINT_COMMAND)
        assert wait_matching(wrong_right), "mpc should learn about the subscriber (discovery rule)"

        # (2) the WBC's login with a wrong password and (3) no credentials: refused at connection time.
        for cfg in (bad_password(net), variant(net, "wbc", {"transport": None})):
            with pytest.raises(TransportError):
                opened.append(Bus("wbc", config=cfg))

        # (4) bypass: the sim must not listen anywhere, so there is nothing to connect to directly ...
        sim_ports = [c.laddr.port for c in psutil.Process(sim.pid).net_connections("tcp") if c.status == "LISTEN"]
        assert sim_ports == [], f"the sim listens on {sim_ports}: a peer could bypass the router"
        # ... and a gossiping, listening peer with a valid login gets no direct link to it either.
        bypass_cfg = variant(
            net,
            "mpc",
            {
                "mode": "peer",
                "listen": {"endpoints": [f"tcp/127.0.0.1:{free_port()}"]},
                "scouting": {"multicast": {"enabled": False}, "gossip": {"enabled": True}},
            },
        )
        bypass = Bus("intruder", config=bypass_cfg)
        opened.append(bypass)
        bypass_pub = bypass.publisher(JOINT_COMMAND)

        for i in range(1, N_LEGIT + 1):
            legit.publish(command(0, i))
            if i <= N_INTRUDER:
                wrong_right.publish(command(1, i))
                wrong_right.put_bytes(spoofed(i))
                bypass_pub.publish(command(4, i))
            time.sleep(0.0005)  # pacing: a command stream at about the WBC's rate, not a burst
        # every legitimate command landed, and the router decided (refused) every intruder put:
        # nothing of theirs can still be on its way to the sim
        assert wait_delivered(sim, 0, N_LEGIT), "legitimate WBC commands did not all arrive"
        assert wait_denied(net, before, "mpc", CMD_KEY, 3 * N_INTRUDER), "the router did not refuse every intruder"
        report = sim.request_json("report")
    finally:
        for bus in opened:
            bus.close()
        sim.stop()

    delivered = report["by_tag"]
    print(f"\nACL: delivered to sim {delivered} (tag 0 = wbc); sim drops {report['counters']}")
    assert delivered.get("0") == N_LEGIT, f"legitimate WBC commands lost: {report}"
    assert sum(v for k, v in delivered.items() if k != "0") == 0, f"unauthorized commands reached the sim: {report}"
    assert report["by_source"] == {"wbc": N_LEGIT}
    assert report["counters"] == {}, "no drops expected at the sim"
    assert report["peers"] == [] and len(report["routers"]) == 1, "the sim must only be linked to the router"

    # The router itself saw and refused every intruder put (not just the intruder's own library).
    denied = net.denials() - before
    put_denied = {k: v for k, v in denied.items() if k[1] == "Put" and k[2] == "ingress" and k[3] == CMD_KEY}
    print(f"ACL: router denials of '{CMD_KEY}' puts: {put_denied}")
    assert put_denied.get(("mpc", "Put", "ingress", CMD_KEY), 0) >= 3 * N_INTRUDER


def test_replay_identity_cannot_publish_into_the_robot_namespace(secure_net: SecureNet) -> None:
    net = secure_net
    before = net.denials()
    seen: dict[str, int] = {}

    def on_sample(sample: zenoh.Sample) -> None:
        key = str(sample.key_expr)
        seen[key] = seen.get(key, 0) + 1

    with Bus("monitor", config=net.config("monitor")) as monitor:
        monitor.raw_subscribe("digit/**", on_sample)
        monitor.raw_subscribe("replay/**", on_sample)
        with Bus("replay", namespace="replay", config=net.config("replay")) as replay:
            own = replay.publisher(ROBOT_STATE)  # replay/state/robot: its sandbox
            into_robot = [replay.publisher(t, key=f"digit/{t.key}") for t in (ROBOT_STATE, JOINT_COMMAND)]
            assert wait_matching(own) and all(wait_matching(p) for p in into_robot)
            for _ in range(50):
                own.publish(msgs.RobotState(tick=1))
                for pub in into_robot:
                    pub.put_bytes(pub.topic.msg_type().SerializeToString())
                time.sleep(0.001)  # pacing: a replay streams at a rate, not in one burst
            # all 50 sandboxed states arrived and the router refused every put into digit/: none
            # of those can still be on its way to the monitor
            assert wait_for(lambda: seen.get("replay/state/robot", 0) >= 50)
            for key in ("digit/state/robot", "digit/cmd/joint"):
                assert wait_denied(net, before, "replay", key, 50), f"router did not refuse {key}"
    print(f"\nreplay sandbox: keys seen by the monitor {seen}")
    assert seen.get("replay/state/robot") == 50
    assert not [k for k in seen if k.startswith("digit/")], f"replay reached the robot namespace: {seen}"
    denied = net.denials() - before
    for key in ("digit/state/robot", "digit/cmd/joint"):
        assert denied.get(("replay", "Put", "ingress", key), 0) >= 50, f"router did not refuse {key}: {denied}"


def test_pitfall_a_listening_consumer_is_bypassable(secure_net: SecureNet) -> None:
    """Control for the counting above: a sim left at the local default (peer, listening,
    no auth) takes commands from anyone who connects to it directly. This is why every
    secure config is client mode with no listen endpoint.

    (Observed, not relied on: a peer that has a usrpwd login but no dictionary_file
    refuses every inbound link, with or without credentials.)"""
    port = free_port()
    misconfigured = variant(
        secure_net,
        "sim",
        {
            "mode": "peer",
            "connect": {"endpoints": []},
            "listen": {"endpoints": [f"tcp/127.0.0.1:{port}"]},
            "transport": None,
        },
    )
    sim = start_sim(secure_net, misconfigured, "sim_pitfall")
    try:
        direct = {
            "mode": "peer",
            "connect": {"endpoints": [f"tcp/127.0.0.1:{port}"]},
            "listen": {"endpoints": []},
            "scouting": {"multicast": {"enabled": False}, "gossip": {"enabled": False}},
        }
        with Bus("intruder", zenoh_config=zenoh.Config.from_json5(json.dumps(direct))) as intruder:
            pub = intruder.publisher(JOINT_COMMAND)
            assert wait_matching(pub)
            for i in range(1, 21):
                pub.publish(command(4, i))
            assert wait_delivered(sim, 4, 20), "expected the bypass to work on a listening peer"
            report = sim.request_json("report")
    finally:
        sim.stop()
    assert report["by_tag"].get("4") == 20, f"expected the bypass to work on a listening peer: {report}"


def test_liveliness_works_for_the_launcher_and_tokens_are_per_identity(secure_net: SecureNet) -> None:
    """The launcher sees each service's own token; a login cannot declare another's token."""
    seen: set[str] = set()  # services ever seen alive
    with Bus("launcher", config=secure_net.config("launcher")) as launcher:
        launcher.watch_alive(lambda svc, alive: seen.add(svc) if alive else None)
        with Bus("wbc", config=secure_net.config("wbc")) as wbc, Bus("sim", config=secure_net.config("mpc")) as fake:
            wbc.declare_alive()
            fake.declare_alive()  # mpc's login declaring digit/alive/sim
            # canary: then its own token on the same session; once the launcher sees it, the
            # router has already decided on the forged one declared before
            canary = fake.session.liveliness().declare_token(fake.key("alive/mpc"))
            assert wait_for(lambda: "wbc" in seen and "mpc" in seen, 5)
            canary.undeclare()
    assert "wbc" in seen
    assert "sim" not in seen, f"a token under another identity's name got through: {seen}"

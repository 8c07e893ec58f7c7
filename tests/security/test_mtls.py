"""Mutual TLS on top of the password: a subject must match both its login and its certificate."""

from __future__ import annotations

import json
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import json5
import pytest

from shared import msgs, topics
from shared.transport import Bus, TransportError
from shared.transport import free_loopback_port as free_port
from shared.zenoh.secure.make_credentials import Credentials, generate, make_tls
from tests.conftest import wait_for
from tests.security.procs import Child
from tests.security.sim_probe import TAG
from tests.security.test_acl import JOINT_COMMAND, command, wait_matching


@pytest.fixture(scope="module")
def tls_net(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Credentials]:
    tmp = tmp_path_factory.mktemp("mtls")
    creds = generate(tmp / "creds", router=f"tcp/127.0.0.1:{free_port()}", tls=True)
    router = Child("tests.security.acl_router", [str(creds.router_config)], tmp / "router.log")
    try:
        router.expect("READY")
        yield creds
    finally:
        router.stop()


def tls_variant(creds: Credentials, name: str, tls: dict[str, Any] | None, tag: str) -> Path:
    tree = json5.loads(creds.client_config(name).read_text())
    if tls is None:
        del tree["transport"]["link"]["tls"]["connect_certificate"]
        del tree["transport"]["link"]["tls"]["connect_private_key"]
    else:
        tree["transport"]["link"]["tls"].update(tls)
    path = creds.directory / f"{name}-{tag}.json5"
    path.write_text(json.dumps(tree))
    return path


def test_mtls_certificate_must_match_the_login(tls_net: Credentials, tmp_path: Path) -> None:
    creds = tls_net
    assert creds.router_endpoint.startswith("tls/127.0.0.1:")
    got: list[msgs.JointCommand] = []
    tls_dir = creds.directory / "tls"
    rogue = make_tls(tmp_path / "rogue", ["wbc"])["wbc"]  # another CA, CN=wbc
    rogue_cert = {"connect_certificate": rogue["cert"], "connect_private_key": rogue["key"]}
    with Bus("sim", config=creds.client_config("sim")) as sim:
        sim.subscribe(topics.JOINT_COMMAND, got.append, check_sequence=False)
        # wrong CA, and no client certificate at all: refused during the TLS handshake
        for cfg in (
            tls_variant(creds, "wbc", rogue_cert, "rogue"),
            tls_variant(creds, "wbc", None, "nocert"),
        ):
            with pytest.raises(TransportError):
                Bus("wbc", config=cfg).close()
        # the wbc password with the mpc's (valid) certificate: connects, but matches no subject
        swapped = tls_variant(
            creds,
            "wbc",
            {"connect_certificate": str(tls_dir / "mpc.pem"), "connect_private_key": str(tls_dir / "mpc.key")},
            "swapped",
        )
        with Bus("wbc", config=creds.client_config("wbc")) as wbc, Bus("wbc", config=swapped) as impostor:
            legit, fake = wbc.publisher(JOINT_COMMAND), impostor.publisher(JOINT_COMMAND)
            assert wait_matching(legit)
            for i in range(1, 51):
                legit.publish(command(0, i))
                fake.publish(command(2, i))
            # the impostor matches no subject: it never learns the sim's subscription, so its puts
            # have no route (and the router would refuse them); the WBC's, sent interleaved, land
            assert wait_for(lambda: sum(c.for_tick < TAG for c in got) >= 50), len(got)
            assert not fake.matched
    ticks = sorted(c.for_tick for c in got)
    print(f"\nmTLS: delivered {len(ticks)} (all from the wbc: {ticks == list(range(1, 51))})")
    assert ticks == list(range(1, 51))

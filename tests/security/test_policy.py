"""The shipped policy and the generated files, checked without a network."""

from __future__ import annotations

import json
import stat
import subprocess
from pathlib import Path

import json5
import pytest
import zenoh

from shared.zenoh.secure import make_credentials, policy

SECURE_DIR = Path(make_credentials.__file__).resolve().parent


def put_writers(acl: dict, key: str) -> set[str]:
    """Identities whose policy lets them put on ``key`` (ingress)."""
    rules = {r["id"]: r for r in acl["rules"]}
    out = set()
    for pol in acl["policies"]:
        for rid in pol["rules"]:
            r = rules[rid]
            is_put = "put" in r["messages"] and "ingress" in r["flows"]
            if is_put and any(zenoh.KeyExpr(k).intersects(zenoh.KeyExpr(key)) for k in r["key_exprs"]):
                out.update(pol["subjects"])
    return out


def test_only_wbc_commands_joints_and_only_sim_publishes_state() -> None:
    acl = policy.access_control()
    assert acl["default_permission"] == "deny"
    assert put_writers(acl, "digit/cmd/joint") == {"wbc"}
    assert put_writers(acl, "digit/state/robot") == {"sim"}
    # the low-level link: only the owner may say where its end listens, or carry its recorded copy
    assert put_writers(acl, "digit/link/wbc") == {"wbc"}
    assert put_writers(acl, "digit/link/sim") == {"sim"}
    assert put_writers(acl, "digit/batch/cmd/joint") == {"wbc"}
    assert put_writers(acl, "digit/batch/state/robot") == {"sim"}
    assert put_writers(acl, "digit/**") - {"replay"} == {i.name for i in policy.IDENTITIES} - {"replay"}
    assert "replay" not in put_writers(acl, "digit/**")
    assert put_writers(acl, "replay/**") == {"replay"}


def test_namespaces_are_parameters() -> None:
    acl = policy.access_control("robot7", "sandbox")
    assert put_writers(acl, "robot7/cmd/joint") == {"wbc"}
    assert put_writers(acl, "digit/**") == set()
    assert put_writers(acl, "sandbox/cmd/joint") == {"replay"}


def test_client_configs_never_listen_nor_scout() -> None:
    for ident in policy.IDENTITIES:
        cfg = policy.render_client(ident.name, "pw", "tcp/127.0.0.1:7447")
        assert cfg["mode"] == "client" and cfg["listen"]["endpoints"] == []
        assert cfg["scouting"] == {"multicast": {"enabled": False}, "gossip": {"enabled": False}}


def test_shipped_reference_configs_match_the_generator() -> None:
    for name, text in make_credentials.templates().items():
        shipped = SECURE_DIR / name
        assert shipped.read_text() == text, f"{shipped} is stale: run make_credentials --write-templates"
        zenoh.Config.from_json5(shipped.read_text())
        assert make_credentials.TEMPLATE_PASSWORD in text or name == "router.json5"


def test_generate_writes_private_files_and_keeps_passwords(tmp_path: Path) -> None:
    out = tmp_path / "secure"
    first = make_credentials.generate(out, router="tcp/127.0.0.1:17447")
    assert stat.S_IMODE(out.stat().st_mode) == 0o700
    for f in out.iterdir():
        assert stat.S_IMODE(f.stat().st_mode) == 0o600, f
    wbc = json5.loads(first.client_config("wbc").read_text())
    assert wbc["transport"]["auth"]["usrpwd"] == {"user": "wbc", "password": first.passwords["wbc"]}
    assert wbc["connect"]["endpoints"] == ["tcp/127.0.0.1:17447"]
    router = json5.loads(first.router_config.read_text())
    assert router["transport"]["auth"]["usrpwd"]["dictionary_file"] == str(out / "passwords.txt")
    zenoh.Config.from_json5(json.dumps(router))
    assert make_credentials.generate(out).passwords == first.passwords
    rotated = make_credentials.generate(out, rotate=True).passwords
    assert all(rotated[n] != first.passwords[n] for n in rotated)
    assert len(set(rotated.values())) == len(rotated)


def test_two_host_credentials_name_every_dialled_address(tmp_path: Path) -> None:
    """A router reached by loopback on the robot and through a link address from the offboard
    host: it listens on both, the offboard identity dials its own route, and the router's
    certificate names both addresses (a TLS client checks the address it dialled)."""
    creds = make_credentials.generate(
        tmp_path / "secure",
        router="tcp/127.0.0.1:17447",
        listen=["tcp/127.0.0.1:17447", "tcp/10.77.1.2:17447"],
        clients={"planner": "tcp/10.77.2.1:17447"},
        tls=True,
    )
    router = json5.loads(creds.router_config.read_text())
    assert router["listen"]["endpoints"] == ["tls/127.0.0.1:17447", "tls/10.77.1.2:17447"]
    zenoh.Config.from_json5(json.dumps(router))
    assert json5.loads(creds.client_config("planner").read_text())["connect"]["endpoints"] == ["tls/10.77.2.1:17447"]
    assert json5.loads(creds.client_config("wbc").read_text())["connect"]["endpoints"] == ["tls/127.0.0.1:17447"]
    text = subprocess.run(
        ["openssl", "x509", "-noout", "-ext", "subjectAltName", "-in", str(creds.directory / "tls" / "router.pem")],
        capture_output=True,
        text=True,
        check=True,
    ).stdout
    assert all(f"IP Address:{ip}" in text for ip in ("127.0.0.1", "10.77.1.2", "10.77.2.1")), text
    with pytest.raises(ValueError, match="unknown identities"):
        make_credentials.generate(tmp_path / "bad", clients={"plannr": "tcp/10.0.0.1:7447"})

"""Who may put and subscribe what: the access-control policy of the secure mode.

One ``Identity`` per service login. Keys are templates: ``{ns}`` is the robot
namespace (``digit``), ``{replay}`` the sandbox namespace a replay runs in
(``replay``). ``render_router`` turns the table into the ``access_control``
section of the enforcing router's Zenoh config (default deny: anything not
listed here is dropped by the router); ``render_client`` writes one client
config per identity.

Rules per identity (flow seen from the router):
- ``put`` ingress on its ``publishes`` keys (the actual write gate);
- ``declare_subscriber`` ingress and ``put`` egress on its ``subscribes`` keys;
- ``liveliness_token`` ingress on ``{ns}/alive/<name>`` (its own token only);
- ``declare_subscriber`` egress on its ``discovery`` keys: the identity learns
  *which* keys have subscribers (metadata, no data). Without it a client never
  sends the put at all (zenoh filters writes on the sending side); with it
  the router is the one that refuses, which is what tests/security checks;
- ``declare_queryable`` / ``reply`` ingress and ``query`` egress on
  ``{ns}/clock/<name>``: it answers clock queries (shared/clock_sync.py), its own only;
- ``queries_clocks``: ``query`` ingress and ``reply`` egress on ``{ns}/clock/*``, for
  the tools that map another host's stamps into their clock (monitor, launcher, recorder).
"""

from __future__ import annotations

import dataclasses
from typing import Any

from shared.lockstep import PARTICIPANTS

NS = "{ns}"
REPLAY = "{replay}"
DEFAULT_NAMESPACE = "digit"
DEFAULT_REPLAY_NAMESPACE = "replay"


@dataclasses.dataclass(frozen=True)
class Identity:
    name: str
    publishes: tuple[str, ...] = ()
    subscribes: tuple[str, ...] = ()
    watches_alive: tuple[str, ...] = ()  # liveliness subscriptions (launcher, monitor)
    token_ns: str = NS  # namespace of its own liveliness token / diag / events
    discovery: tuple[str, ...] = (f"{NS}/**", f"{REPLAY}/**")
    queries_clocks: bool = False

    def own(self, kind: str) -> str:
        return f"{self.token_ns}/{kind}/{self.name}"

    def put_keys(self) -> tuple[str, ...]:
        return (*self.publishes, self.own("diag"), self.own("events"), self.own("health"))


def _ns(*relative: str) -> tuple[str, ...]:
    return tuple(f"{NS}/{r}" for r in relative)


def _lockstep(name: str) -> tuple[tuple[str, ...], tuple[str, ...]]:
    """(puts, subscriptions) of a lockstep participant: its own join and answers, its own ticks.
    Only the sim may put ticks, and each answer is its participant's, so no one can advance the
    episode or speak for another service."""
    return _ns(f"lockstep/join/{name}", f"lockstep/done/{name}"), _ns(f"lockstep/tick/{name}")


_SIM_LOCKSTEP = (
    _ns(*(f"lockstep/tick/{n}" for n in PARTICIPANTS)),
    _ns(*(f"lockstep/{k}/{n}" for k in ("join", "done") for n in PARTICIPANTS)),
)


def _with(puts: tuple[str, ...], subs: tuple[str, ...], extra: tuple[tuple[str, ...], tuple[str, ...]]):
    return (*puts, *extra[0]), (*subs, *extra[1])


IDENTITIES: tuple[Identity, ...] = (
    # link/<name>: where its end of the low-level link receives (shared/lowlevel.py); only the
    # peer may read it, and only the owner may put it, so no one else can redirect the 1 kHz pair
    Identity(
        "sim",
        *_with(
            _ns("state/robot", "state/pose", "crowd/state", "viz/scene", "viz/tf", "link/sim", "batch/state/robot"),
            _ns("cmd/joint", "link/wbc"),
            _SIM_LOCKSTEP,
        ),
    ),
    Identity(
        "wbc",
        *_with(
            _ns("cmd/joint", "gait/status", "link/wbc", "batch/cmd/joint"),
            _ns("state/robot", "plan/step", "link/sim"),
            _lockstep("wbc"),
        ),
    ),
    Identity(
        "mpc",
        *_with(_ns("plan/step"), _ns("crowd/state", "gait/status", "plan/goal", "plan/path"), _lockstep("mpc")),
    ),
    Identity("planner", *_with(_ns("plan/path"), _ns("crowd/state", "plan/goal", "state/pose"), _lockstep("planner"))),
    Identity("goal", *_with(_ns("plan/goal"), _ns("plan/goal"), _lockstep("goal"))),
    Identity("viz", *_with(_ns("viz/plan"), _ns("plan/path", "plan/step", "gait/status"), _lockstep("viz"))),
    Identity("recorder", (), (f"{NS}/**", f"{REPLAY}/**"), (f"{NS}/alive/*",), queries_clocks=True),
    # The replay lives in its sandbox: everything under {replay}/**, nothing under {ns}.
    Identity(
        "replay",
        (f"{REPLAY}/**",),
        (f"{REPLAY}/**",),
        (f"{REPLAY}/alive/*",),
        token_ns=REPLAY,
    ),
    # the launcher supervises: liveliness tokens and heartbeats of every service
    Identity("launcher", (), _ns("health/*"), _ns("alive/*"), queries_clocks=True),
    Identity("monitor", (), (f"{NS}/**", f"{REPLAY}/**"), (f"{NS}/alive/*", f"{REPLAY}/alive/*"), queries_clocks=True),
)

BY_NAME: dict[str, Identity] = {i.name: i for i in IDENTITIES}


def _fill(keys: tuple[str, ...], namespace: str, replay_namespace: str) -> list[str]:
    out: list[str] = []
    for k in keys:
        key = k.replace(NS, namespace).replace(REPLAY, replay_namespace)
        if key not in out:
            out.append(key)
    return out


def _rule(rule_id: str, messages: list[str], flows: list[str], keys: list[str]) -> dict[str, Any]:
    return {"id": rule_id, "messages": messages, "flows": flows, "permission": "allow", "key_exprs": keys}


def identity_rules(ident: Identity, namespace: str, replay_namespace: str) -> list[dict[str, Any]]:
    """The ACL rules of one identity (ids prefixed with its name)."""

    def fill(keys: tuple[str, ...]) -> list[str]:
        return _fill(keys, namespace, replay_namespace)

    n = ident.name
    rules = [
        _rule(f"{n}-put", ["put"], ["ingress"], fill(ident.put_keys())),
        _rule(f"{n}-token", ["liveliness_token"], ["ingress"], fill((ident.own("alive"),))),
        _rule(f"{n}-discovery", ["declare_subscriber"], ["egress"], fill(ident.discovery)),
        _rule(f"{n}-clock", ["declare_queryable", "reply"], ["ingress"], fill((ident.own("clock"),))),
        _rule(f"{n}-clock-asked", ["query"], ["egress"], fill((ident.own("clock"),))),
    ]
    if ident.queries_clocks:
        clocks = fill((f"{ident.token_ns}/clock/*",))
        rules.append(_rule(f"{n}-ask-clocks", ["query"], ["ingress"], clocks))
        rules.append(_rule(f"{n}-clock-replies", ["reply"], ["egress"], clocks))
    if ident.subscribes:
        rules.append(_rule(f"{n}-sub", ["declare_subscriber"], ["ingress"], fill(ident.subscribes)))
        rules.append(_rule(f"{n}-recv", ["put"], ["egress"], fill(ident.subscribes)))
    if ident.watches_alive:
        watched = fill(ident.watches_alive)
        rules.append(_rule(f"{n}-watch", ["declare_liveliness_subscriber", "liveliness_query"], ["ingress"], watched))
        rules.append(_rule(f"{n}-alive", ["liveliness_token"], ["egress"], watched))
    return rules


def access_control(
    namespace: str = DEFAULT_NAMESPACE,
    replay_namespace: str = DEFAULT_REPLAY_NAMESPACE,
    *,
    tls: bool = False,
) -> dict[str, Any]:
    """The router's ``access_control`` section. With ``tls`` a subject must match
    both its login and its certificate common name."""
    if namespace == replay_namespace:
        raise ValueError("the replay namespace must differ from the robot namespace")
    rules: list[dict[str, Any]] = []
    subjects: list[dict[str, Any]] = []
    policies: list[dict[str, Any]] = []
    for ident in IDENTITIES:
        own = identity_rules(ident, namespace, replay_namespace)
        rules.extend(own)
        subject: dict[str, Any] = {"id": ident.name, "usernames": [ident.name]}
        if tls:
            subject["cert_common_names"] = [ident.name]
        subjects.append(subject)
        policies.append({"id": ident.name, "rules": [r["id"] for r in own], "subjects": [ident.name]})
    return {
        "enabled": True,
        "default_permission": "deny",
        "rules": rules,
        "subjects": subjects,
        "policies": policies,
    }


def scouting_off() -> dict[str, Any]:
    return {"multicast": {"enabled": False}, "gossip": {"enabled": False}}


def shared_memory_off() -> dict[str, Any]:
    """Zenoh's shared-memory transport is off in every config the project ships (docs/ARCHITECTURE.md
    "How processes talk"): payloads travel over the authenticated link, never through /dev/shm."""
    return {"enabled": False}


def render_router(
    listen: str | list[str],
    dictionary_file: str,
    *,
    namespace: str = DEFAULT_NAMESPACE,
    replay_namespace: str = DEFAULT_REPLAY_NAMESPACE,
    tls: dict[str, str] | None = None,
) -> dict[str, Any]:
    """Config of the enforcing router. ``listen``: its endpoint(s) (several where clients reach it
    by different addresses, e.g. loopback on the robot and a link address for the offboard host);
    ``tls``: certificate paths (mTLS on)."""
    transport: dict[str, Any] = {
        "auth": {"usrpwd": {"dictionary_file": dictionary_file}},
        "shared_memory": shared_memory_off(),
    }
    if tls is not None:
        transport["link"] = {
            "tls": {
                "root_ca_certificate": tls["ca"],
                "listen_certificate": tls["cert"],
                "listen_private_key": tls["key"],
                "enable_mtls": True,
            }
        }
    return {
        "mode": "router",
        "listen": {"endpoints": [listen] if isinstance(listen, str) else list(listen)},
        "connect": {"endpoints": []},
        "scouting": scouting_off(),
        "transport": transport,
        "access_control": access_control(namespace, replay_namespace, tls=tls is not None),
    }


def render_client(
    user: str,
    password: str,
    router: str,
    *,
    tls: dict[str, str] | None = None,
) -> dict[str, Any]:
    """Config of one service: client of the enforcing router only, never listens."""
    transport: dict[str, Any] = {
        "auth": {"usrpwd": {"user": user, "password": password}},
        "shared_memory": shared_memory_off(),
    }
    if tls is not None:
        transport["link"] = {
            "tls": {
                "root_ca_certificate": tls["ca"],
                "connect_certificate": tls["cert"],
                "connect_private_key": tls["key"],
                "enable_mtls": True,
            }
        }
    return {
        "mode": "client",
        "connect": {"endpoints": [router]},
        "listen": {"endpoints": []},
        "scouting": scouting_off(),
        "transport": transport,
    }

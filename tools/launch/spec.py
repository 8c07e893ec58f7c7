"""Launch files: which services to start, in which order, with which restart policy.

```toml
[launch]
name = "demo"
shutdown_timeout_s = 5.0

[[service]]
name = "router"
module = "services.router"
wait_alive = false          # the router declares no token; wait for its port instead
ready_port = 7447

[[service]]
name = "sim"
module = "services.sim"
args = ["--set", "mode=\\"lockstep\\""]
restart = "on-failure"      # never | on-failure | always
max_restarts = 3
```

Services start in file order; each waits until the previous one is alive
(liveliness token, or its TCP port) so the stack comes up deterministically,
and they stop in reverse order.
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

from shared.config import ConfigError, load_dataclass

RESTART_POLICIES = ("never", "on-failure", "always")


@dataclasses.dataclass(frozen=True)
class ServiceSpec:
    name: str
    module: str
    args: list[str] = dataclasses.field(default_factory=list)
    env: dict[str, str] = dataclasses.field(default_factory=dict)
    restart: str = "on-failure"
    max_restarts: int = 3
    restart_delay_s: float = 0.5
    wait_alive: bool = True
    ready_port: int = 0
    start_timeout_s: float = 20.0
    stop_signal: str = "SIGINT"
    cpus: list[int] = dataclasses.field(default_factory=list)  # CPU affinity (empty: any CPU)
    # CFS niceness (-20..19): a negative value weighs the process above normal-priority work (a
    # competing hog, the offboard planner) without the real-time class; needs CAP_SYS_NICE, else
    # the process runs at 0 and says so in its log.
    nice: int = 0

    def validate(self) -> None:
        if not -20 <= self.nice <= 19:
            raise ValueError(f"service '{self.name}': key 'nice': expected -20..19, got {self.nice}")
        if self.restart not in RESTART_POLICIES:
            raise ValueError(f"service '{self.name}': key 'restart': expected one of {RESTART_POLICIES}")
        if self.stop_signal not in ("SIGINT", "SIGTERM"):
            raise ValueError(f"service '{self.name}': key 'stop_signal': expected SIGINT or SIGTERM")


@dataclasses.dataclass(frozen=True)
class LaunchSettings:
    name: str = "stack"
    shutdown_timeout_s: float = 5.0
    namespace: str = ""


@dataclasses.dataclass(frozen=True)
class LaunchSpec:
    launch: LaunchSettings
    service: list[ServiceSpec]

    def validate(self) -> None:
        names = [s.name for s in self.service]
        dup = {n for n in names if names.count(n) > 1}
        if dup:
            raise ValueError(f"duplicate service names: {sorted(dup)}")
        if not names:
            raise ValueError("key 'service': at least one [[service]] is required")
        for s in self.service:
            s.validate()


def load_launch(path: str | Path) -> LaunchSpec:
    """Read and validate a launch file (ConfigError naming file/key/type on mistakes)."""
    spec = load_dataclass(path, LaunchSpec)
    return spec


def _toml_value(v: object) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (int, float)):
        return repr(v)
    if isinstance(v, str):
        return json.dumps(v)  # a JSON string is a valid TOML basic string
    if isinstance(v, list):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{ " + ", ".join(f"{json.dumps(k)} = {_toml_value(x)}" for k, x in v.items()) + " }"
    raise TypeError(f"cannot write {type(v).__name__} into a launch file")


def dump_launch(spec: LaunchSpec) -> str:
    """The launch file that :func:`load_launch` reads back as ``spec`` (e.g. one host's share of
    an episode's stack, run there with ``python -m tools.launch``)."""
    lines = ["[launch]"]
    lines += [f"{f.name} = {_toml_value(getattr(spec.launch, f.name))}" for f in dataclasses.fields(spec.launch)]
    for svc in spec.service:
        lines += ["", "[[service]]"]
        lines += [f"{f.name} = {_toml_value(getattr(svc, f.name))}" for f in dataclasses.fields(svc)]
    return "\n".join(lines) + "\n"


def subset(spec: LaunchSpec, names: list[str] | tuple[str, ...]) -> LaunchSpec:
    """The services named (in the spec's order): one host's part of a stack."""
    missing = sorted(set(names) - {s.name for s in spec.service})
    if missing:
        raise ValueError(f"not in the launch spec: {missing}")
    return dataclasses.replace(spec, service=[s for s in spec.service if s.name in names])


__all__ = ["ConfigError", "LaunchSettings", "LaunchSpec", "ServiceSpec", "dump_launch", "load_launch", "subset"]

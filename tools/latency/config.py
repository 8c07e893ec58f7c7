"""Latency tool configuration: which end-to-end chains to measure (``tools/latency/config.toml``).

A chain is a list of topics (keys below the namespace) and, between each
pair, the header field of the downstream message that names the upstream
one: ``cause`` (cause_stamp_ns == upstream stamp_ns), ``plan``
(plan_stamp_ns == upstream stamp_ns), ``any`` (either; stamps are unique
monotonic ns, so ``any`` cannot match the wrong message), or ``sim`` (the same
header sim_time_s: a decision taken at the simulation time of the message it
was taken on, e.g. the planner's path at its pose's time).
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

CONFIG_PATH = Path(__file__).with_name("config.toml")
LINKS = ("cause", "plan", "any", "sim")
END_TIMES = ("receive", "stamp")


@dataclasses.dataclass(frozen=True)
class ChainConfig:
    topics: list[str]
    links: list[str] = dataclasses.field(default_factory=list)  # len(topics) - 1; empty: all "any"
    name: str = ""

    def validate(self) -> None:
        if len(self.topics) < 2:
            raise ValueError(f"chain {self.label}: needs at least two topics")
        if self.links and len(self.links) != len(self.topics) - 1:
            raise ValueError(f"chain {self.label}: {len(self.links)} links for {len(self.topics)} topics")
        for link in self.links:
            if link not in LINKS:
                raise ValueError(f"chain {self.label}: link {link!r} not one of {', '.join(LINKS)}")
        for t in self.topics:
            if not t or t.startswith("/") or "*" in t:
                raise ValueError(f"chain {self.label}: topic {t!r} must be a plain key below the namespace")

    @property
    def label(self) -> str:
        return self.name or " -> ".join(self.topics)

    @property
    def link_kinds(self) -> list[str]:
        return list(self.links) if self.links else ["any"] * (len(self.topics) - 1)


@dataclasses.dataclass(frozen=True)
class LatencyConfig:
    chains: list[ChainConfig]
    end_time: str = "receive"  # end of a chain: when the last message was received (log time) or its stamp

    def validate(self) -> None:
        if self.end_time not in END_TIMES:
            raise ValueError(f"end_time must be one of {', '.join(END_TIMES)}, got {self.end_time!r}")


def parse_chain(spec: str) -> ChainConfig:
    """``state/robot -> cmd/joint`` or ``crowd/state,cause:plan/path,plan:plan/step,plan:cmd/joint``."""
    parts = [p.strip() for p in spec.replace("->", ",").split(",") if p.strip()]
    topics: list[str] = []
    links: list[str] = []
    for i, part in enumerate(parts):
        kind, sep, topic = part.partition(":")
        if sep and kind not in LINKS:
            raise ValueError(f"--chain {spec!r}: link kind {kind!r} not one of {', '.join(LINKS)}")
        if sep:
            if i == 0:
                raise ValueError(f"--chain {spec!r}: the first topic takes no link kind")
            links.append(kind)
        else:
            topic = part
            if i > 0:
                links.append("any")
        topics.append(topic)
    chain = ChainConfig(topics=topics, links=links)
    chain.validate()
    return chain

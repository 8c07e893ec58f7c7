"""Latency analysis from messages alone (a log or a live capture): loop figures and causal chains.

Input is a stream of ``Observation`` (key, encoding, payload, receive time).
Only headers are decoded for chain topics (``header_of``); diagnostics are
fully decoded. Anything malformed, of the wrong schema or non-finite is
dropped and counted by reason: reported, never used.

Chains follow header stamps. For a link A -> B, B "uses" A when B's
cause_stamp_ns (or plan_stamp_ns) equals A's stamp_ns, or (link ``sim``) when
B's sim_time_s equals A's. Only the *first* B
that uses a given A counts: a 1 kHz torque stream carries the same plan
stamp for a whole step, and the latency of interest is until the plan first
reached the actuators. End-to-end latency = end time of the last message
(receive/log time, or its stamp) minus the stamp of the first.
"""

from __future__ import annotations

import dataclasses
import math
from collections import Counter, defaultdict
from collections.abc import Iterable
from typing import Any, NamedTuple

import numpy as np
from google.protobuf.message import DecodeError

from shared import msgs, topics
from shared.mcap_io import header_of
from shared.transport import finite_checker, schema_of
from tools.latency.config import ChainConfig, LatencyConfig

PERCENTILES = (50.0, 90.0, 99.0, 99.9)
DIAG_SCHEMA = "digitnav.Diagnostics"


class Observation(NamedTuple):
    key: str
    encoding: str
    data: bytes
    time_ns: int  # receive time (live) or MCAP log_time, CLOCK_MONOTONIC


def known_schema(relative_key: str) -> str | None:
    topic = topics.registered(relative_key)
    return topic.schema if topic is not None else None


def stats_us(values_ns: np.ndarray | list[int]) -> dict[str, Any]:
    """n, mean, p50/p90/p99/p99.9, max in microseconds (None where there is no sample)."""
    a = np.asarray(values_ns, dtype=np.float64) / 1e3
    out: dict[str, Any] = {"n": int(a.size)}
    keys = ["p50", "p90", "p99", "p99.9"]
    if a.size == 0:
        out.update({"mean": None, **dict.fromkeys(keys), "max": None, "min": None})
        return out
    pct = np.percentile(a, PERCENTILES)
    out.update({"mean": float(a.mean()), **{k: float(v) for k, v in zip(keys, pct)}})
    out["max"] = float(a.max())
    out["min"] = float(a.min())
    return out


@dataclasses.dataclass
class TopicSeries:
    """Header fields of one topic's messages, in arrival order."""

    stamp: list[int] = dataclasses.field(default_factory=list)
    cause: list[int] = dataclasses.field(default_factory=list)
    plan: list[int] = dataclasses.field(default_factory=list)
    time: list[int] = dataclasses.field(default_factory=list)
    local: list[int] = dataclasses.field(default_factory=list)  # stamp in the reference clock
    sim: list[int] = dataclasses.field(default_factory=list)  # sim_time_s in whole microseconds


@dataclasses.dataclass
class ChainResult:
    name: str
    topics: list[str]
    links: list[str]
    starts: int
    end_to_end_ns: np.ndarray
    hops_ns: list[np.ndarray]

    def as_dict(self) -> dict[str, Any]:
        return {
            "name": self.name,
            "topics": self.topics,
            "links": self.links,
            "start_messages": self.starts,
            "complete": int(self.end_to_end_ns.size),
            "end_to_end_us": stats_us(self.end_to_end_ns),
            "hops_us": [
                {"from": a, "to": b, **stats_us(h)} for a, b, h in zip(self.topics[:-1], self.topics[1:], self.hops_ns)
            ],
        }


class Analyzer:
    """Feed observations, then ``report()``."""

    def __init__(self, namespace: str, cfg: LatencyConfig, clock_offsets: dict[str, int] | None = None) -> None:
        """``clock_offsets``: publisher (header source) -> its CLOCK_MONOTONIC minus the reference
        clock's (the receive / log times'), for services on another host (shared/clock_sync.py).
        Chains still match on the raw stamps; durations use the stamps mapped into the reference
        clock. A source not listed shares the reference clock."""
        self.clock_offsets = dict(clock_offsets or {})
        self.namespace = namespace.strip("/")
        self.prefix = self.namespace + "/"
        self.cfg = cfg
        self.chain_topics = {t for c in cfg.chains for t in c.topics}
        self.series: dict[str, TopicSeries] = defaultdict(TopicSeries)
        self.delays: dict[str, list[int]] = defaultdict(list)  # receive - stamp, every header'd topic
        self.diag: dict[str, list[tuple[int, msgs.Diagnostics]]] = defaultdict(list)
        self.dropped: Counter[str] = Counter()
        self.messages = 0
        self.other_namespace = 0
        self.first_ns = 0
        self.last_ns = 0
        self._diag_finite = finite_checker(msgs.Diagnostics)
        self._expected = {t: known_schema(t) for t in self.chain_topics}

    def _drop(self, rel: str, reason: str) -> None:
        self.dropped[f"{rel}:{reason}"] += 1

    def add(self, obs: Observation) -> None:
        if not obs.key.startswith(self.prefix):
            self.other_namespace += 1
            return
        self.messages += 1
        if not self.first_ns or obs.time_ns < self.first_ns:
            self.first_ns = obs.time_ns
        self.last_ns = max(self.last_ns, obs.time_ns)
        rel = obs.key[len(self.prefix) :]
        schema = schema_of(obs.encoding)
        if rel.startswith("diag/"):
            self._add_diag(rel, schema, obs)
            return
        if schema is None or schema not in msgs.MESSAGE_TYPES or not msgs.has_header(msgs.MESSAGE_TYPES[schema]):
            return  # not ours or no header: nothing to time
        expected = self._expected.get(rel)
        if expected is not None and schema != expected:
            self._drop(rel, "wrong_schema")
            return
        h = header_of(obs.data)
        if h is None or h.stamp_ns == 0:
            if rel in self.chain_topics:
                self._drop(rel, "bad_header")
            return
        local = h.stamp_ns - self.clock_offsets.get(h.source, 0)
        self.delays[rel].append(obs.time_ns - local)
        if rel in self.chain_topics:
            s = self.series[rel]
            s.stamp.append(h.stamp_ns)
            s.cause.append(h.cause_stamp_ns)
            s.plan.append(h.plan_stamp_ns)
            s.time.append(obs.time_ns)
            s.local.append(local)
            s.sim.append(round(h.sim_time_s * 1e6) if math.isfinite(h.sim_time_s) else -1)

    def _add_diag(self, rel: str, schema: str | None, obs: Observation) -> None:
        if schema != DIAG_SCHEMA:
            self._drop(rel, "wrong_schema")
            return
        try:
            d = msgs.Diagnostics.FromString(obs.data)
        except (DecodeError, ValueError, RuntimeError):
            self._drop(rel, "decode_error")
            return
        if not self._diag_finite(d):
            self._drop(rel, "non_finite")
            return
        self.diag[rel[len("diag/") :]].append((obs.time_ns, d))

    def feed(self, observations: Iterable[Observation]) -> Analyzer:
        for o in observations:
            self.add(o)
        return self

    # -- results ----------------------------------------------------------------
    def chain(self, c: ChainConfig) -> ChainResult:
        kinds = c.link_kinds
        first_use: list[dict[int, int]] = []
        for down, kind in zip(c.topics[1:], kinds):
            s = self.series.get(down, TopicSeries())
            order = np.argsort(np.asarray(s.time, dtype=np.int64), kind="stable")
            uses: dict[int, int] = {}
            for j in order.tolist():
                if kind == "sim":
                    refs: tuple[int, ...] = (s.sim[j],)
                elif kind == "cause":
                    refs = (s.cause[j],)
                else:
                    refs = (s.plan[j],) if kind == "plan" else (s.cause[j], s.plan[j])
                for r in refs:
                    if r > 0 and r not in uses:
                        uses[r] = j
            first_use.append(uses)
        start = self.series.get(c.topics[0], TopicSeries())
        e2e: list[int] = []
        hops: list[list[int]] = [[] for _ in kinds]
        end_by_time = self.cfg.end_time == "receive"
        for stamp0, local0, sim0 in zip(start.stamp, start.local, start.sim):
            stamp, local, sim = stamp0, local0, sim0
            hop_vals: list[int] = []
            j = -1
            for k, uses in enumerate(first_use):
                j = uses.get(sim if kinds[k] == "sim" else stamp, -1)
                if j < 0:
                    break
                down = self.series[c.topics[k + 1]]
                hop_vals.append(down.local[j] - local)
                stamp, local, sim = down.stamp[j], down.local[j], down.sim[j]
            else:
                last = self.series[c.topics[-1]]
                end = last.time[j] if end_by_time else last.local[j]
                e2e.append(end - local0)
                for k, v in enumerate(hop_vals):
                    hops[k].append(v)
        return ChainResult(
            c.label, list(c.topics), kinds, len(start.stamp), np.asarray(e2e, np.int64), [np.asarray(h) for h in hops]
        )

    def service_summary(self) -> dict[str, dict[str, Any]]:
        out: dict[str, dict[str, Any]] = {}
        for service, items in sorted(self.diag.items()):
            items.sort(key=lambda x: x[0])
            first, last = items[0][1], items[-1][1]
            lp = last.loop
            out[service] = {
                "state": last.state,
                "reports": len(items),
                "nominal_period_us": lp.nominal_period_us,
                "cycles": lp.cycles,
                "missed_deadlines": lp.missed_deadlines,
                "overruns": lp.overruns,
                "cycles_in_window": lp.cycles - first.loop.cycles,
                "missed_in_window": lp.missed_deadlines - first.loop.missed_deadlines,
                "runtime_us": {"p50": lp.runtime_p50_us, "p99": lp.runtime_p99_us, "max": lp.runtime_max_us},
                "period_us": {"p50": lp.period_p50_us, "p99": lp.period_p99_us, "max": lp.period_max_us},
                "runtime_max_us_all": max(d.loop.runtime_max_us for _, d in items),
                "period_max_us_all": max(d.loop.period_max_us for _, d in items),
                "slow": lp.slow or any(d.loop.slow for _, d in items),
                "realtime_scheduling": last.realtime_scheduling,
                "counters": {c.name: c.value for c in last.counters},
            }
        return out

    def report(self) -> dict[str, Any]:
        chains = [self.chain(c) for c in self.cfg.chains]
        return {
            "namespace": self.namespace,
            "messages": self.messages,
            "other_namespace": self.other_namespace,
            "span_s": (self.last_ns - self.first_ns) / 1e9 if self.messages else 0.0,
            "end_time": self.cfg.end_time,
            "dropped": dict(sorted(self.dropped.items())),
            "services": self.service_summary(),
            "chains": [c.as_dict() for c in chains],
            "topic_delay_us": {k: stats_us(v) for k, v in sorted(self.delays.items())},
            "_chains": chains,  # arrays for the histogram; removed before JSON
        }

"""Every subscribed message type survives generated bad input (CI size; the full run is
``python -m tests.fuzz.run --per-type 10000``)."""

from __future__ import annotations

import math
from collections import Counter

import pytest
from google.protobuf.message import Message
from hypothesis import HealthCheck, Phase, given, settings
from hypothesis import strategies as st

from shared import msgs, topics
from shared.msgs.bounds import minimal_message
from shared.topics import Topic
from shared.transport import Bus, encoding_for
from tests.conftest import wait_for, wait_matched
from tests.fuzz.harness import FakeSample, Feeder, isolated_session
from tests.fuzz.run import fuzz_type
from tests.fuzz.strategies import TOPICS, Case, Input, fuzz_case

CI_PER_TYPE = 300
ZENOH_CASES_PER_TYPE = 30


@pytest.mark.parametrize("topic", TOPICS, ids=lambda t: t.msg_type.DESCRIPTOR.name)
def test_generated_inputs_never_crash_and_are_each_counted_once(topic: Topic) -> None:
    score = fuzz_type(topic, CI_PER_TYPE, random_seed=20240611)
    assert score.inputs >= CI_PER_TYPE
    assert score.crashes == 0
    assert score.violations == [], score.violations[:5]
    assert score.delivered > 0 and sum(score.dropped.values()) > 0
    assert score.inputs == score.delivered + sum(score.dropped.values())


def test_header_sim_time_and_overflowing_sums_are_judged_exactly() -> None:
    """Regressions found by the fuzzer: NaN in header.sim_time_s was delivered, and
    finite values whose sum overflows (1e308 + 1e308) were dropped as non-finite."""
    session = isolated_session()
    feeder = Feeder(topics.JOINT_COMMAND, session)
    try:
        bad = msgs.JointCommand(torque_nm=[1.0] * 20)
        bad.header.seq, bad.header.source, bad.header.sim_time_s = 1, "a", math.nan
        big = msgs.JointCommand(torque_nm=[1e308] * 20)
        big.header.seq, big.header.source = 1, "b"
        for m in (bad, big):
            feeder.sub._on_sample(sample_of(m))
        assert [c.torque_nm[0] for c in feeder.delivered] == [1e308]
        assert feeder.counters.get(f"{feeder.sub.key}:non_finite") == 1
    finally:
        feeder.close()
        session.close()


def sample_of(m: Message) -> FakeSample:
    return FakeSample.of(Input(type(m).DESCRIPTOR.full_name, m.SerializeToString(), frozenset()))


def generate_cases(topic: Topic, n: int) -> list[Case]:
    out: list[Case] = []
    counter = iter(range(10**9))

    @settings(max_examples=n, database=None, deadline=None, phases=[Phase.generate],
              suppress_health_check=list(HealthCheck))  # fmt: skip
    @given(st.data())
    def collect(data: st.DataObject) -> None:
        out.append(data.draw(fuzz_case(topic, f"zenoh-{next(counter)}", huge_len=3000)))

    collect()
    return out


def test_fuzz_through_a_real_zenoh_session(router_endpoint: str, namespace: str) -> None:
    """A few hundred generated inputs over the router to a Bus: same verdicts as the direct
    handler (reference), nothing raised on Zenoh's thread, and the subscriber still healthy."""
    cases = {t.schema: generate_cases(t, ZENOH_CASES_PER_TYPE) for t in TOPICS}
    session = isolated_session()
    reference = {t.schema: Feeder(t, session) for t in TOPICS}
    got: dict[str, list[msgs.Message]] = {t.schema: [] for t in TOPICS}
    sent = 0
    with Bus("fuzz-sub", namespace=namespace) as sub_bus, Bus("fuzzer", namespace=namespace) as pub_bus:
        subs = {t.schema: sub_bus.subscribe(t, got[t.schema].append) for t in TOPICS}
        pubs = {t.schema: pub_bus.session.declare_publisher(pub_bus.key(t.key)) for t in TOPICS}
        wait_matched(*pubs.values())
        for t in TOPICS:
            for case in cases[t.schema]:
                reference[t.schema].feed(case)
                for inp in case.inputs:
                    pubs[t.schema].put(inp.payload, encoding=encoding_for(inp.schema))
                    sent += 1
            sentinel = minimal_message(t.msg_type)
            sentinel.header.seq, sentinel.header.source = 1, "sentinel"
            pubs[t.schema].put(sentinel.SerializeToString(), encoding=encoding_for(t.schema))
        wait_for(lambda: sum(s.received for s in subs.values()) >= sent + len(TOPICS), 10, poll_s=0.02)
        received = {k: s.received for k, s in subs.items()}
        drops: Counter[str] = Counter()
        for k, v in sub_bus.counters.items():
            if not k.endswith((":gap", ":stream_restart", ":stream_resume")):  # notes, not drops
                drops[k.split(":", 1)[1]] += v
    want_drops: Counter[str] = Counter()
    for schema, ref in reference.items():
        want_drops.update(ref.score.dropped)
        assert not ref.score.violations, ref.score.violations[:3]
        assert received[schema] == sum(len(c.inputs) for c in cases[schema]) + 1, schema
        assert len(got[schema]) == ref.score.delivered + 1, f"{schema}: delivered over Zenoh != reference"
        assert got[schema][-1].header.source == "sentinel", f"{schema}: subscriber unhealthy after the fuzz"
        ref.close()
    session.close()
    print(f"\nzenoh fuzz: {sent} inputs, delivered {sum(len(g) for g in got.values())}, drops {dict(drops)}")
    assert drops == want_drops
    assert sent >= 300

"""Full-size input fuzzing of every subscribed message type (the figure for the report).

    python -m tests.fuzz.run --per-type 10000 [--types RobotState Path] [--seed 1]

Prints a table (type, inputs, delivered, dropped by reason, crashes,
violations) and exits 1 if anything crashed or broke an invariant. Inputs go
straight to the Subscriber's sample handler (see tests/fuzz/harness.py); the
CI test (tests/fuzz/test_messages.py) runs fewer and also pushes some through
a real Zenoh session.
"""

from __future__ import annotations

import argparse
import sys
import time

from hypothesis import HealthCheck, Phase, given, seed, settings
from hypothesis import strategies as st

from shared.topics import Topic
from tests.fuzz.harness import Feeder, Score, isolated_session
from tests.fuzz.strategies import DROPS, TOPICS, fuzz_case


def fuzz_type(topic: Topic, per_type: int, *, random_seed: int | None = None, huge_len: int = 5000) -> Score:
    """Feed at least ``per_type`` generated inputs for ``topic`` and return the score."""
    session = isolated_session()
    feeder = Feeder(topic, session)
    try:
        while feeder.score.inputs < per_type:
            remaining = per_type - feeder.score.inputs

            @settings(
                max_examples=remaining,
                database=None,
                deadline=None,
                phases=[Phase.generate],
                suppress_health_check=list(HealthCheck),
            )
            @given(st.data())
            def body(data: st.DataObject) -> None:
                feeder.feed(data.draw(fuzz_case(topic, feeder.fresh_source(), huge_len)))

            if random_seed is not None:
                body = seed(random_seed + feeder.score.inputs)(body)
            body()
    finally:
        feeder.close()
        session.close()
    return feeder.score


def table(scores: list[Score], seconds: list[float]) -> str:
    head = ["type", "inputs", "delivered", *DROPS, "crashes", "violations", "s"]
    rows = [
        [
            s.type_name,
            s.inputs,
            s.delivered,
            *(s.dropped.get(d, 0) for d in DROPS),
            s.crashes,
            len(s.violations),
            f"{t:.1f}",
        ]  # fmt: skip
        for s, t in zip(scores, seconds)
    ]
    total = [sum(r[i] for r in rows) for i in range(1, len(head) - 1)]
    rows.append(["TOTAL", *total, f"{sum(seconds):.1f}"])
    widths = [max(len(str(x)) for x in col) for col in zip(head, *rows)]
    line = lambda r: "  ".join(str(x).rjust(w) if i else str(x).ljust(w) for i, (x, w) in enumerate(zip(r, widths)))  # noqa: E731
    return "\n".join([line(head), line(["-" * w for w in widths]), *(line(r) for r in rows)])


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--per-type", type=int, default=10_000)
    ap.add_argument("--types", nargs="*", default=[], help="message type names (default: all)")
    ap.add_argument("--seed", type=int, default=None)
    ap.add_argument("--huge-len", type=int, default=5000, help="max elements of a 'huge' repeated field")
    args = ap.parse_args(argv)
    chosen = [t for t in TOPICS if not args.types or t.msg_type.DESCRIPTOR.name in args.types]
    scores, seconds = [], []
    for topic in chosen:
        t0 = time.monotonic()
        scores.append(fuzz_type(topic, args.per_type, random_seed=args.seed, huge_len=args.huge_len))
        seconds.append(time.monotonic() - t0)
        print(f"  {scores[-1].type_name}: {scores[-1].inputs} inputs, {seconds[-1]:.1f} s", file=sys.stderr, flush=True)
    print(table(scores, seconds))
    kinds = sum((s.kinds for s in scores), start=type(scores[0].kinds)())
    print("cases by kind: " + ", ".join(f"{k} {v}" for k, v in sorted(kinds.items())))
    bad = [(s.type_name, v) for s in scores for v in s.violations]
    for name, v in bad[:20]:
        print(f"VIOLATION {name}: {v}")
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())

"""Soak: the full stack in real time for a long time, goals changing, recorder on.

    python -m tools.soak [--minutes 30] [--goal-every 40] [--out logs/soak-...]

At the end, for every topic: messages published (the services' own ``sent:<key>``
counters from their last diagnostics) vs messages in the MCAP files, memory growth per
process after warm-up, and loop statistics over time (PNG). Nothing recorded may be lost:
the table's "lost" column is expected to be 0 everywhere.

Memory growth is measured on each process's private memory (``RssAnon`` in /proc, sampled
here at 1 Hz), where a leak lives. RSS also counts mapped shared memory, e.g. a Zenoh
shared-memory pool (off in the shipped configs, docs/ARCHITECTURE.md "How processes talk";
with it on, each local subscriber's RSS steps by ~16-20 MB once, when the first payload over
3 KB goes out). That shared part is reported on its own (``RssShmem``).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import signal
import sys
import threading
import time
from collections import Counter, defaultdict
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import zenoh  # noqa: E402

from services.goal.ids import new_goal_id  # noqa: E402
from services.recorder.config import RecorderConfig  # noqa: E402
from services.sim.scenario import load_scenario  # noqa: E402
from shared import msgs, topics  # noqa: E402
from shared.mcap_io import McapFile  # noqa: E402
from shared.transport import ENV_ROUTER, Bus  # noqa: E402
from tools.demo.episode import EpisodeSpec, build_launch, free_port  # noqa: E402
from tools.launch.launcher import Launcher  # noqa: E402

GOALS = [(8.0, 0.0), (0.0, 0.0), (4.0, 3.0), (4.0, -3.0)]


@dataclasses.dataclass
class SoakResult:
    seconds: float
    topics: list[dict]
    lost_total: int
    rss: dict[str, dict]  # per process: RSS and loop p99s after warm-up vs at the end
    goals_sent: int
    falls: int
    mcap_files: list[str]
    stalls: dict[str, int] = dataclasses.field(default_factory=dict)  # heartbeat-watchdog reports
    # lost on BLOCK-class topics (must be 0) / on DROP-class ones (control: a late message is dropped
    # by design, each one a sequence gap at its receivers)
    lost_block: int = 0
    lost_drop: int = 0
    deferred_dropped: int = 0  # refused by a real-time publisher's full sender queue (counted at the source)


def run_soak(minutes: float, goal_every_s: float, out: Path, scenario: str, quiet: bool = False) -> SoakResult:
    out.mkdir(parents=True, exist_ok=True)
    scen = load_scenario(scenario)
    spec = EpisodeSpec(scenario=scenario, mode="realtime", time_limit_s=minutes * 60 + 60)
    port = free_port()
    env = dict(os.environ)
    env[ENV_ROUTER] = f"tcp/127.0.0.1:{port}"
    namespace = f"soak{os.getpid()}"
    launch = build_launch(spec, port, out, tuple(scen.robot.goal_m), scen.robot.goal_tolerance_m)
    launcher = Launcher(launch, out, namespace=namespace, env=env, quiet=quiet)
    launcher.start()
    bus = Bus("soak", namespace=namespace, router=env[ENV_ROUTER])
    last_diag: dict[str, msgs.Diagnostics] = {}
    timeline: dict[str, list[tuple[float, float, float, float]]] = defaultdict(list)  # t, rss, rt p99, period p99
    memory: dict[str, list[tuple[float, float, float]]] = defaultdict(list)  # t, private MB, shared MB
    falls = []
    t0 = time.monotonic()
    lock = threading.Lock()

    def on_diag(d: msgs.Diagnostics) -> None:
        with lock:
            last_diag[d.service] = d
            timeline[d.service].append((time.monotonic() - t0, d.rss_mb, d.loop.runtime_p99_us, d.loop.period_p99_us))

    bus.subscribe(topics.diagnostics("*"), on_diag, key=bus.key("diag/*"))
    bus.subscribe(topics.events("sim"), lambda e: falls.append(e) if e.type == msgs.EventType.EVENT_FALL else None)
    goal_pub = bus.publisher(topics.GOAL)
    end = t0 + minutes * 60
    next_goal = t0 + goal_every_s
    goals_sent = 0
    try:
        while time.monotonic() < end and not _interrupted.is_set():
            launcher.poll()
            now = time.monotonic()
            for mp in launcher.procs:
                mem = private_and_shared_mb(mp.pid) if mp.running() and mp.pid is not None else None
                if mem is not None:
                    memory[mp.spec.name].append((now - t0, *mem))
            if now >= next_goal:
                gx, gy = GOALS[goals_sent % len(GOALS)]
                goal_pub.publish(msgs.Goal(x_m=gx, y_m=gy, tolerance_m=0.3, goal_id=new_goal_id()))
                goals_sent += 1
                next_goal = now + goal_every_s
            if not quiet and int(now - t0) % 30 == 0:
                with lock:
                    rss = ", ".join(f"{k} {v.rss_mb:.0f}" for k, v in sorted(last_diag.items()))
                print(f"[soak] {(now - t0) / 60:5.1f} / {minutes:.1f} min  RSS MB: {rss}", flush=True)
            _interrupted.wait(1.0)
    finally:
        stalls = dict(launcher.health.stalls) if launcher.health is not None else {}
        launcher.stop()  # services publish a final diagnostics with their sent counters as they stop
        time.sleep(0.5)
        bus.close()
    extra = {topics.GOAL.key: goal_pub.sent, topics.events("launcher").key: launcher.events_sent}
    return account_recording(
        out, last_diag, timeline, time.monotonic() - t0, goals_sent, len(falls), extra, stalls, memory
    )


def private_and_shared_mb(pid: int) -> tuple[float, float] | None:
    """A process's private (``RssAnon``) and shared-memory (``RssShmem``) resident sizes, MB;
    None once it has gone."""
    try:
        text = Path(f"/proc/{pid}/status").read_text()
    except OSError:
        return None
    kb = {}
    for line in text.splitlines():
        key, _, value = line.partition(":")
        if key in ("RssAnon", "RssShmem"):
            kb[key] = int(value.split()[0])
    return kb.get("RssAnon", 0) / 1024, kb.get("RssShmem", 0) / 1024


_interrupted = threading.Event()


def _interrupt(*_: object) -> None:
    # SIGINT/SIGTERM end the soak early but still stop the stack in order and print the table
    # (a background job has SIGINT ignored, so SIGTERM matters too)
    _interrupted.set()


def recorded_counts(out: Path) -> tuple[Counter, list[str]]:
    counts: Counter = Counter()
    files = sorted(str(p) for p in out.glob("*.mcap"))
    for f in files:
        for m in McapFile(f).messages():
            counts[m.topic] += 1
    return counts, files


def account_recording(
    out, last_diag, timeline, seconds, goals_sent, falls, extra_sent, stalls, memory=None
) -> SoakResult:
    """Every topic's messages published (the services' last diagnostics: ``sent:`` counters, plus
    ``extra_sent`` from publishers without diagnostics) against those in the MCAP files in ``out``,
    split into BLOCK-class losses (must be 0) and DROP-class ones. Also the two-host test's check.

    Memory growth per process: private memory from ``memory`` (t, private MB, shared MB) where it
    was sampled, else the RSS in the services' diagnostics (``timeline``)."""
    recorded, files = recorded_counts(out)
    ns = next((t.split("/")[0] for t in recorded), "")
    sent: Counter = Counter()
    publishers: dict[str, set] = defaultdict(set)
    deferred_dropped = 0
    for svc, d in sorted(last_diag.items()):
        for c in d.counters:
            if c.name.startswith("deferred_dropped:"):
                deferred_dropped += c.value
            if c.name.startswith("sent:"):
                rel = c.name[5:]
                # a service's last diagnostics counts the ones sent before it, not itself
                sent[rel] += c.value + (1 if rel == f"diag/{svc}" else 0)
                publishers[rel].add(svc)
    for rel, n in extra_sent.items():
        sent[rel] += n
        publishers[rel].add("soak")
    rows = []
    lost_total = lost_block = lost_drop = 0
    not_recorded = RecorderConfig().exclude  # the stack's recorder runs with its defaults
    for rel in sorted(sent):
        if rel.startswith(not_recorded) or rel.startswith(topics.BATCH_PREFIX):
            continue  # batch/<key> puts carry <key>'s messages: those are counted on <key>
        got = recorded.get(f"{ns}/{rel}", 0)
        lost = max(0, sent[rel] - got)
        lost_total += lost
        topic = topics.topic_of(rel)
        droppable = topic is not None and topic.qos.congestion_control == zenoh.CongestionControl.DROP
        if droppable:
            lost_drop += lost
        else:
            lost_block += lost
        rows.append(
            {
                "service": "+".join(sorted(publishers[rel])),
                "topic": rel,
                "delivery": "drop" if droppable else "block",
                "published": sent[rel],
                "recorded": got,
                "lost": lost,
            }
        )
    memory = memory or {}
    rss = {}
    for svc, tl in timeline.items():
        a = np.asarray(tl)
        if len(a) < 10:
            continue
        mem = np.asarray(memory.get(svc, ()))
        private = len(mem) >= 10
        m = mem if private else a  # column 1: private MB (sampled here) or the diagnostics' RSS
        base, end_mb = _after_warmup(m[:, 1]), _at_end(m[:, 1])
        rss[svc] = {
            "memory": "private" if private else "rss",
            "after_warmup_mb": base,
            "end_mb": end_mb,
            "growth_pct": 100.0 * (end_mb / base - 1.0),
            "shared_end_mb": _at_end(mem[:, 2]) if private else None,
        }
        # loop statistics after warm-up vs at the end (median of the 1 Hz window p99s): flat = no degradation
        for col, name in ((2, "runtime_p99_us"), (3, "period_p99_us")):
            rss[svc][f"{name}_after_warmup"] = _after_warmup(a[:, col])
            rss[svc][f"{name}_end"] = _at_end(a[:, col])
    _plot(out / "soak.png", timeline, memory)
    res = SoakResult(
        seconds, rows, lost_total, rss, goals_sent, falls, files, stalls, lost_block, lost_drop, deferred_dropped
    )
    (out / "soak.json").write_text(json.dumps(dataclasses.asdict(res), indent=2, default=float))
    return res


def _after_warmup(x: np.ndarray) -> float:
    """Median over the second tenth of the run (the first is start-up)."""
    w = x[len(x) // 10 : len(x) // 5]
    return float(np.median(w)) if len(w) else float(x[0])


def _at_end(x: np.ndarray) -> float:
    """Median over the last tenth of the run."""
    return float(np.median(x[-max(1, len(x) // 10) :]))


def _plot(path: Path, timeline, memory) -> None:
    fig, axes = plt.subplots(1, 3, figsize=(15, 4))
    for i, (svc, tl) in enumerate(sorted(timeline.items())):
        a = np.asarray(tl)
        if not len(a):
            continue
        color = f"C{i % 10}"
        mem = np.asarray(memory.get(svc, ()))
        if len(mem):  # private memory solid, shared (Zenoh's shared-memory pools) dashed
            axes[0].plot(mem[:, 0] / 60, mem[:, 1], color=color, label=svc)
            axes[0].plot(mem[:, 0] / 60, mem[:, 2], color=color, ls="--", lw=0.8)
        else:
            axes[0].plot(a[:, 0] / 60, a[:, 1], color=color, label=svc)
        axes[1].plot(a[:, 0] / 60, a[:, 2], color=color, label=svc)
        axes[2].plot(a[:, 0] / 60, a[:, 3], color=color, label=svc)
    first = "private memory (MB; dashed: shared)" if memory else "RSS (MB)"
    titles = (first, "loop runtime p99 (us)", "loop period p99 (us)")
    for ax, title in zip(axes, titles):
        ax.set_title(title)
        ax.set_xlabel("minutes")
        ax.set_yscale("linear" if ax is axes[0] else "log")
        ax.grid(alpha=0.3)
    if axes[0].get_legend_handles_labels()[0]:
        axes[0].legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def print_report(res: SoakResult) -> None:
    mins = res.seconds / 60
    print(f"soak: {mins:.1f} min, {res.goals_sent} goals sent, falls {res.falls}, files {len(res.mcap_files)}")
    print(f"{'publisher':12s} {'topic':22s} {'class':6s} {'published':>10s} {'recorded':>10s} {'lost':>6s}")
    for r in res.topics:
        print(
            f"{r['service']:12s} {r['topic']:22s} {r['delivery']:6s} {r['published']:10d} {r['recorded']:10d} "
            f"{r['lost']:6d}"
        )
    print(
        f"lost in total: {res.lost_total} (block-class {res.lost_block}, drop-class {res.lost_drop}); "
        f"refused at real-time publishers: {res.deferred_dropped}"
    )
    stalls = ", ".join(f"{k} {v}" for k, v in sorted(res.stalls.items())) or "none"
    print(f"stalls reported by the heartbeat watchdog: {stalls}")
    for svc, r in sorted(res.rss.items()):
        warm, end, growth = r["after_warmup_mb"], r["end_mb"], r["growth_pct"]
        what = "private" if r["memory"] == "private" else "RSS"
        shared = f", shared {r['shared_end_mb']:.1f} MB" if r["shared_end_mb"] is not None else ""
        print(
            f"{what} {svc:9s} {warm:7.1f} MB after warm-up -> {end:7.1f} MB ({growth:+.1f} %{shared}); "
            f"loop p99 runtime "
            f"{r['runtime_p99_us_after_warmup']:.0f} -> {r['runtime_p99_us_end']:.0f} us, period "
            f"{r['period_p99_us_after_warmup']:.0f} -> {r['period_p99_us_end']:.0f} us"
        )


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--minutes", type=float, default=30.0)
    ap.add_argument("--goal-every", type=float, default=40.0, help="seconds between new goals")
    ap.add_argument("--scenario", default="standing_group")
    ap.add_argument("--out", type=Path, default=None)
    args = ap.parse_args(argv)
    out = args.out or Path("logs") / f"soak-{time.strftime('%Y%m%d-%H%M%S')}"
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, _interrupt)
    res = run_soak(args.minutes, args.goal_every, out, args.scenario)
    print_report(res)
    print(f"plot: {out / 'soak.png'}")
    return 0 if res.lost_total == 0 else 1


if __name__ == "__main__":
    sys.exit(main())

"""Latency report output: a text table (Cheetah-style loop line per service), JSON, histogram PNG."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

from tools.latency.analysis import ChainResult


def _f(v: float | None, width: int = 8) -> str:
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "-".rjust(width)
    return f"{v:{width}.1f}"


def text_report(rep: dict[str, Any], source: str) -> str:
    lines = [
        f"latency report: {source}  namespace {rep['namespace']}  {rep['messages']} messages over {rep['span_s']:.2f} s"
    ]
    if rep["dropped"]:
        lines.append("  dropped (not used): " + ", ".join(f"{k} {v}" for k, v in rep["dropped"].items()))
    lines.append("")
    lines.append("services (last diagnostics on <ns>/diag/<service>; us):")
    if rep["services"]:
        lines.append(
            f"  {'service':<12} {'state':<9} {'T-des':>8} {'rt-p50':>8} {'rt-p99':>8} {'rt-max':>8} "
            f"{'T-p50':>8} {'T-p99':>8} {'T-max':>8} {'cycles':>9} {'missed':>7} {'slow':>5} rt"
        )
        for name, s in rep["services"].items():
            lines.append(
                f"  {name:<12} {s['state']:<9} {_f(s['nominal_period_us'])} {_f(s['runtime_us']['p50'])} "
                f"{_f(s['runtime_us']['p99'])} {_f(s['runtime_max_us_all'])} {_f(s['period_us']['p50'])} "
                f"{_f(s['period_us']['p99'])} {_f(s['period_max_us_all'])} {s['cycles']:>9} "
                f"{s['missed_deadlines']:>7} {'yes' if s['slow'] else 'no':>5} "
                f"{'FIFO' if s['realtime_scheduling'] else '-'}"
            )
    else:
        lines.append("  (no diagnostics)")
    lines.append("")
    lines.append(f"end-to-end chains (end = {rep['end_time']} time of the last message minus the first's stamp; us):")
    for c in rep["chains"]:
        e = c["end_to_end_us"]
        lines.append(
            f"  {c['name']:<26} n={e['n']:<7} p50 {_f(e['p50'])} p90 {_f(e['p90'])} p99 {_f(e['p99'])} "
            f"p99.9 {_f(e['p99.9'])} max {_f(e['max'])}   ({c['complete']} of {c['start_messages']} starts reached "
            f"{c['topics'][-1]})"
        )
        if len(c["hops_us"]) > 1:
            for h in c["hops_us"]:
                lines.append(f"    {h['from']} -> {h['to']}: p50 {_f(h['p50'])} p99 {_f(h['p99'])} max {_f(h['max'])}")
    lines.append("")
    lines.append("topic delay (receive - header stamp; us):")
    for k, s in rep["topic_delay_us"].items():
        lines.append(f"  {k:<26} n={s['n']:<7} p50 {_f(s['p50'])} p99 {_f(s['p99'])} max {_f(s['max'])}")
    return "\n".join(lines)


def histogram_png(chains: list[ChainResult], path: Path, title: str) -> Path | None:
    """One panel per chain with data: log-count histogram of end-to-end latency, p50/p99/p99.9 marked."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    with_data = [c for c in chains if c.end_to_end_ns.size]
    if not with_data:
        return None
    fig, axes = plt.subplots(len(with_data), 1, figsize=(8, 2.6 * len(with_data)), squeeze=False)
    for ax, c in zip(axes[:, 0], with_data):
        us = c.end_to_end_ns / 1e3
        ax.hist(us, bins=min(100, max(10, us.size // 20)), color="#4477aa")
        ax.set_yscale("log")
        for q, style in ((50, "-"), (99, "--"), (99.9, ":")):
            v = float(np.percentile(us, q))
            ax.axvline(v, color="#cc3311", linestyle=style, linewidth=1, label=f"p{q:g} {v:.0f} us")
        ax.set_title(f"{c.name}  (n={us.size}, max {us.max():.0f} us)", fontsize=9)
        ax.set_xlabel("end-to-end latency (us)")
        ax.legend(fontsize=7)
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path

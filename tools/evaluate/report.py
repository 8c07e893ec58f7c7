"""Tables and figures for the scenario evaluation, the ETH/UCY substitution and Remark 1.

Every rate and mean in a table is ``value [95 % CI]``: a percentile bootstrap over episodes
(offline/stats.py, 2000 resamples). Rows are grouped by planner (x MPC bound arm when more than
one arm ran) and scenario / split.

    python -m tools.evaluate.report --rescore DIR

re-tables an existing evaluation folder: contacts (tools/evaluate/contacts.py) and the
``success_no_fault`` verdict are recomputed from each episode's ``trace.npz``, the rows written to
``DIR/results_rescored.jsonl`` (``results.jsonl`` is left as recorded) and the tables rewritten.
"""

from __future__ import annotations

import argparse
import dataclasses
import hashlib
import json
import math
import sys
from collections import Counter, defaultdict
from collections.abc import Callable, Iterable
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from offline.stats import N_BOOT, Estimate, bootstrap_mean, bootstrap_rate, fmt_ci  # noqa: E402
from tools.evaluate.arms import ARMS, CONSERVATIVE, arm_config, describe  # noqa: E402
from tools.evaluate.contacts import ROBOT, rescore_row  # noqa: E402


@dataclasses.dataclass(frozen=True)
class Metric:
    key: str
    label: str
    get: Callable[[dict], float | bool | None]  # the episode's value (None: not known for it)
    rate: bool = False  # a share of episodes (shown in %)
    scale: float = 1.0
    digits: int = 2


def _field(key: str) -> Callable[[dict], float | None]:
    return lambda r: r.get(key)


def _count_positive(key: str, default: int | None = 0) -> Callable[[dict], bool | None]:
    """Episode had >= 1 of ``key`` (None where the row lacks the field and ``default`` is None)."""

    def get(r: dict) -> bool | None:
        v = r.get(key, default)
        return None if v is None else v > 0

    return get


def _known_bool(key: str) -> Callable[[dict], bool | None]:
    """The verdict where the row has it; a broken episode failed (as for ``success``); else unknown."""

    def get(r: dict) -> bool | None:
        if r.get(key) is not None:
            return bool(r[key])
        return False if r.get("error") else None

    return get


DEG = 180.0 / math.pi


def _rate(key: str, label: str, get: Callable[[dict], bool | None]) -> Metric:
    return Metric(key, label, get, rate=True, scale=100.0, digits=1)


def _mean(key: str, label: str, scale: float = 1.0, digits: int = 2) -> Metric:
    return Metric(key, label, _field(key), scale=scale, digits=digits)


METRICS = {
    m.key: m
    for m in (
        _rate("success", "success %", lambda r: bool(r.get("success"))),
        # rows from before the contact classifier have no verdict: left out, not counted as failures
        _rate("success_no_fault", "success, no fault %", _known_bool("success_no_fault")),
        _rate("collisions", "collision %", _count_positive("collisions")),
        _rate("contacts_robot_caused", "robot-caused contact %", _count_positive("contacts_robot_caused", None)),
        _rate("contacts_person_caused", "person-caused contact %", _count_positive("contacts_person_caused", None)),
        _rate("falls", "fall %", _count_positive("falls")),
        _mean("time_to_goal_s", "time to goal (s)", digits=1),
        _mean("path_length_ratio", "path ratio"),
        _mean("min_distance_m", "min dist (m)"),
        _mean("time_in_personal_space_s", "personal space (s)"),
        _mean("mean_abs_heading_change_rad", "mean abs dtheta (deg)", DEG, 1),
        _mean("max_abs_heading_change_rad", "max abs dtheta (deg)", DEG, 1),
        _mean("mean_cmd_velocity_mps", "mean cmd v (m/s)"),
        _mean("mean_com_speed_mps", "mean CoM v (m/s)"),
        _mean("max_com_speed_mps", "max CoM v (m/s)"),
        _mean("torque_saturation", "torque sat %", 100.0, 1),
    )
}
#: the main table: outcomes and safety; the second: how the robot moved
OUTCOME_COLUMNS = (
    "success",
    "success_no_fault",
    "collisions",
    "contacts_robot_caused",
    "contacts_person_caused",
    "falls",
    "time_to_goal_s",
    "min_distance_m",
    "mean_com_speed_mps",
)
MOTION_COLUMNS = (
    "path_length_ratio",
    "time_in_personal_space_s",
    "mean_abs_heading_change_rad",
    "max_abs_heading_change_rad",
    "mean_cmd_velocity_mps",
    "max_com_speed_mps",
    "torque_saturation",
)
REMARK1_COLUMNS = (
    "success",
    "success_no_fault",
    "falls",
    "collisions",
    "contacts_robot_caused",
    "mean_abs_heading_change_rad",
    "max_abs_heading_change_rad",
    "mean_cmd_velocity_mps",
    "mean_com_speed_mps",
    "time_to_goal_s",
)

CI_NOTE = (
    f"Cells: value [95 % CI], a percentile bootstrap over the group's episodes ({N_BOOT} resamples, "
    "offline/stats.py); rates in % of episodes; a rate seen in none (all) of n episodes adds the "
    "rule-of-three bound 3/n in parentheses. Means are over the episodes that have the value (time "
    "to goal: those that reached the goal)."
)
CONTACT_NOTE = (
    "Collision: centre distance < robot + pedestrian radius (the sim's count, as before). Robot- / "
    "person-caused contact: episodes with >= 1 contact of that cause (tools/evaluate/contacts.py: who "
    "closed the distance in the 1 s before the contact); success, no fault: goal reached, no fall, no "
    "robot-caused contact. '-': runs recorded before contacts were classified (`--rescore` them)."
)


def bounds_of(row: dict) -> str:
    """The row's MPC bound arm (runs from before the arms: the shipped config)."""
    return row.get("mpc_bounds") or CONSERVATIVE


def _clean(v: float | bool | None) -> float | None:
    """Finite numbers only: inf (no pedestrian seen) and NaN are no sample."""
    if v is None:
        return None
    v = float(v)
    return v if math.isfinite(v) else None


def estimate(rows: Iterable[dict], metric: Metric) -> Estimate:
    """The metric over episodes with its bootstrap interval (in the metric's own unit, unscaled)."""
    vals = [_clean(metric.get(r)) for r in rows]
    vals = [v for v in vals if v is not None]
    return bootstrap_rate(vals) if metric.rate else bootstrap_mean(vals)


def cell(rows: list[dict], key: str) -> str:
    m = METRICS[key]
    return fmt_ci(estimate(rows, m), scale=m.scale, digits=m.digits, rate=m.rate)


def aggregate(rows: list[dict]) -> dict[str, float | None]:
    """Point values of every metric (rates in %, heading changes in degrees), without intervals."""
    out: dict[str, float | None] = {"episodes": len(rows)}
    for key, m in METRICS.items():
        e = estimate(rows, m)
        out[key] = e.value * m.scale if e.n else None
    return out


def _group_rows(results: list[dict], by_scenario: bool) -> dict[tuple, list[dict]]:
    """(planner, bounds[, scenario]) -> rows; bounds only when several arms ran, plus ALL per planner."""
    multi = len({bounds_of(r) for r in results}) > 1
    groups: dict[tuple, list[dict]] = defaultdict(list)
    for r in results:
        head = (r.get("planner", "?"),) + ((bounds_of(r),) if multi else ())
        if by_scenario:
            groups[(*head, r.get("scenario", "?"))].append(r)
            groups[(*head, "ALL")].append(r)
        else:
            groups[head].append(r)
    return dict(sorted(groups.items(), key=lambda kv: (kv[0][:-1], kv[0][-1] == "ALL", kv[0][-1])))


def _table(groups: dict[tuple, list[dict]], key_labels: list[str], columns: Iterable[str]) -> list[str]:
    columns = list(columns)
    head = "| " + " | ".join([*key_labels, "n", *(METRICS[c].label for c in columns)]) + " |"
    lines = [head, "|" + "---|" * (len(key_labels) + 1 + len(columns))]
    for key, rows in groups.items():
        names = [f"**{k}**" if k == "ALL" else str(k) for k in key]
        cells = [cell(rows, c) for c in columns]
        lines.append("| " + " | ".join([*names, str(len(rows)), *cells]) + " |")
    return lines


def summary_table(results: list[dict], group_label: str = "scenario") -> str:
    """The outcome table and the motion table (rows: planner [x bounds] x scenario, and ALL)."""
    groups = _group_rows(results, by_scenario=True)
    multi = len({bounds_of(r) for r in results}) > 1
    keys = ["planner", *(["MPC bounds"] if multi else []), group_label]
    lines = [CI_NOTE, "", CONTACT_NOTE, "", "### Outcomes", ""]
    lines += _table(groups, keys, OUTCOME_COLUMNS)
    lines += ["", "### Motion", ""]
    lines += _table(groups, keys, MOTION_COLUMNS)
    reasons = Counter(r.get("end_reason") or "unknown" for r in results)
    if reasons:
        lines.append("")
        lines.append("Episodes ended by: " + ", ".join(f"{k} {v}" for k, v in sorted(reasons.items())))
    grazes = sum(bool(r.get("collisions")) and r.get("contacts") == [] for r in results)
    if grazes:
        lines.append("")
        lines.append(
            f"{grazes} episode(s) with a sim collision (1 kHz) but no contact in the recorded tracks: a graze "
            "at the threshold, classified neither way (so no fault for 'success, no fault')."
        )
    errors = [r for r in results if r.get("error")]
    if errors:
        lines.append("")
        lines.append(
            f"{len(errors)} episode(s) reported errors: " + "; ".join(sorted({r["error"] for r in errors}))[:500]
        )
    return "\n".join(lines) + "\n"


def closest_pair(pairs: dict[tuple, dict[str, dict]]) -> tuple | None:
    """The episode to plot: every planner ran it, preferably all succeeded, then the closest pass."""

    def rank(key: tuple) -> tuple:
        rows = pairs[key].values()
        all_ok = all(r.get("success") for r in rows)
        closest = min(math.inf if r.get("min_distance_m") is None else r["min_distance_m"] for r in rows)
        return (not all_ok, closest if math.isfinite(closest) else math.inf, str(key))

    full = [k for k, v in pairs.items() if len(v) == max(len(x) for x in pairs.values())]
    return min(full, key=rank) if full else None


def _arm_label(results: list[dict]) -> Callable[[dict], str]:
    """A row's legend label: its planner, with the bound arm when several arms ran."""
    multi = len({bounds_of(r) for r in results}) > 1
    return lambda r: f"{r.get('planner')}/{bounds_of(r)}" if multi else str(r.get("planner"))


def _trace_path(row: dict, base: Path | None = None) -> Path:
    """The episode's trace.npz; a folder that moved since the run is found by its name under ``base``."""
    log_dir = Path(row.get("log_dir") or "")
    trace = log_dir / "trace.npz"
    if not trace.is_file() and base is not None and row.get("log_dir"):
        trace = base / log_dir.name / "trace.npz"
    return trace


def _by_episode(results: list[dict]) -> dict[tuple, dict[str, dict]]:
    label = _arm_label(results)
    by_key: dict[tuple, dict[str, dict]] = defaultdict(dict)
    for r in results:
        if r.get("log_dir"):
            by_key[(r.get("scenario"), r.get("seed"))][label(r)] = r
    return by_key


def write_figures(out: Path, results: list[dict], name: str = "fig4cd.png", choose=None) -> list[Path]:
    """Fig. 4c/d style: for one scenario/seed, CoM path and commands over time, per planner (x arm).

    ``choose(pairs)`` picks the (scenario, seed) key to plot (default: the first in order).
    """
    by_key = _by_episode(results)
    keys = sorted(by_key, key=lambda k: (str(k[0]), k[1]))
    if choose is not None and by_key:
        pick = choose(by_key)
        keys = [pick] if pick is not None else []
    paths = []
    for scen, seed in keys[:1]:
        per_planner = by_key[(scen, seed)]
        fig, axes = plt.subplots(1, 3, figsize=(15, 4.5))
        for planner, r in sorted(per_planner.items()):
            trace = _trace_path(r, out)
            if not trace.is_file():
                continue
            t = np.load(trace)
            rob, cmd = t["robot"], t["step_cmds"]
            label = f"{planner} ({'ok' if r.get('success') else 'fail'})"
            if len(rob):
                axes[0].plot(rob[:, 1], rob[:, 2], label=label)
            if len(cmd):
                axes[1].plot(cmd[:, 0], cmd[:, 1], label=label)
                axes[2].plot(cmd[:, 0], np.degrees(cmd[:, 2]), label=label)
            if planner == sorted(per_planner)[0] and len(t["people"]):
                ppl = t["people"]
                for pid in np.unique(ppl[:, 0]):
                    p = ppl[ppl[:, 0] == pid]
                    axes[0].plot(p[:, 2], p[:, 3], color="gray", lw=0.8, alpha=0.6)
            if planner == sorted(per_planner)[0] and r.get("gt_path"):
                gt = np.asarray(r["gt_path"], dtype=float)
                axes[0].plot(gt[:, 0], gt[:, 1], "--", color="tab:green", lw=1.5, label="replaced person (GT)")
            axes[0].plot(*t["goal"], "r*", ms=12)
        title = f"CoM path, {scen} seed {seed} (gray: pedestrians)"
        any_row = next(iter(per_planner.values()))
        if any_row.get("ped_id") is not None:
            title = f"CoM path, {scen}/{any_row.get('scene')} Digit replaces ped {any_row['ped_id']} (gray: crowd)"
        axes[0].set_title(title, fontsize=9)
        axes[0].set_aspect("equal", adjustable="datalim")
        axes[1].set_title("commanded sagittal velocity (m/s)")
        axes[2].set_title("commanded heading change (deg/step)")
        for ax in axes:
            ax.grid(alpha=0.3)
            ax.legend(fontsize=8)
        axes[1].set_xlabel("sim time (s)")
        axes[2].set_xlabel("sim time (s)")
        fig.tight_layout()
        p = out / name
        fig.savefig(p, dpi=110)
        plt.close(fig)
        paths.append(p)
    return paths


def _episode_header(multi: bool) -> list[str]:
    cols = ["split", "scene", "ped", "planner", *(["MPC bounds"] if multi else []), "success", "no-fault success"]
    cols += ["goal", "collisions", "robot-caused", "person-caused", "falls", "time to goal (s)", "person's time (s)"]
    cols += ["limit (s)", "path ratio", "min dist (m)", "personal space (s)", "error"]
    return ["| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]


def _contacts_paragraph(results: list[dict]) -> list[str]:
    events = [c for r in results for c in (r.get("contacts") or [])]
    if not events:
        return []
    robot = [c for c in events if c["cause"] == ROBOT]
    r_speed = float(np.median([c["robot_speed_mps"] for c in events]))
    p_speed = float(np.median([c["person_speed_mps"] for c in events]))
    return [
        f"Contacts (centre distance entering < robot + pedestrian radius, from the episode tracks): "
        f"{len(events)}, {len(robot)} robot-caused and {len(events) - len(robot)} person-caused (who closed "
        f"more of the distance in the 1 s before; median speeds then: robot {r_speed:.2f} m/s, person "
        f"{p_speed:.2f} m/s). Replayed people do not react to the robot.",
        "",
    ]


def eth_ucy_report(results: list[dict]) -> str:
    """ETH/UCY substitution episodes: the aggregate tables (per planner [x bounds] and split), one row per episode."""
    multi = len({bounds_of(r) for r in results}) > 1
    lines = ["## Aggregate (per planner and split)", "", *_contacts_paragraph(results)]
    lines += [summary_table(results, group_label="split").rstrip("\n"), "", "## Episodes", "", *_episode_header(multi)]

    def num(v, digits=2):
        return "-" if v is None or (isinstance(v, float) and not math.isfinite(v)) else f"{v:.{digits}f}"

    def yes(v):
        return "-" if v is None else ("yes" if v else "no")

    order = sorted(
        results, key=lambda r: (str(r.get("scenario")), r.get("seed", 0), str(r.get("planner")), bounds_of(r))
    )
    for r in order:
        err = (r.get("error") or "").replace("|", "/")[:60]
        cells = [r.get("scenario", "?"), r.get("scene", "?"), r.get("ped_id", "?"), r.get("planner", "?")]
        cells += [bounds_of(r)] if multi else []
        cells += [yes(bool(r.get("success"))), yes(r.get("success_no_fault")), yes(bool(r.get("goal_reached")))]
        cells += [r.get("collisions", 0), r.get("contacts_robot_caused", "-"), r.get("contacts_person_caused", "-")]
        cells += [r.get("falls", 0), num(r.get("time_to_goal_s"), 1), num(r.get("gt_duration_s"), 1)]
        cells += [num(r.get("time_limit_s"), 1), num(r.get("path_length_ratio")), num(r.get("min_distance_m"))]
        cells += [num(r.get("time_in_personal_space_s"), 1), err]
        lines.append("| " + " | ".join(str(c) for c in cells) + " |")
    return "\n".join(lines) + "\n"


def _episode_key(row: dict) -> tuple:
    """One episode and planner, whichever arm ran it."""
    return (row.get("scenario"), row.get("seed"), row.get("ped_id"), row.get("planner"))


def paired(results: list[dict]) -> tuple[list[dict], int]:
    """The rows of the (episode, planner) pairs that every arm ran, and how many pairs there were
    at all: a sweep stopped early leaves its last arm short, and arms are compared on the same
    episodes only."""
    arms = {bounds_of(r) for r in results}
    seen: dict[tuple, set[str]] = defaultdict(set)
    for r in results:
        seen[_episode_key(r)].add(bounds_of(r))
    full = {k for k, a in seen.items() if a == arms}
    return [r for r in results if _episode_key(r) in full], len(seen)


def remark1_report(results: list[dict]) -> str:
    """Remark 1: the planners under each MPC bound arm, over the episodes every arm ran."""
    arms = sorted({bounds_of(r) for r in results})
    results, pairs = paired(results)
    kept = len({_episode_key(r) for r in results})
    coverage = (
        f"All {pairs} (episode, planner) pairs ran under every arm."
        if kept == pairs
        else f"{kept} of {pairs} (episode, planner) pairs ran under every arm (the sweep was stopped early); "
        "the table uses only those, so the arms face the same episodes."
    )
    groups: dict[tuple, list[dict]] = defaultdict(list)
    for r in results:
        groups[(r.get("planner", "?"), bounds_of(r))].append(r)
    groups = dict(sorted(groups.items()))
    lines = [
        "# Remark 1: the planners under conservative and relaxed MPC bounds",
        "",
        "Every (episode, planner) ran once per arm, the same episodes and seeds:",
        "",
        *(f"- {describe(a)}" if a in ARMS else f"- {a}: unknown arm" for a in arms),
        "",
        coverage,
        "",
        CI_NOTE,
        "",
        CONTACT_NOTE + " Commanded velocity / heading change: the MPC's StepCommand (touchdown velocity, "
        "heading change per step), averaged per episode (max: the episode's largest), then over episodes.",
        "",
        *_table(groups, ["planner", "MPC bounds"], REMARK1_COLUMNS),
    ]
    return "\n".join(lines) + "\n"


def _pooled(rows: list[dict], base: Path | None) -> np.ndarray:
    """All step commands ``[t, v, dtheta]`` of these episodes, from their traces."""
    cmds = []
    for r in rows:
        trace = _trace_path(r, base)
        if trace.is_file():
            cmds.append(np.load(trace)["step_cmds"].reshape(-1, 3))
    return np.concatenate(cmds) if cmds else np.zeros((0, 3))


def write_remark1_figure(out: Path, results: list[dict], name: str = "remark1.png") -> Path | None:
    """Fig. 4c/d style for the arms: commands over time in one episode all of them ran (top), and
    their distributions over the episodes every arm ran (bottom), per planner x bounds."""
    from shared.limits import load_limits  # noqa: PLC0415 - only the figure needs the limits

    results, _ = paired(results)
    label = _arm_label(results)
    groups: dict[str, list[dict]] = defaultdict(list)
    for r in results:
        groups[label(r)].append(r)
    if not groups:
        return None
    planners = sorted({str(r.get("planner")) for r in results})
    arms = sorted({bounds_of(r) for r in results})
    color = {p: f"C{i}" for i, p in enumerate(planners)}
    style = {a: ("-", "--", ":", "-.")[i % 4] for i, a in enumerate(arms)}
    fig, axes = plt.subplots(2, 2, figsize=(13, 8))
    by_key = _by_episode(results)
    pick = closest_pair(by_key) if by_key else None
    for lab, r in sorted((by_key.get(pick) or {}).items()):
        trace = _trace_path(r, out)
        if not trace.is_file():
            continue
        cmd = np.load(trace)["step_cmds"].reshape(-1, 3)
        kw = {"color": color[str(r.get("planner"))], "ls": style[bounds_of(r)], "label": lab}
        axes[0, 0].plot(cmd[:, 0], cmd[:, 1], **kw)
        axes[0, 1].plot(cmd[:, 0], np.degrees(cmd[:, 2]), **kw)
    if pick is not None:
        axes[0, 0].set_title(f"commanded velocity (m/s), {pick[0]} episode {pick[1]}", fontsize=9)
        axes[0, 1].set_title(f"commanded heading change (deg/step), {pick[0]} episode {pick[1]}", fontsize=9)
    for lab, rows in sorted(groups.items()):
        cmd = _pooled(rows, out)
        if not len(cmd):
            continue
        kw = {"color": color[str(rows[0].get("planner"))], "ls": style[bounds_of(rows[0])]}
        v_bins = np.linspace(-0.1, 1.6, 52)
        axes[1, 0].hist(cmd[:, 1], bins=v_bins, density=True, histtype="step", label=f"{lab} (n={len(cmd)})", **kw)
        axes[1, 1].hist(np.degrees(np.abs(cmd[:, 2])), bins=np.linspace(0, 20, 41), density=True, histtype="step", **kw)
    lim = load_limits()
    for a in arms:
        if a in ARMS:
            cap = min(lim.v_sag_max_mps, arm_config(a).service.max_touchdown_speed_mps)
            axes[1, 0].axvline(cap, color="k", ls=style[a], lw=0.8, alpha=0.6)
    axes[1, 1].axvline(math.degrees(lim.dtheta_max_rad), color="k", lw=0.8, alpha=0.6)
    axes[1, 0].set_title("commanded velocity, all episodes (density; black: each arm's box)", fontsize=9)
    axes[1, 1].set_title("|commanded heading change| (deg/step), all episodes (black: dtheta_max)", fontsize=9)
    for ax in axes.flat:
        ax.grid(alpha=0.3)
        if ax.get_legend_handles_labels()[0]:
            ax.legend(fontsize=8)
    axes[0, 0].set_xlabel("sim time (s)")
    axes[0, 1].set_xlabel("sim time (s)")
    fig.tight_layout()
    p = out / name
    fig.savefig(p, dpi=110)
    plt.close(fig)
    return p


def digest_of_digests(results: list[dict]) -> str:
    """sha256 over each episode's folder name and digest, sorted by name: one figure that says
    whether two sweeps ran the same episodes to the same logs (empty digests count as such)."""
    h = hashlib.sha256()
    for name, digest in sorted((Path(r.get("log_dir", "")).name, str(r.get("digest", ""))) for r in results):
        h.update(f"{name} {digest}\n".encode())
    return h.hexdigest()


def provenance(command: str, facts: str, results: list[dict]) -> str:
    """The lines a results file opens with: how to reproduce it and what it ran on."""
    missing = sum(1 for r in results if not r.get("digest"))
    return (
        f"Command: `{command}`\n\n"
        f"Machine (measured when the run started): {facts}\n\n"
        f"Episodes: {len(results)}; digest of digests `{digest_of_digests(results)}`"
        + (f" ({missing} without a digest)" if missing else "")
        + "; each episode's digest and spec are in `results.jsonl` (`--rerun DIR --episode N` runs one again).\n\n"
    )


def _after_title(text: str, header: str) -> str:
    """``header`` after the Markdown title line of ``text`` (or first, when there is none)."""
    if not header:
        return text
    first, sep, rest = text.partition("\n")
    if first.startswith("# "):
        return f"{first}\n\n{header}{rest.lstrip(chr(10))}"
    return header + text


def write_tables(out: Path, results: list[dict], dataset: bool, header: str = "") -> tuple[str, list[Path]]:
    """The run folder's tables: ``eth_ucy.md`` (dataset) or ``summary.md``, and with more than one
    MPC bound arm ``remark1.md`` + ``remark1.png``, each opened by ``header`` (``provenance``).
    Returns the main table's text and the files."""
    text = eth_ucy_report(results) if dataset else summary_table(results)
    main = out / ("eth_ucy.md" if dataset else "summary.md")
    main.write_text(_after_title(text, header))
    paths = [main]
    if len({bounds_of(r) for r in results}) > 1:
        (out / "remark1.md").write_text(_after_title(remark1_report(results), header))
        paths.append(out / "remark1.md")
        fig = write_remark1_figure(out, results)
        paths += [fig] if fig else []
    return text, paths


def rescore(folder: Path) -> tuple[list[dict], list[Path]]:
    """Recompute the contact fields of ``folder/results.jsonl`` from the traces; rewrite the tables."""
    rows = [json.loads(line) for line in (folder / "results.jsonl").read_text().splitlines() if line.strip()]
    new = [rescore_row(r, _trace_path(r, folder)) for r in rows]
    dest = folder / "results_rescored.jsonl"
    dest.write_text("".join(json.dumps(r, default=float) + "\n" for r in new))
    _, paths = write_tables(folder, new, dataset=any(r.get("ped_id") is not None for r in new))
    return new, [dest, *paths]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description="Re-table an evaluation folder (contacts from its traces)")
    ap.add_argument("--rescore", type=Path, required=True, metavar="DIR", help="folder with results.jsonl")
    args = ap.parse_args(argv)
    if not (args.rescore / "results.jsonl").is_file():
        print(f"error: no results.jsonl in {args.rescore}", file=sys.stderr)
        return 2
    rows, paths = rescore(args.rescore)
    missing = sum(not _trace_path(r, args.rescore).is_file() for r in rows)
    print(f"rescored {len(rows) - missing} of {len(rows)} episodes (no trace.npz: {missing})")
    print("wrote " + ", ".join(str(p) for p in paths))
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""Tables and figures for the scenario evaluation."""

from __future__ import annotations

import math
from collections import Counter, defaultdict
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

COLUMNS = [
    ("episodes", "n"),
    ("success", "success %"),
    ("collisions", "collision %"),
    ("falls", "fall %"),
    ("time_to_goal_s", "time to goal (s)"),
    ("path_length_ratio", "path ratio"),
    ("min_distance_m", "min dist (m)"),
    ("time_in_personal_space_s", "personal space (s)"),
    ("mean_abs_heading_change_rad", "mean abs dtheta (deg)"),
    ("max_abs_heading_change_rad", "max abs dtheta (deg)"),
    ("mean_com_speed_mps", "mean CoM v (m/s)"),
    ("max_com_speed_mps", "max CoM v (m/s)"),
    ("torque_saturation", "torque sat %"),
]


def _mean(vals: list) -> float | None:
    v = [x for x in vals if x is not None and not (isinstance(x, float) and math.isnan(x)) and x != math.inf]
    return float(np.mean(v)) if v else None


def _fmt(v: float | None, scale: float = 1.0, digits: int = 2) -> str:
    return "-" if v is None else f"{v * scale:.{digits}f}"


def aggregate(rows: list[dict]) -> dict[str, float | None]:
    n = len(rows)
    out: dict[str, float | None] = {"episodes": n}
    out["success"] = 100.0 * sum(bool(r.get("success")) for r in rows) / max(n, 1)
    out["collisions"] = 100.0 * sum(r.get("collisions", 0) > 0 for r in rows) / max(n, 1)
    out["falls"] = 100.0 * sum(r.get("falls", 0) > 0 for r in rows) / max(n, 1)
    for key in (
        "time_to_goal_s",
        "path_length_ratio",
        "min_distance_m",
        "time_in_personal_space_s",
        "mean_com_speed_mps",
        "max_com_speed_mps",
    ):
        out[key] = _mean([r.get(key) for r in rows])
    for key in ("mean_abs_heading_change_rad", "max_abs_heading_change_rad"):
        m = _mean([r.get(key) for r in rows])
        out[key] = None if m is None else math.degrees(m)
    sat = _mean([r.get("torque_saturation") for r in rows])
    out["torque_saturation"] = None if sat is None else 100.0 * sat
    return out


def summary_table(results: list[dict], group_label: str = "scenario") -> str:
    groups: dict[tuple[str, str], list[dict]] = defaultdict(list)
    for r in results:
        groups[(r.get("planner", "?"), r.get("scenario", "?"))].append(r)
        groups[(r.get("planner", "?"), "ALL")].append(r)
    head = f"| planner | {group_label} | " + " | ".join(label for _, label in COLUMNS) + " |"
    sep = "|" + "---|" * (len(COLUMNS) + 2)
    lines = [head, sep]
    for planner, scen in sorted(groups, key=lambda k: (k[0], k[1] == "ALL", k[1])):
        agg = aggregate(groups[(planner, scen)])
        cells = []
        for key, _ in COLUMNS:
            v = agg[key]
            cells.append(
                str(int(v))
                if key == "episodes"
                else _fmt(
                    v,
                    digits=1
                    if key
                    in (
                        "success",
                        "collisions",
                        "falls",
                        "torque_saturation",
                        "mean_abs_heading_change_rad",
                        "max_abs_heading_change_rad",
                    )
                    else 2,
                )
            )
        name = f"**{scen}**" if scen == "ALL" else scen
        lines.append(f"| {planner} | {name} | " + " | ".join(cells) + " |")
    reasons = Counter(r.get("end_reason") or "unknown" for r in results)
    if reasons:
        lines.append("")
        lines.append("Episodes ended by: " + ", ".join(f"{k} {v}" for k, v in sorted(reasons.items())))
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


def write_figures(out: Path, results: list[dict], name: str = "fig4cd.png", choose=None) -> list[Path]:
    """Fig. 4c/d style: for one scenario/seed, CoM path and commands over time, per planner.

    ``choose(pairs)`` picks the (scenario, seed) key to plot (default: the first in order).
    """
    by_key: dict[tuple[str, int], dict[str, dict]] = defaultdict(dict)
    for r in results:
        if r.get("log_dir"):
            by_key[(r.get("scenario"), r.get("seed"))][r.get("planner")] = r
    keys = sorted(by_key, key=lambda k: (str(k[0]), k[1]))
    if choose is not None and by_key:
        pick = choose(by_key)
        keys = [pick] if pick is not None else []
    paths = []
    for scen, seed in keys[:1]:
        per_planner = by_key[(scen, seed)]
        fig, axes = plt.subplots(1, 3, figsize=(15, 4.5))
        for planner, r in sorted(per_planner.items()):
            trace = Path(r["log_dir"]) / "trace.npz"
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


EPISODE_COLUMNS = (
    "| split | scene | ped | planner | success | goal | collisions | falls | time to goal (s) "
    "| person's time (s) | limit (s) | path ratio | min dist (m) | personal space (s) | error |"
)


def eth_ucy_report(results: list[dict]) -> str:
    """ETH/UCY substitution episodes: the aggregate table (per planner and split) and one row per episode."""
    lines = [
        "## Aggregate (per planner and split)",
        "",
        summary_table(results, group_label="split").rstrip("\n"),
        "",
        "## Episodes",
        "",
        EPISODE_COLUMNS,
        "|" + "---|" * (EPISODE_COLUMNS.count("|") - 1),
    ]

    def num(v, digits=2):
        return "-" if v is None or (isinstance(v, float) and not math.isfinite(v)) else f"{v:.{digits}f}"

    onsets = [o for r in results for o in collision_onsets(r)]
    if onsets:
        by_ped = sum(o["pedestrian_closing_mps"] > o["robot_closing_mps"] for o in onsets)
        standing = sum(o["robot_speed_mps"] < 0.2 for o in onsets)
        lines[4:4] = [
            f"Contacts (centre distance entering < robot + pedestrian radius, from the episode traces): "
            f"{len(onsets)}; at {by_ped} of them the replayed pedestrian closed the gap faster than the robot "
            f"(closing speed along the line between them), at {standing} the robot moved < 0.2 m/s. "
            f"Replayed people do not react to the robot.",
            "",
        ]

    order = sorted(results, key=lambda r: (str(r.get("scenario")), r.get("seed", 0), str(r.get("planner"))))
    for r in order:
        err = (r.get("error") or "").replace("|", "/")[:60]
        lines.append(
            f"| {r.get('scenario', '?')} | {r.get('scene', '?')} | {r.get('ped_id', '?')} | {r.get('planner', '?')} "
            f"| {'yes' if r.get('success') else 'no'} | {'yes' if r.get('goal_reached') else 'no'} "
            f"| {r.get('collisions', 0)} | {r.get('falls', 0)} | {num(r.get('time_to_goal_s'), 1)} "
            f"| {num(r.get('gt_duration_s'), 1)} | {num(r.get('time_limit_s'), 1)} | {num(r.get('path_length_ratio'))} "
            f"| {num(r.get('min_distance_m'))} | {num(r.get('time_in_personal_space_s'), 1)} | {err} |"
        )
    return "\n".join(lines) + "\n"


def collision_onsets(row: dict, contact_m: float | None = None) -> list[dict]:
    """Each time a pedestrian comes within ``contact_m`` (robot + pedestrian radius) of the robot.

    From the episode's ``trace.npz`` (people at the crowd rate, robot interpolated to their stamps):
    who closed the gap at that moment (velocity components along the robot-pedestrian line).
    """
    trace = Path(row.get("log_dir") or "") / "trace.npz"
    if not trace.is_file():
        return []
    if contact_m is None:
        from shared.limits import load_limits  # noqa: PLC0415

        lim = load_limits()
        contact_m = lim.robot_radius_m + lim.pedestrian_radius_m
    t = np.load(trace)
    rob, ppl = t["robot"], t["people"]
    if len(rob) < 2 or not len(ppl):
        return []
    out = []
    for pid in np.unique(ppl[:, 0]):
        p = ppl[ppl[:, 0] == pid]
        p = p[(p[:, 1] >= rob[0, 0]) & (p[:, 1] <= rob[-1, 0])]
        if len(p) < 2:
            continue
        rx, ry = np.interp(p[:, 1], rob[:, 0], rob[:, 1]), np.interp(p[:, 1], rob[:, 0], rob[:, 2])
        inside = np.hypot(p[:, 2] - rx, p[:, 3] - ry) < contact_m
        for k in np.flatnonzero(inside[1:] & ~inside[:-1]) + 1:
            dt = p[k, 1] - p[k - 1, 1]
            if dt <= 0:
                continue
            v_ped = (p[k, 2:4] - p[k - 1, 2:4]) / dt
            v_rob = np.array([rx[k] - rx[k - 1], ry[k] - ry[k - 1]]) / dt
            u = p[k, 2:4] - np.array([rx[k], ry[k]])
            u = u / max(float(np.linalg.norm(u)), 1e-9)
            out.append(
                {
                    "t_s": float(p[k, 1]),
                    "ped_id": int(pid),
                    "robot_closing_mps": float(v_rob @ u),
                    "pedestrian_closing_mps": float(-v_ped @ u),
                    "robot_speed_mps": float(np.linalg.norm(v_rob)),
                    "pedestrian_speed_mps": float(np.linalg.norm(v_ped)),
                }
            )
    return out

"""Run the walking scenarios and save one PNG per scenario, ``summary.json`` and ``summary.md``.

    .venv/bin/python -m services.wbc.walk_report [--out logs/walk_report] [--width 0.25 0.4] [--only NAME ...]
        [--controller passivity qp] [--family basic pushes_walking terrain speed] [--workers 2]
        [--forces 150 200 250 300] [--walk-speeds 0.3 0.8] [--walk-push-seeds 5] [--vmax 0.6 0.8 ...]
        [--state estimator ground-truth] [--ideal-sim]

The sim runs with its hardware model (friction, torque-speed limit, latency, noise:
robot_model/hardware.py) unless ``--ideal-sim``; the controller reads its base state estimate
(docs/WALKING.md sec. 7) or, with ``--state ground-truth``, the sim's true base state.

Families: ``basic`` (the tests/wbc suite: stand, straight, turn, ramp, standing pushes, stop),
``pushes_walking`` (one push while walking at each speed, direction, force and seed, judged by
metrics.stability_verdict >= 3 s later), ``terrain`` (slopes of +/-5 deg and steps of +/-3 cm at
0.5 m/s, robot_model.terrain) and ``speed`` (ramp 0.05 m/s per step to each v_max, hold 20 steps,
ramp down, stop; the top sustained speed is the fastest hold walked without a fall).

Each PNG shows the CoM velocity against the command, the heading against the desired heading,
the footholds against their ALIP targets, and the torque-saturation percentage. ``summary.json``
carries every figure; ``summary.md`` the tables (survival counts per push force and direction).
Scenarios run in worker processes (``--workers``), each in its own lockstep simulation.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import multiprocessing
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from robot_model import terrain as rm_terrain  # noqa: E402
from robot_model.hardware import HardwareConfig  # noqa: E402
from services.wbc import metrics  # noqa: E402
from services.wbc import scenarios as sc  # noqa: E402
from services.wbc.config import CONTROLLERS, GaitConfig, WalkingConfig  # noqa: E402
from services.wbc.controller import LEFT  # noqa: E402


def standard_scenarios(push_seeds: int = 3) -> list[tuple[sc.Scenario, dict]]:
    """(scenario, what to evaluate) in test order; pushes for seeds 0 .. push_seeds-1."""
    push_runs = []
    for seed in range(push_seeds):
        for direction in ("sagittal", "lateral"):
            scen = sc.pushes(direction, seed=seed)
            scen.name = f"{scen.name}_seed{seed}"
            push_runs.append((scen, {"kind": "push"}))
    return [
        (sc.stand(10.0), {"kind": "stand"}),
        (sc.walk_in_place(30.0), {"kind": "in_place"}),
        (sc.straight(0.3), {"kind": "straight", "v": 0.3}),
        (sc.straight(0.6), {"kind": "straight", "v": 0.6}),
        (sc.turn(), {"kind": "turn", "target": math.pi / 2}),
        (sc.speed_ramp(1.0), {"kind": "ramp", "v": 1.0}),
        *push_runs,
        (sc.stop_after_commands(), {"kind": "stop"}),
    ]


FAMILIES: tuple[str, ...] = ("basic", "pushes_walking", "terrain", "speed")


@dataclass(frozen=True)
class ReportOptions:
    """What each family runs (picklable: a worker rebuilds its scenario from it)."""

    push_seeds: int = 3  # basic: standing pushes, seeds 0..N-1
    walk_push_forces: tuple[float, ...] = (200.0,)
    walk_push_speeds: tuple[float, ...] = (0.3, 0.8)
    walk_push_seeds: int = 5
    terrain_speed: float = 0.5
    terrain_steps: int = 30
    v_max: tuple[float, ...] = (0.6, 0.8, 1.0, 1.2, 1.4, 1.6)


def pushes_walking_scenarios(opts: ReportOptions) -> list[tuple[sc.Scenario, dict]]:
    """One push while walking per force, speed, direction and seed (scenarios.walking_push_sweep)."""
    runs = sc.walking_push_sweep(opts.walk_push_forces, opts.walk_push_speeds, opts.walk_push_seeds)
    out = []
    for scen in runs:
        (push,) = scen.pushes
        force = float(np.linalg.norm(push.force_world_n))
        direction = next(d for d, u in sc.PUSH_DIRECTIONS.items() if np.dot(u, push.force_world_n) > 0.5 * force)
        v = scen.schedule(10_000)[0]  # the held speed
        out.append((scen, {"kind": "walkpush", "v": v, "direction": direction, "force": force}))
    return out


def terrain_scenarios(opts: ReportOptions) -> list[tuple[sc.Scenario, dict]]:
    terrains = (rm_terrain.slope(5.0), rm_terrain.slope(-5.0), rm_terrain.step(0.03), rm_terrain.step(-0.03))
    return [
        (
            sc.terrain_walk(t, opts.terrain_speed, opts.terrain_steps),
            {"kind": "terrain", "v": opts.terrain_speed, "start_x": t.start_x_m, "terrain": t.name},
        )
        for t in terrains
    ]


def speed_scenarios(opts: ReportOptions) -> list[tuple[sc.Scenario, dict]]:
    return [(sc.speed_envelope(v), {"kind": "speed_envelope", "v_max": v}) for v in opts.v_max]


def family_scenarios(family: str, opts: ReportOptions) -> list[tuple[sc.Scenario, dict]]:
    """(scenario, what to evaluate) of one family, in report order."""
    if family == "basic":
        return standard_scenarios(opts.push_seeds)
    if family == "pushes_walking":
        return pushes_walking_scenarios(opts)
    if family == "terrain":
        return terrain_scenarios(opts)
    if family == "speed":
        return speed_scenarios(opts)
    raise ValueError(f"unknown family {family!r}; one of {FAMILIES}")


def evaluate(result: sc.ScenarioResult, spec: dict) -> dict:
    out: dict = {"fallen": result.fallen, "fall_reason": result.fall_reason, "steps": len(result.steps)}
    out["saturation_pct"] = metrics.saturation_percent(result)
    out["slip_p99_mps"] = metrics.slip_p99_mps(result)
    out["slip_median_mps"] = metrics.slip_median_mps(result)
    out["compute_median_us"] = float(np.median(result.compute_s) * 1e6)
    out["compute_p99_us"] = float(np.percentile(result.compute_s, 99) * 1e6)
    if result.estimate_error is not None and result.estimate_error.samples:
        out["est_velocity_rms_mps"] = result.estimate_error.velocity_rms_mps
        out["est_orientation_rms_rad"] = result.estimate_error.orientation_rms_rad
    kind = spec["kind"]
    if result.fallen:
        out["fall_time_s"] = result.fall_time_s
    if kind in ("walkpush", "terrain"):
        # the walk goes on straight at the command: judge how it walks in the final second
        verdict = metrics.stability_verdict(result, v_cmd_mps=spec["v"], heading_rad=0.0)
        out.update({f"final_{k}": v for k, v in verdict.figures.items()})
        out["reasons"] = list(verdict.reasons)
        if kind == "terrain":
            out["terrain_speed_mps"], out["progress_m"] = metrics.speed_from_x(result, spec["start_x"])
        out["pass"] = verdict.stable
        return out
    if kind == "speed_envelope":
        hold = metrics.hold_figures(result)
        out.update(held=hold.held, hold_speed_mps=hold.speed_mps, stood_at_end=hold.stood_at_end)
        out["pass"] = hold.held and hold.stood_at_end
        return out
    if result.fallen:
        out["pass"] = False
        return out
    ok = True
    if kind in ("stand", "in_place", "push"):
        out["drift_m"] = metrics.drift_m(result)
        if kind == "in_place":
            ok = out["drift_m"] < 0.1
    if kind in ("straight", "ramp"):
        fig = metrics.straight_figures(result, 12 if kind == "straight" else 6)
        out.update(speed_mps=fig.speed_mps, left_offset_m=fig.left_offset_m, right_offset_m=fig.right_offset_m)
        out["speed_error_pct"] = 100.0 * abs(fig.speed_mps - spec["v"]) / spec["v"]
        ok = out["speed_error_pct"] < 10.0
    if kind == "turn":
        err = metrics.final_heading_error_rad(result, spec["target"])
        out["heading_error_deg"] = math.degrees(err)
        ok = abs(out["heading_error_deg"]) < 5.0
    if kind == "stop":
        ok = result.mode[-1] == 0
        out["final_mode"] = "stand" if ok else "walk"
    if len(result.steps) > 1:
        out["placement_error_mm_p95"] = float(np.percentile(metrics.placement_error_m(result), 95) * 1e3)
    out["pass"] = bool(ok)
    return out


def plot(result: sc.ScenarioResult, summary: dict, path: Path) -> None:
    fig, ax = plt.subplots(2, 2, figsize=(13, 8))
    title = f"{result.name}  W={result.step_width_m:.2f} m  " + (
        "FELL: " + result.fall_reason if result.fallen else "ok"
    )
    if summary.get("reasons"):
        title += "\n" + "; ".join(summary["reasons"])
    fig.suptitle(title)
    a = ax[0, 0]
    a.plot(result.t, result.com_vel[:, 0], label="CoM vx")
    a.plot(result.t, result.com_vel[:, 1], label="CoM vy", alpha=0.6)
    if result.commanded:
        tc = [c[0] for c in result.commanded]
        a.step(tc, [c[1] for c in result.commanded], where="post", label="commanded v", color="k")
    st = result.steps
    if st:
        a.plot([s.t_touchdown for s in st], [s.measured_speed_mps for s in st], "o", ms=3, label="per-step speed")
    a.set_xlabel("t [s]")
    a.set_ylabel("m/s")
    a.legend(fontsize=8)
    a.grid(True)
    a = ax[0, 1]
    a.plot(result.t, np.degrees(result.pelvis_yaw), label="pelvis yaw")
    a.plot(result.t, np.degrees(result.heading_des), "--", label="desired heading")
    a.set_xlabel("t [s]")
    a.set_ylabel("deg")
    a.legend(fontsize=8)
    a.grid(True)
    a = ax[1, 0]
    a.plot(result.com[:, 0], result.com[:, 1], "k-", lw=0.8, label="CoM")
    for side, color in ((LEFT, "tab:blue"), (1 - LEFT, "tab:red")):
        pts = np.array([s.landed_xy for s in st if s.foot == side]).reshape(-1, 2)
        tgt = np.array([s.target_xy for s in st if s.foot == side]).reshape(-1, 2)
        name = "left" if side == LEFT else "right"
        a.plot(pts[:, 0], pts[:, 1], "o", color=color, ms=4, label=f"{name} landed")
        a.plot(tgt[:, 0], tgt[:, 1], "x", color=color, ms=5, label=f"{name} target")
    a.set_aspect("equal", adjustable="datalim")
    a.set_xlabel("x [m]")
    a.set_ylabel("y [m]")
    a.legend(fontsize=7)
    a.grid(True)
    a = ax[1, 1]
    a.plot(result.t, 100.0 * result.saturation)
    a.set_xlabel("t [s]")
    a.set_ylabel("saturated joints [%]")
    a.grid(True)
    keys = [k for k in summary if k not in ("fall_reason", "reasons")]
    text = "\n".join(f"{k}: {summary[k]:.3f}" if isinstance(summary[k], float) else f"{k}: {summary[k]}" for k in keys)
    a.text(0.02, 0.98, text, transform=a.transAxes, va="top", fontsize=8, family="monospace")
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


@dataclass(frozen=True)
class Job:
    family: str
    index: int  # into family_scenarios(family, opts)
    controller: str
    width_m: float
    opts: ReportOptions
    plot_dir: str | None  # None: no PNG
    estimator: bool = True  # the controller on its base state estimate (False: ground truth)
    hardware: bool = True  # the sim's hardware model (robot_model/hardware.py; False: the ideal sim)


def column_name(controller: str, width_m: float, estimator: bool = True, hardware: bool = True) -> str:
    state = "estimator" if estimator else "ground truth"
    return f"{controller} W={width_m:.2f} {state}" + ("" if hardware else " ideal sim")


def run_job(job: Job) -> tuple[str, str, dict]:
    """Run one scenario (in a worker process): (scenario name, column, summary)."""
    scen, spec = family_scenarios(job.family, job.opts)[job.index]
    cfg = dataclasses.replace(sc.config_with_width(job.width_m), controller=job.controller)
    cfg = dataclasses.replace(cfg, estimator=dataclasses.replace(cfg.estimator, enabled=job.estimator))
    result = sc.run_scenario(scen, cfg, hardware=HardwareConfig() if job.hardware else None)
    summary = evaluate(result, spec)
    summary["family"] = job.family
    summary["spec"] = spec
    if job.plot_dir is not None:
        tag = ("" if job.estimator else "_gt") + ("" if job.hardware else "_ideal")
        plot(result, summary, Path(job.plot_dir) / f"{scen.name}_{job.controller}_W{job.width_m:.2f}{tag}.png")
    return scen.name, column_name(job.controller, job.width_m, job.estimator, job.hardware), summary


def run_jobs(jobs: list[Job], workers: int) -> Iterator[tuple[str, str, dict]]:
    """Results as they finish; ``workers`` <= 1 runs them here, in order."""
    if workers <= 1 or len(jobs) <= 1:
        yield from map(run_job, jobs)
        return
    # spawn: each worker imports the stack afresh instead of inheriting this process's state
    with multiprocessing.get_context("spawn").Pool(workers) as pool:
        yield from pool.imap_unordered(run_job, jobs)


def _cell(summary: dict) -> str:
    if summary.get("fallen"):
        return f"FAIL (fell at {summary.get('fall_time_s', math.nan):.1f} s)"
    return "PASS" if summary["pass"] else "FAIL"


def _count(rows: list[dict]) -> str:
    """'stable/n', and how many of the others fell (the rest stayed up but failed the verdict)."""
    if not rows:
        return "-"
    n, ok, fell = len(rows), sum(r["pass"] for r in rows), sum(bool(r["fallen"]) for r in rows)
    return f"{ok}/{n}" + (f", {fell} fell" if fell else "")


def markdown_summary(table: dict[str, dict[str, dict]], names: list[str]) -> str:
    """The report's tables: one section per family present, one column set per controller/width."""
    columns = list(dict.fromkeys(c for name in names for c in table.get(name, {})))
    by_family: dict[str, list[str]] = {}
    for name in names:
        for summary in table.get(name, {}).values():
            by_family.setdefault(summary["family"], [])
            if name not in by_family[summary["family"]]:
                by_family[summary["family"]].append(name)
    lines: list[str] = ["# Walking report", ""]
    if "basic" in by_family:
        lines += ["## basic", "", "| scenario | " + " | ".join(columns) + " |", "|---" * (len(columns) + 1) + "|"]
        for name in by_family["basic"]:
            cells = []
            for col in columns:
                s = table[name].get(col)
                if s is None:
                    cells.append("-")
                    continue
                extra = [f"{k} {s[k]:.3f}" for k in ("speed_mps", "drift_m", "heading_error_deg") if k in s]
                cells.append(", ".join([_cell(s), *extra]))
            lines.append(f"| {name} | " + " | ".join(cells) + " |")
        lines.append("")
    for col in columns:
        runs = {f: [table[n][col] for n in by_family.get(f, []) if col in table[n]] for f in by_family}
        if runs.get("pushes_walking"):
            lines += _push_section(col, runs["pushes_walking"], names, table)
        if runs.get("terrain"):
            lines += _terrain_section(col, runs["terrain"])
        if runs.get("speed"):
            lines += _speed_section(col, runs["speed"])
    lines += _estimate_section(columns, by_family, table)
    return "\n".join(lines) + "\n"


def _estimate_section(
    columns: list[str], by_family: dict[str, list[str]], table: dict[str, dict[str, dict]]
) -> list[str]:
    """Base state estimate against the sim's truth (runs with the estimator): median and worst
    per-run RMS of the base velocity and orientation errors, per family."""
    rows = []
    for col in columns:
        for family, names in by_family.items():
            runs = [table[n][col] for n in names if "est_velocity_rms_mps" in table[n].get(col, {})]
            if not runs:
                continue
            v = np.array([r["est_velocity_rms_mps"] for r in runs]) * 1e3
            a = np.array([r["est_orientation_rms_rad"] for r in runs]) * 1e3
            rows.append(
                f"| {col} | {family} | {len(runs)} | {np.median(v):.1f} / {v.max():.1f} | "
                f"{np.median(a):.2f} / {a.max():.2f} |"
            )
    if not rows:
        return []
    head = ["## base state estimate vs the sim's truth", "", "Per run: RMS over every tick (falls included,"]
    head += ["up to the fall). Cells: median / worst run.", ""]
    head += ["| column | family | runs | velocity RMS (mm/s) | orientation RMS (mrad) |", "|---|---|---|---|---|"]
    return [*head, *rows, ""]


def _terrain_section(col: str, runs: list[dict]) -> list[str]:
    lines = [f"## terrain ({col})", "", "| scenario | verdict | speed on terrain | past the start | why |"]
    lines.append("|---|---|---|---|---|")
    for s in runs:
        why = "; ".join(s.get("reasons", [])) or "-"
        name = f"{s['spec']['terrain']}"
        lines.append(f"| {name} | {_cell(s)} | {s['terrain_speed_mps']:.3f} m/s | {s['progress_m']:.2f} m | {why} |")
    return [*lines, ""]


def _speed_section(col: str, runs: list[dict]) -> list[str]:
    lines = [f"## speed envelope ({col})", "", "| v_max | held 20 steps | speed over the hold | stands at end |"]
    lines.append("|---|---|---|---|")
    holds = []
    for s in runs:
        v_max = s["spec"]["v_max"]
        holds.append(metrics.HoldFigures(v_max, s["held"], s["hold_speed_mps"], s["stood_at_end"]))
        held = "yes" if s["held"] else f"no (fell at {s.get('fall_time_s', math.nan):.1f} s)"
        stood = "yes" if s["stood_at_end"] else "no"
        lines.append(f"| {v_max:.2f} m/s | {held} | {s['hold_speed_mps']:.3f} m/s | {stood} |")
    top = metrics.top_sustained_speed(holds)
    return [*lines, "", f"Top sustained speed (20 steps held, no fall): **{top:.3f} m/s**", ""]


def _push_section(col: str, runs: list[dict], names: list[str], table: dict[str, dict[str, dict]]) -> list[str]:
    """Stable / total per force and speed, for each direction and for sagittal / lateral together."""
    head = ["forward", "backward", "sagittal", "left", "right", "lateral"]
    lines = [
        f"## pushes while walking ({col})",
        "",
        "Cells: stable runs / runs, and how many fell. Stable = metrics.stability_verdict over the final",
        "second, >= 3 s after the push: no fall, no saturation storm, stance foot not sliding, speed,",
        "sideways drift and heading back near the command.",
        "",
        "| force | speed | " + " | ".join(head) + " |",
        "|---" * (len(head) + 2) + "|",
    ]
    groups = {"sagittal": sc.SAGITTAL, "lateral": sc.LATERAL}
    keys = sorted({(r["spec"]["force"], r["spec"]["v"]) for r in runs})
    for force, v in keys:
        here = [r for r in runs if r["spec"]["force"] == force and r["spec"]["v"] == v]
        cells = []
        for h in head:
            dirs = groups.get(h, (h,))
            cells.append(_count([r for r in here if r["spec"]["direction"] in dirs]))
        lines.append(f"| {force:g} N | {v:.1f} m/s | " + " | ".join(cells) + " |")
    lines.append("")
    failed = [n for n in names if col in table.get(n, {}) and table[n][col]["family"] == "pushes_walking"]
    failed = [n for n in failed if not table[n][col]["pass"]]
    if failed:
        lines += ["Not stable:", ""]
        lines += [f"- {n}: " + "; ".join(table[n][col]["reasons"]) for n in failed]
        lines.append("")
    return lines


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--out", type=Path, default=Path("logs/walk_report"))
    parser.add_argument("--width", type=float, nargs="+", default=[GaitConfig().step_width_m])
    parser.add_argument("--only", nargs="*", default=None, help="scenario names to run")
    parser.add_argument("--no-plots", action="store_true")
    parser.add_argument("--push-seeds", type=int, default=3, help="basic: standing push phases, seeds 0..N-1")
    parser.add_argument(
        "--controller", nargs="+", choices=CONTROLLERS, default=[WalkingConfig().controller], help="whole-body law(s)"
    )
    parser.add_argument("--family", nargs="+", choices=FAMILIES, default=["basic"], help="scenario families")
    parser.add_argument("--workers", type=int, default=2, help="processes running scenarios (1: in this one)")
    d = ReportOptions()
    parser.add_argument("--forces", type=float, nargs="+", default=list(d.walk_push_forces), help="pushes_walking, N")
    parser.add_argument("--walk-speeds", type=float, nargs="+", default=list(d.walk_push_speeds), help="m/s")
    parser.add_argument("--walk-push-seeds", type=int, default=d.walk_push_seeds, help="push phases, seeds 0..N-1")
    parser.add_argument("--vmax", type=float, nargs="+", default=list(d.v_max), help="speed: top speeds, m/s")
    parser.add_argument(
        "--state", nargs="+", choices=("estimator", "ground-truth"), default=["estimator"],
        help="what the controller reads: its base state estimate (the default) and/or the sim's ground truth",
    )  # fmt: skip
    parser.add_argument(
        "--ideal-sim", action="store_true", help="without the sim's hardware model (friction, torque-speed, noise)"
    )
    args = parser.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    opts = ReportOptions(
        push_seeds=args.push_seeds,
        walk_push_forces=tuple(args.forces),
        walk_push_speeds=tuple(args.walk_speeds),
        walk_push_seeds=args.walk_push_seeds,
        v_max=tuple(args.vmax),
    )
    jobs: list[Job] = []
    names: list[str] = []
    plot_dir = None if args.no_plots else str(args.out)
    for family in args.family:
        for index, (scen, _) in enumerate(family_scenarios(family, opts)):
            if args.only and scen.name not in args.only:
                continue
            names.append(scen.name)
            for controller in args.controller:
                for width in args.width:
                    for state in args.state:
                        est = state == "estimator"
                        jobs.append(Job(family, index, controller, width, opts, plot_dir, est, not args.ideal_sim))
    table: dict[str, dict[str, dict]] = {}
    for name, column, summary in run_jobs(jobs, args.workers):
        table.setdefault(name, {})[column] = summary
        figs = {k: v for k, v in summary.items() if isinstance(v, float)}
        figs_txt = " ".join(f"{k}={v:.3f}" for k, v in figs.items())
        verdict = "PASS" if summary["pass"] else "FAIL"
        why = "; ".join(summary.get("reasons", [])) or summary["fall_reason"]
        print(f"{column} {name:16s} {verdict} {figs_txt} {why}", flush=True)
    ordered = {n: table[n] for n in names if n in table}
    (args.out / "summary.json").write_text(json.dumps(ordered, indent=1))
    md = markdown_summary(ordered, names)
    (args.out / "summary.md").write_text(md)
    print(md)


if __name__ == "__main__":
    main()

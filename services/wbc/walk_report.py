"""Run every walking scenario and save one PNG per scenario plus a summary table.

    .venv/bin/python -m services.wbc.walk_report [--out logs/walk_report] [--width 0.25 0.4] [--only NAME ...]
                                                 [--controller passivity qp]

Each PNG shows the CoM velocity against the command, the heading against the desired heading,
the footholds against their ALIP targets, and the torque-saturation percentage. ``summary.json``
and a printed table carry the pass/fail figures of tests/wbc for each step width.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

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


def evaluate(result: sc.ScenarioResult, spec: dict) -> dict:
    out: dict = {"fallen": result.fallen, "fall_reason": result.fall_reason, "steps": len(result.steps)}
    out["saturation_pct"] = metrics.saturation_percent(result)
    out["slip_p99_mps"] = metrics.slip_p99_mps(result)
    out["slip_median_mps"] = metrics.slip_median_mps(result)
    out["compute_median_us"] = float(np.median(result.compute_s) * 1e6)
    out["compute_p99_us"] = float(np.percentile(result.compute_s, 99) * 1e6)
    if result.fallen:
        out["pass"] = False
        return out
    kind = spec["kind"]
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
    keys = [k for k in summary if k not in ("fall_reason",)]
    text = "\n".join(f"{k}: {summary[k]:.3f}" if isinstance(summary[k], float) else f"{k}: {summary[k]}" for k in keys)
    a.text(0.02, 0.98, text, transform=a.transAxes, va="top", fontsize=8, family="monospace")
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--out", type=Path, default=Path("logs/walk_report"))
    parser.add_argument("--width", type=float, nargs="+", default=[GaitConfig().step_width_m])
    parser.add_argument("--only", nargs="*", default=None, help="scenario names to run")
    parser.add_argument("--no-plots", action="store_true")
    parser.add_argument("--push-seeds", type=int, default=3, help="random push phases: seeds 0..N-1")
    parser.add_argument(
        "--controller", nargs="+", choices=CONTROLLERS, default=[WalkingConfig().controller], help="whole-body law(s)"
    )
    args = parser.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    table: dict[str, dict[str, dict]] = {}
    for controller in args.controller:
        for width in args.width:
            cfg = dataclasses.replace(sc.config_with_width(width), controller=controller)
            column = f"{controller} W={width:.2f}"
            for scen, spec in standard_scenarios(args.push_seeds):
                if args.only and scen.name not in args.only:
                    continue
                result = sc.run_scenario(scen, cfg)
                summary = evaluate(result, spec)
                table.setdefault(scen.name, {})[column] = summary
                if not args.no_plots:
                    plot(result, summary, args.out / f"{scen.name}_{controller}_W{width:.2f}.png")
                figs = {k: v for k, v in summary.items() if isinstance(v, float)}
                figs_txt = " ".join(f"{k}={v:.3f}" for k, v in figs.items())
                verdict = "PASS" if summary["pass"] else "FAIL"
                print(f"{column} {scen.name:16s} {verdict} {figs_txt} {summary['fall_reason']}", flush=True)
    (args.out / "summary.json").write_text(json.dumps(table, indent=1))


if __name__ == "__main__":
    main()

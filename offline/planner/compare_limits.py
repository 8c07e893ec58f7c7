"""Planner accuracy at two speed limits: STL and safe-decoder cost against no-STL, side by side.

    .venv/bin/python -m offline.planner.compare_limits \
        --before offline/planner/results/results_vsag1.0.json --after offline/planner/results/results.json \
        --out offline/planner/results/limits_1.0_vs_1.4.md

Both inputs are ``offline.planner.evaluate`` outputs over the same splits, seeds and latent draws
(results_vsag1.0.json: the session-7 evaluation at v_sag_max_mps = 1.0; results.json: the current
one). The no-STL model does not depend on the limits (its loss and its selection use no STL term),
so the same file serves both: the script checks its ADE is the same in both runs.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

ORDER = ("zara1", "univ", "eth", "hotel", "zara2")
BASE = ("cv", "cv_sampled", "goal_cs")


def load(p: Path) -> dict:
    return {s["split"]: s for s in json.loads(p.read_text())["splits"]}


def pct(a: float, b: float) -> str:
    return f"{100 * (b / a - 1):+.1f}%"


def r(x: float) -> str:
    return f"{100 * x:.1f}%"


def table(a: dict, b: dict, lo: str, hi: str) -> list[str]:
    L = []
    for name, label in (("stl", "STL (CVAE + STL losses)"), ("safe", "Safe decoder")):
        L.append(f"## {label}")
        L.append("")
        L.append(
            f"| split | ADE / FDE @{lo} | ADE / FDE @{hi} | ADE / FDE vs no-STL @{lo} | ADE / FDE vs no-STL @{hi} | "
            f"vel / heading rate @{lo} | vel / heading rate @{hi} | no-STL vel / heading rate @{hi} | "
            f"beats every baseline @{hi} (best baseline) | feasible oracle ADE @{lo} -> @{hi} |"
        )
        L.append("| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |")
        for s in ORDER:
            ma, mb = a[s]["methods"], b[s]["methods"]
            x, y = ma[name], mb[name]
            na, nb = ma["nostl"], mb["nostl"]
            assert abs(na["ade_best"] - nb["ade_best"]) < 1e-6, (s, "no-STL ADE differs between runs")
            bb_name = min(BASE, key=lambda k: mb[k]["ade_best"])
            bb = mb[bb_name]["ade_best"]
            beats = "yes" if y["ade_best"] < bb else "NO"
            L.append(
                f"| {s} | {x['ade_best']:.3f} / {x['fde_best']:.3f} | {y['ade_best']:.3f} / {y['fde_best']:.3f} | "
                f"{pct(na['ade_best'], x['ade_best'])} / {pct(na['fde_best'], x['fde_best'])} | "
                f"{pct(nb['ade_best'], y['ade_best'])} / {pct(nb['fde_best'], y['fde_best'])} | "
                f"{r(x['vel_rate'])} / {r(x['dtheta_rate'])} | {r(y['vel_rate'])} / {r(y['dtheta_rate'])} | "
                f"{r(nb['vel_rate'])} / {r(nb['dtheta_rate'])} | "
                f"{beats} ({y['ade_best']:.3f} vs {bb_name} {bb:.3f}) | "
                f"{ma['oracle']['ade_best']:.3f} -> {mb['oracle']['ade_best']:.3f} |"
            )
        L.append("")
    L.append("## References at each limit")
    L.append("")
    L.append(
        f"| split | no-STL ADE / FDE | GT vel / heading rate @{lo} | GT vel / heading rate @{hi} | "
        f"feasible oracle ADE / FDE @{lo} | @{hi} | CVM-S clipped ADE @{lo} -> @{hi} | "
        f"STL vel / heading rate cut vs no-STL @{hi} |"
    )
    L.append("| --- | --- | --- | --- | --- | --- | --- | --- |")
    for s in ORDER:
        ma, mb = a[s]["methods"], b[s]["methods"]
        ga, gb = ma["gt"], mb["gt"]
        n, t = mb["nostl"], mb["stl"]
        cut = lambda p, q: f"{100 * (1 - q / p):.1f}%" if p > 0 else "n/a"  # noqa: E731
        L.append(
            f"| {s} | {n['ade_best']:.3f} / {n['fde_best']:.3f} | {r(ga['vel_rate'])} / {r(ga['dtheta_rate'])} | "
            f"{r(gb['vel_rate'])} / {r(gb['dtheta_rate'])} | "
            f"{ma['oracle']['ade_best']:.3f} / {ma['oracle']['fde_best']:.3f} | "
            f"{mb['oracle']['ade_best']:.3f} / {mb['oracle']['fde_best']:.3f} | "
            f"{ma['cv_sampled_feasible']['ade_best']:.3f} -> {mb['cv_sampled_feasible']['ade_best']:.3f} | "
            f"{cut(n['vel_rate'], t['vel_rate'])} / {cut(n['dtheta_rate'], t['dtheta_rate'])} |"
        )
    L.append("")
    return L


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--before", type=Path, required=True)
    ap.add_argument("--after", type=Path, required=True)
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--labels", nargs=2, default=("1.0", "1.4"), help="v_sag_max_mps of each run (m/s)")
    args = ap.parse_args()
    a, b = load(args.before), load(args.after)
    lo, hi = args.labels
    L = [f"# Planner at v_sag_max_mps {lo} vs {hi} (test scenes, same splits, seeds, latent draws)", ""]
    L.append(
        f"Before: `{args.before}`. After: `{args.after}`. Regenerate: `python -m offline.planner.compare_limits "
        f"--before {args.before} --after {args.after} --out {args.out} --labels {lo} {hi}`."
    )
    L.append(
        "ADE / FDE: best-of-20 (m). Change: vs the no-STL model at the same limit (the same no-STL file both times)."
    )
    L.append("Rates: share of all 20 x N sampled paths violating phi_vel / phi_dtheta under that limit.")
    L.append("Baselines: const. velocity, CVM-S, goal-directed (evaluate.py's must-show check).")
    L.append("")
    L += table(a, b, lo, hi)
    args.out.write_text("\n".join(L) + "\n")
    print("\n".join(L))


if __name__ == "__main__":
    main()

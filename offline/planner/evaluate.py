"""Evaluate the committed TorchScript planners and the baselines on the test scenes.

    python -m offline.planner.evaluate --data $ETH_UCY \
        --models services/planner/models --out offline/planner/results

Per split (test part only, every fully observed pedestrian unless ``--min-window-peds 2``):
ADE/FDE best-of-20 and mean over the 20 samples, heading- and velocity-violation rate
(share of all sampled paths with rho < 0) and magnitude (mean -rho over violating
paths), for the ground truth, the baselines (constant velocity deterministic and
sampled, goal-directed constant speed) and each planner file ``{split}_{variant}.pt``
found, all on the same windows and, for the planners, the same latent draws.

Writes ``results.json``, ``results.md`` (tables) and ``fig4a.png`` (the paper's
Fig. 4a violins: ADE, FDE, heading and velocity violation; UNIV and ZARA1; STL vs
no-STL, plus the safe decoder).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import torch  # noqa: E402

from crowd_data.eth_ucy import SPLITS, EgoSamples, load_split  # noqa: E402
from offline.planner.baselines import (  # noqa: E402
    constant_velocity,
    constant_velocity_sampled,
    constant_velocity_sampled_feasible,
    feasible_oracle,
    goal_directed,
)
from offline.planner.metrics import summarize  # noqa: E402
from services.planner.stl import biped_specs  # noqa: E402
from shared.limits import LIMITS_PATH, load_limits  # noqa: E402

VARIANTS = ("nostl", "stl", "safe")
VARIANT_LABEL = {"nostl": "CVAE no-STL (paper L_0)", "stl": "CVAE + STL (paper)", "safe": "CVAE safe decoder (ours)"}
BASELINE_LABEL = {
    "cv": "const. velocity (det.)",
    "cv_sampled": "const. velocity sampled (CVM-S)",
    "goal_cs": "goal-directed const. speed",
    "cv_sampled_feasible": "CVM-S clipped to the limits",
    "gt": "ground truth (reference)",
    "oracle": "feasible oracle: closest STL-satisfying path to GT (reference)",
}


@torch.no_grad()
def run_planner(
    module: torch.jit.ScriptModule, data: EgoSamples, z_std: torch.Tensor, batch_size: int = 512
) -> tuple[torch.Tensor, float]:
    """Samples ``[N, K, 8, 2]`` for every window and the mean inference time per window (ms)."""
    z = z_std * float(module.sample_sigma)
    outs, t = [], 0.0
    for start in range(0, len(data), batch_size):
        idx = np.arange(start, min(start + batch_size, len(data)))
        b = {k: torch.from_numpy(v) for k, v in data.padded_batch(idx).items()}
        t0 = time.perf_counter()
        outs.append(module(b["ego_past"], b["neigh_past"], b["neigh_mask"], b["goal"], z[idx]))
        t += time.perf_counter() - t0
    return torch.cat(outs), 1e3 * t / max(1, len(data))


def evaluate_split(
    data_root: Path,
    split: str,
    models_dir: Path,
    num_samples: int,
    seed: int,
    min_window_peds: int,
    cache_dir: Path | None,
    limits_path: Path = LIMITS_PATH,
    oracle: bool = True,
) -> tuple[dict[str, Any], dict[str, dict[str, np.ndarray]]]:
    data = load_split(data_root, split, "test", cache_dir=cache_dir, min_window_peds=min_window_peds)
    limits = load_limits(limits_path)
    specs = biped_specs(limits)
    fut, past, goal = (torch.from_numpy(getattr(data, k)) for k in ("future", "ego_past", "goal"))
    methods: dict[str, torch.Tensor] = {
        "gt": fut[:, None],
        "cv": torch.from_numpy(constant_velocity(data.ego_past)),
        "cv_sampled": torch.from_numpy(constant_velocity_sampled(data.ego_past, num_samples, seed=seed)),
        "goal_cs": torch.from_numpy(goal_directed(data.ego_past, data.goal)),
        "cv_sampled_feasible": torch.from_numpy(
            constant_velocity_sampled_feasible(data.ego_past, data.goal, limits, num_samples, seed=seed)
        ),
    }
    if oracle:
        methods["oracle"] = feasible_oracle(fut, past, goal, limits)
    info: dict[str, Any] = {}
    gen = torch.Generator().manual_seed(seed)
    z_cache: dict[int, torch.Tensor] = {}
    for variant in VARIANTS:
        path = models_dir / f"{split}_{variant}.pt"
        if not path.exists():
            continue
        extra = {"meta.json": ""}
        module = torch.jit.load(str(path), map_location="cpu", _extra_files=extra)
        zdim = int(module.zdim)
        if zdim not in z_cache:  # same latent draws for every planner of this split
            z_cache[zdim] = torch.randn(len(data), num_samples, zdim, generator=gen)
        methods[variant], ms = run_planner(module, data, z_cache[zdim])
        meta = json.loads(extra["meta.json"] or "{}")
        info[variant] = {
            "file": str(path),
            "bytes": path.stat().st_size,
            "infer_ms_per_window_batched": ms,
            "train_seconds": meta.get("train_seconds"),
            "best_epoch": meta.get("best_epoch"),
        }
    results: dict[str, Any] = {"split": split, "windows": len(data), "methods": {}, "models": info}
    per_window: dict[str, dict[str, np.ndarray]] = {}
    for name, samples in methods.items():
        summary, per = summarize(samples, fut, past, goal, specs)
        results["methods"][name] = summary
        per_window[name] = per
    return results, per_window


def _fmt(m: dict[str, float]) -> str:
    return (
        f"{m['ade_best']:.3f} / {m['fde_best']:.3f} | {m['ade_mean']:.3f} / {m['fde_mean']:.3f} | "
        f"{100 * m['vel_rate']:.1f}% / {m['vel_mag']:.3f} | {100 * m['dtheta_rate']:.1f}% / {m['dtheta_mag']:.3f}"
    )


def _short(path: Path) -> str:
    """Repository-relative when inside the working directory (keeps the table machine-independent)."""
    try:
        return str(Path(path).resolve().relative_to(Path.cwd()))
    except ValueError:
        return str(path)


def _cut(a: float, b: float) -> str:
    return f"{100 * (1 - b / a):.1f}%" if a > 0 else "n/a"


def _delta(a: float, b: float) -> str:
    return f"{100 * (b / a - 1):+.1f}%"


def markdown_table(all_results: list[dict[str, Any]], command: str, limits_path: Path = LIMITS_PATH) -> str:
    lim = load_limits(limits_path)
    lines = [
        "# Planner results (test scenes, leave-one-out)",
        "",
        f"Produced by `{command}`.",
        "",
        "8 observed + 8 predicted steps (0.4 s), K = 20 samples, every fully observed pedestrian of the",
        "held-out scene. Columns: best-of-20 ADE / FDE (m), mean-over-samples ADE / FDE (m), velocity",
        "(phi_vel = phi_sag and phi_lat) violation rate over all sampled paths / mean magnitude over violating",
        "paths (m/s), heading-change (phi_dtheta) violation rate / magnitude (rad).",
        f"Bounds ({_short(limits_path)}): v_sag in [{lim.v_sag_min_mps}, {lim.v_sag_max_mps}] m/s, |v_lat| <= "
        f"{lim.v_lat_max_mps} m/s, |dtheta| < {lim.dtheta_max_rad} rad per {lim.step_time_s} s step.",
        "ETH is listed apart: its steps move ~2.5 m/s at face value (dataset README), so even the ground truth",
        "violates the velocity bounds there.",
        "",
    ]
    for block, splits in (("UNIV, ZARA1, ZARA2, HOTEL", ("univ", "zara1", "zara2", "hotel")), ("ETH", ("eth",))):
        lines += [
            f"## {block}",
            "",
            "| split | method | best-of-20 ADE / FDE | mean ADE / FDE | vel. viol. rate / mag | "
            "heading viol. rate / mag |",
            "| --- | --- | --- | --- | --- | --- |",
        ]
        for r in all_results:
            if r["split"] not in splits:
                continue
            for name, m in r["methods"].items():
                label = VARIANT_LABEL.get(name) or BASELINE_LABEL[name]
                lines.append(f"| {r['split']} ({r['windows']}) | {label} | {_fmt(m)} |")
        lines.append("")
    lines += [
        "## Must-show checks (STL vs no-STL, learned vs baselines)",
        "",
        "Baselines = const. velocity, CVM-S, goal-directed (all free to break the limits). The feasible",
        "oracle is the ground truth's closest path that satisfies both specs: no STL-compliant planner's",
        "best-of-20 ADE can be expected below it.",
        "",
        "| split | vel. rate cut | heading rate cut | best-of-20 ADE change | best-of-20 FDE change | "
        "no-STL beats baselines' ADE | STL beats baselines' ADE | STL ADE vs feasible CVM-S / oracle | "
        "safe: vel / heading rate | safe ADE change |",
        "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    for r in all_results:
        m = r["methods"]
        if "nostl" not in m or "stl" not in m:
            continue
        a, b = m["nostl"], m["stl"]
        best_base = min(m[k]["ade_best"] for k in ("cv", "cv_sampled", "goal_cs"))
        safe = m.get("safe")
        safe_rates = f"{100 * safe['vel_rate']:.1f}% / {100 * safe['dtheta_rate']:.1f}%" if safe else "-"
        safe_ade = _delta(a["ade_best"], safe["ade_best"]) if safe else "-"
        feas = m.get("cv_sampled_feasible", {}).get("ade_best", float("nan"))
        orc = m.get("oracle", {}).get("ade_best", float("nan"))
        lines.append(
            f"| {r['split']} | {_cut(a['vel_rate'], b['vel_rate'])} | {_cut(a['dtheta_rate'], b['dtheta_rate'])} | "
            f"{_delta(a['ade_best'], b['ade_best'])} | {_delta(a['fde_best'], b['fde_best'])} | "
            f"{'yes' if a['ade_best'] < best_base else 'NO'} ({a['ade_best']:.3f} vs {best_base:.3f}) | "
            f"{'yes' if b['ade_best'] < best_base else 'NO'} ({b['ade_best']:.3f} vs {best_base:.3f}) | "
            f"{b['ade_best']:.3f} vs {feas:.3f} / {orc:.3f} | {safe_rates} | {safe_ade} |"
        )
    lines += [
        "",
        "## Averages",
        "",
        "| splits | method | best-of-20 ADE / FDE | mean ADE / FDE | vel. viol. rate / mag | "
        "heading viol. rate / mag |",
        "| --- | --- | --- | --- | --- | --- |",
    ]
    for label, splits in (("4 (no ETH)", ("univ", "zara1", "zara2", "hotel")), ("all 5", SPLITS)):
        rs = [r for r in all_results if r["split"] in splits]
        if len(rs) != len(splits):
            continue
        for name in rs[0]["methods"]:
            if not all(name in r["methods"] for r in rs):
                continue
            avg = {k: float(np.mean([r["methods"][name][k] for r in rs])) for k in rs[0]["methods"][name]}
            lines.append(f"| {label} | {VARIANT_LABEL.get(name) or BASELINE_LABEL[name]} | {_fmt(avg)} |")
    lines += [
        "",
        "## Model files",
        "",
        "| split | variant | size (MB) | best epoch | train time (s, 1 thread) |",
        "| --- | --- | --- | --- | --- |",
    ]
    for r in all_results:
        for v, i in r["models"].items():
            t = i.get("train_seconds")
            lines.append(
                f"| {r['split']} | {v} | {i['bytes'] / 1e6:.2f} | {i.get('best_epoch')} | {t:.0f} |"
                if t is not None
                else f"| {r['split']} | {v} | {i['bytes'] / 1e6:.2f} | - | - |"
            )
    return "\n".join(lines) + "\n"


def violin_figure(per_window: dict[str, dict[str, dict[str, np.ndarray]]], out: Path) -> None:
    """Paper Fig. 4a: ADE, FDE, heading violation, velocity violation; UNIV and ZARA1; STL vs no-STL."""
    panels = (
        ("ade_best", "best-of-20 ADE (m)"),
        ("fde_best", "best-of-20 FDE (m)"),
        ("dtheta_violation", "heading violation (rad)"),
        ("vel_violation", "velocity violation (m/s)"),
    )
    splits = [s for s in ("univ", "zara1") if s in per_window]
    fig, axes = plt.subplots(len(splits), 4, figsize=(16, 3.6 * len(splits)), squeeze=False)
    colors = {"nostl": "tab:red", "stl": "tab:blue", "safe": "tab:green"}
    for r, split in enumerate(splits):
        variants = [v for v in VARIANTS if v in per_window[split]]
        for c, (key, title) in enumerate(panels):
            ax = axes[r][c]
            data = [per_window[split][v][key] for v in variants]
            parts = ax.violinplot(data, showmedians=True, showextrema=False)
            for body, v in zip(parts["bodies"], variants):
                body.set_facecolor(colors[v])
                body.set_alpha(0.6)
            ax.set_xticks(
                range(1, len(variants) + 1), [{"nostl": "no STL", "stl": "STL", "safe": "safe"}[v] for v in variants]
            )
            ax.set_title(f"{split.upper()}: {title}")
            ax.grid(axis="y", alpha=0.3)
    fig.tight_layout()
    fig.savefig(out, dpi=110)
    plt.close(fig)


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description="Evaluate planners and baselines on the ETH/UCY test scenes.")
    ap.add_argument("--data", required=True, type=Path)
    ap.add_argument("--models", type=Path, default=Path("services/planner/models"))
    ap.add_argument("--out", type=Path, default=Path("offline/planner/results"))
    ap.add_argument("--splits", nargs="+", default=list(SPLITS), choices=SPLITS)
    ap.add_argument("--samples", type=int, default=20)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--min-window-peds", type=int, default=1, help="2 = Social-GAN's window rule")
    ap.add_argument("--cache-dir", type=Path, default=None)
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--no-oracle", action="store_true", help="skip the feasible-oracle reference row (slow)")
    ap.add_argument("--limits", type=Path, default=LIMITS_PATH, help="STL bounds (default shared/limits.toml)")
    args = ap.parse_args(argv)
    torch.set_num_threads(args.threads)
    args.out.mkdir(parents=True, exist_ok=True)
    all_results, per_window = [], {}
    for split in args.splits:
        t0 = time.perf_counter()
        res, per = evaluate_split(
            args.data,
            split,
            args.models,
            args.samples,
            args.seed,
            args.min_window_peds,
            args.cache_dir,
            args.limits,
            oracle=not args.no_oracle,
        )
        all_results.append(res)
        per_window[split] = per
        m = res["methods"]
        print(
            f"{split}: {res['windows']} windows, "
            + ", ".join(
                f"{k} {v['ade_best']:.3f}/{v['fde_best']:.3f} vel {v['vel_rate']:.3f} dth {v['dtheta_rate']:.3f}"
                for k, v in m.items()
            )
            + f" ({time.perf_counter() - t0:.0f}s)",
            flush=True,
        )
    command = "python -m offline.planner.evaluate " + " ".join(sys.argv[1:] if argv is None else argv)
    (args.out / "results.json").write_text(json.dumps({"command": command, "splits": all_results}, indent=1))
    (args.out / "results.md").write_text(markdown_table(all_results, command, args.limits))
    violin_figure(per_window, args.out / "fig4a.png")
    print(f"wrote {args.out}/results.md, results.json, fig4a.png")


if __name__ == "__main__":
    main()

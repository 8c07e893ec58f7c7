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
import dataclasses
import json
import os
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
    goal_directed_sampled,
    social_force,
)
from offline.planner.deployed import deploy, person_groups  # noqa: E402
from offline.planner.metrics import summarize  # noqa: E402
from offline.planner.tune_baselines import (  # noqa: E402
    FORCE_NEIGHBOURS,
    force_params,
    tune_goal_directed,
    tune_social_force,
    val_subset,
)
from offline.stats import Estimate, bootstrap_mean, fmt_ci  # noqa: E402
from services.planner.selection import SELECTION_RULES  # noqa: E402
from services.planner.stl import biped_specs  # noqa: E402
from shared.limits import LIMITS_PATH, load_limits  # noqa: E402

VARIANTS = ("nostl", "stl", "safe")
VARIANT_LABEL = {"nostl": "CVAE no-STL (paper L_0)", "stl": "CVAE + STL (paper)", "safe": "CVAE safe decoder (ours)"}
BASELINE_LABEL = {
    "cv": "const. velocity (det.)",
    "cv_sampled": "const. velocity sampled (CVM-S)",
    "goal_cs": "goal-directed const. speed",
    "cv_sampled_feasible": "CVM-S clipped to the limits",
    "goal_sampled": "goal-aware CVM-S (tuned on val)",
    "social_force": "goal-aware social force, sampled (tuned on val)",
    "gt": "ground truth (reference)",
    "oracle": "feasible oracle: closest STL-satisfying path to GT (reference)",
}


#: the rule the run-time wrapper uses (services/planner/config.toml ``selection``), the main table's
DEPLOYED_RULE = "mode"
#: methods scored as references, not as predictors (no deployed path)
REFERENCES = ("gt", "oracle")
FORCE_BATCH = 2048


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
    val = val_subset(data_root, split, cache_dir, seed)
    tuning = {
        "goal_sampled": tune_goal_directed(val, num_samples, seed),
        "social_force": tune_social_force(val, num_samples, seed, limits.step_time_s),
    }
    gbest = tuning["goal_sampled"]["best"]
    methods: dict[str, torch.Tensor] = {
        "gt": fut[:, None],
        "cv": torch.from_numpy(constant_velocity(data.ego_past)),
        "cv_sampled": torch.from_numpy(constant_velocity_sampled(data.ego_past, num_samples, seed=seed)),
        "goal_cs": torch.from_numpy(goal_directed(data.ego_past, data.goal)),
        "cv_sampled_feasible": torch.from_numpy(
            constant_velocity_sampled_feasible(data.ego_past, data.goal, limits, num_samples, seed=seed)
        ),
        "goal_sampled": torch.from_numpy(
            goal_directed_sampled(
                data.ego_past, data.goal, num_samples, gbest["sigma_heading_deg"], gbest["sigma_speed"], seed=seed
            )
        ),
        "social_force": torch.from_numpy(
            _social_force_batched(data, force_params(tuning["social_force"]), limits.step_time_s, num_samples, seed)
        ),
    }
    if oracle:
        methods["oracle"] = feasible_oracle(fut, past, goal, limits)
    # each sampled method's mode path (a deployed-path candidate): its noiseless version
    mode: dict[str, np.ndarray] = {
        "cv_sampled": methods["cv"][:, 0].numpy(),
        "goal_sampled": methods["goal_cs"][:, 0].numpy(),
        "cv_sampled_feasible": constant_velocity_sampled_feasible(
            data.ego_past, data.goal, limits, 1, sigma_deg=0.0, seed=seed
        )[:, 0],
        "social_force": _social_force_batched(
            data,
            dataclasses.replace(force_params(tuning["social_force"]), sigma_heading_deg=0.0, sigma_speed=0.0),
            limits.step_time_s,
            1,
            seed,
        )[:, 0],
    }
    info: dict[str, Any] = {}
    val_rules: dict[str, dict[str, float]] = {}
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
        mode[variant] = run_planner(module, data, torch.zeros(len(data), 1, zdim))[0][:, 0].numpy()
        val_rules[variant] = _rules_on(module, val, specs, num_samples, seed)
        meta = json.loads(extra["meta.json"] or "{}")
        info[variant] = {
            "file": str(path),
            "bytes": path.stat().st_size,
            "infer_ms_per_window_batched": ms,
            "train_seconds": meta.get("train_seconds"),
            "best_epoch": meta.get("best_epoch"),
        }
    groups = person_groups(data)
    results: dict[str, Any] = {
        "split": split,
        "windows": len(data),
        "people": int(len(np.unique(groups))),
        "methods": {},
        "ci": {},
        "deployed": {},
        "tuning": tuning,
        "val_rules": val_rules,
        "models": info,
    }
    per_window: dict[str, dict[str, np.ndarray]] = {}
    for name, samples in methods.items():
        summary, per = summarize(samples, fut, past, goal, specs)
        results["methods"][name] = summary
        results["ci"][name] = _intervals(per, samples.shape[1], groups)
        per_window[name] = per
        if name in REFERENCES:
            continue
        chosen = deploy(samples, data, specs, SELECTION_RULES, mode.get(name))
        results["deployed"][name] = {r: d.summary(groups) for r, d in chosen.items()}
        per["deployed_ade"] = chosen[DEPLOYED_RULE].ade
    return results, per_window


def _rules_on(module: torch.jit.ScriptModule, val: EgoSamples, specs, num_samples: int, seed: int) -> dict[str, float]:
    """Deployed ADE of every selection rule on the val subset: the rule is chosen here, not on test."""
    zdim = int(module.zdim)
    z = torch.randn(len(val), num_samples, zdim, generator=torch.Generator().manual_seed(seed))
    samples, _ = run_planner(module, val, z)
    mode = run_planner(module, val, torch.zeros(len(val), 1, zdim))[0][:, 0].numpy()
    return {r: float(d.ade.mean()) for r, d in deploy(samples, val, specs, SELECTION_RULES, mode).items()}


def _social_force_batched(data: EgoSamples, params, step_time_s: float, num_samples: int, seed: int) -> np.ndarray:
    """The social force baseline over every window, in batches (its pairwise forces are [B, K, M])."""
    out = []
    for start in range(0, len(data), FORCE_BATCH):
        idx = np.arange(start, min(start + FORCE_BATCH, len(data)))
        b = data.padded_batch(idx, max_neighbours=FORCE_NEIGHBOURS)
        out.append(
            social_force(
                data.ego_past[idx],
                data.goal[idx],
                b["neigh_past"],
                b["neigh_mask"],
                params,
                step_time_s,
                num_samples,
                seed + start,
            )
        )
    return np.concatenate(out)


def _intervals(per: dict[str, np.ndarray], k: int, groups: np.ndarray) -> dict[str, dict[str, float]]:
    """Cluster-bootstrap intervals (one cluster per person) of best-of-K errors and sample violation rates."""
    out = {key: bootstrap_mean(per[key], groups).as_dict() for key in ("ade_best", "fde_best")}
    for name in ("vel", "dtheta"):
        per_window_rate = (per[f"{name}_violation"].reshape(-1, k) > 0).mean(axis=1)
        out[f"{name}_rate"] = bootstrap_mean(per_window_rate, groups).as_dict()
    return out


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


def _portable(arg: str) -> str:
    """A command-line argument as the results file shows it: the dataset root as ``$ETH_UCY`` when
    that variable names it (no machine's absolute path in a committed table)."""
    root = os.environ.get("ETH_UCY")
    if root and Path(arg).exists() and Path(arg).resolve() == Path(root).resolve():
        return "$ETH_UCY"
    return arg


def _cut(a: float, b: float) -> str:
    return f"{100 * (1 - b / a):.1f}%" if a > 0 else "n/a"


def _delta(a: float, b: float) -> str:
    return f"{100 * (b / a - 1):+.1f}%"


def markdown_table(all_results: list[dict[str, Any]], command: str, limits_path: Path = LIMITS_PATH) -> str:
    lim = load_limits(limits_path)
    lines = [
        "# Planner results (test scenes, leave-one-out)",
        "",
        "Machine and load: this project's 2-vCPU VM (the slow end of its kind), CPU only. ADE/FDE and violation",
        "rates do not depend on the machine (seeded sampling); the latency figures in offline/planner/STATUS.md",
        "state their own load.",
        "",
        f"Produced by `{command}`.",
        "",
        f"Limits: {_short(limits_path)} (v_sag_max_mps = {lim.v_sag_max_mps}); the STL and safe-decoder models were",
        "trained on them, the no-STL models do not depend on them. The same table at 1.0 m/s: limits_1.0_vs_1.4.md.",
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
    lines += deployed_tables(all_results)
    for block, splits in (("UNIV, ZARA1, ZARA2, HOTEL", ("univ", "zara1", "zara2", "hotel")), ("ETH", ("eth",))):
        lines += [
            f"## All samples: {block}",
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
        "Baselines = const. velocity, CVM-S, goal-directed, goal-aware CVM-S, social force (all free to break",
        "the limits). The feasible",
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
        best_base = min(
            m[k]["ade_best"] for k in ("cv", "cv_sampled", "goal_cs", "goal_sampled", "social_force") if k in m
        )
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


def _ci(d: dict[str, float], scale: float = 1.0, digits: int = 3, rate: bool = False) -> str:
    return fmt_ci(Estimate(d["value"], d["lo"], d["hi"], int(d["n"])), scale, digits, rate)


def _label(name: str) -> str:
    return VARIANT_LABEL.get(name) or BASELINE_LABEL[name]


#: predictors the learned planners are held against (the references and the limit-breaking
#: deterministic ones are in the all-samples table)
COMPETITORS = ("cv", "cv_sampled", "goal_cs", "cv_sampled_feasible", "goal_sampled", "social_force")


def deployed_tables(all_results: list[dict[str, Any]]) -> list[str]:
    """The deployed path next to best-of-20, the selection rules, and learned vs baselines on it."""
    lines = [
        f"## Deployed path vs best-of-20 (selection rule `{DEPLOYED_RULE}`, the planner service's)",
        "",
        "Deployed = the one path the run-time wrapper gives the MPC, chosen without the ground truth",
        "(services/planner/selection.py: least STL violation, then the rule; deterministic methods: their",
        "path). Brackets: 95 % cluster-bootstrap intervals (2000 resamples of whole pedestrian tracks, whose",
        "windows overlap). Violated: share of windows whose deployed path breaks the spec.",
        "",
        "| split (windows / people) | method | best-of-20 ADE | best-of-20 FDE | deployed ADE | deployed FDE | "
        "deployed: vel. violated % | deployed: heading violated % | all samples: vel. / heading viol. % |",
        "| --- | --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    for r in all_results:
        for name, ci in r.get("ci", {}).items():
            dep = r.get("deployed", {}).get(name, {}).get(DEPLOYED_RULE)
            cells = [_ci(ci["ade_best"]), _ci(ci["fde_best"])]
            if dep:
                cells += [
                    _ci(dep["ade"]),
                    _ci(dep["fde"]),
                    _ci(dep["vel_rate"], 100, 1, True),
                    _ci(dep["dtheta_rate"], 100, 1, True),
                ]
            else:
                cells += ["(reference)"] * 4
            cells.append(f"{100 * ci['vel_rate']['value']:.1f} / {100 * ci['dtheta_rate']['value']:.1f}")
            lines.append(
                f"| {r['split']} ({r['windows']} / {r.get('people', '-')}) | {_label(name)} | {' | '.join(cells)} |"
            )
    lines += [
        "",
        "## Selection rules compared (deployed ADE / FDE in m, share of windows violating any spec)",
        "",
        "goal: endpoint closest to the goal (the earlier rule); medoid: least mean distance to the",
        "other kept candidates; density: highest Gaussian kernel density (0.3 m); mode: the method's mode",
        "path (CVAE: decode of z = 0; sampled baselines: their noiseless path) if it is kept, else the medoid;",
        "crowd: medoid of the candidates keeping 0.55 m from every neighbour's constant-velocity prediction.",
        "Candidates: the K samples, the mode path, the two arrival paths near the goal; every rule first",
        "keeps the least-violating ones. Deterministic baselines have one path: every rule returns it.",
        "",
        "| split | method | " + " | ".join(SELECTION_RULES) + " |",
        "| --- | --- | " + " | ".join("---" for _ in SELECTION_RULES) + " |",
    ]
    for r in all_results:
        for name, per_rule in r.get("deployed", {}).items():
            if name not in VARIANTS and name not in (
                "cv_sampled",
                "cv_sampled_feasible",
                "goal_sampled",
                "social_force",
            ):
                continue
            cells = []
            for rule in SELECTION_RULES:
                d = per_rule.get(rule)
                cells.append(
                    f"{d['ade']['value']:.3f} / {d['fde']['value']:.3f} ({100 * d['any_rate']['value']:.1f} %)"
                    if d
                    else "-"
                )
            lines.append(f"| {r['split']} | {_label(name)} | {' | '.join(cells)} |")
    lines += [
        "",
        f"## Learned planners vs every baseline on the deployed path (`{DEPLOYED_RULE}`)",
        "",
        "Best baseline = the lowest deployed ADE among " + ", ".join(_label(c) for c in COMPETITORS) + ".",
        "A planner wins where its deployed ADE interval lies wholly below the best baseline's value.",
        "",
        "| split | best baseline: deployed ADE (violating windows %) | no-STL | STL | safe |",
        "| --- | --- | --- | --- | --- |",
    ]
    for r in all_results:
        dep = r.get("deployed", {})
        base = [(dep[c][DEPLOYED_RULE], c) for c in COMPETITORS if c in dep]
        if not base:
            continue
        best, which = min(base, key=lambda b: b[0]["ade"]["value"])
        cells = []
        for v in VARIANTS:
            d = dep.get(v, {}).get(DEPLOYED_RULE)
            if not d:
                cells.append("-")
                continue
            verdict = (
                "wins"
                if d["ade"]["hi"] < best["ade"]["value"]
                else ("loses" if d["ade"]["lo"] > best["ade"]["value"] else "tie")
            )
            cells.append(f"{d['ade']['value']:.3f} ({100 * d['any_rate']['value']:.1f} %): {verdict}")
        lines.append(
            f"| {r['split']} | {_label(which)}: {best['ade']['value']:.3f} ({100 * best['any_rate']['value']:.1f} %) | "
            + " | ".join(cells)
            + " |"
        )
    lines += [
        "",
        "## The rule, chosen on val (deployed ADE in m on the val subset; lowest in bold)",
        "",
        "| split | planner | " + " | ".join(SELECTION_RULES) + " |",
        "| --- | --- | " + " | ".join("---" for _ in SELECTION_RULES) + " |",
    ]
    for r in all_results:
        for v, per_rule in r.get("val_rules", {}).items():
            low = min(per_rule.values())
            cells = [f"**{a:.3f}**" if a == low else f"{a:.3f}" for a in (per_rule[k] for k in SELECTION_RULES)]
            lines.append(f"| {r['split']} | {_label(v)} | {' | '.join(cells)} |")
    lines += ["", "## Baseline noise tuned on val (best-of-20 ADE on a seeded val subset)", ""]
    lines += ["| split | val windows | goal-aware CVM-S | social force |", "| --- | --- | --- | --- |"]
    for r in all_results:
        t = r.get("tuning")
        if not t:
            continue
        g, f = t["goal_sampled"]["best"], t["social_force"]["best"]
        lines.append(
            f"| {r['split']} | {t['goal_sampled']['val_windows']} | heading {g['sigma_heading_deg']} deg, speed "
            f"{g['sigma_speed']}: {g['val_ade_best']:.3f} m | heading {f['sigma_heading_deg']} deg, speed "
            f"{f['sigma_speed']}, tau {f['relaxation_s']} s: {f['val_ade_best']:.3f} m |"
        )
    return lines + [""]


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
    command = "python -m offline.planner.evaluate " + " ".join(
        _portable(a) for a in (sys.argv[1:] if argv is None else argv)
    )
    (args.out / "results.json").write_text(json.dumps({"command": command, "splits": all_results}, indent=1))
    (args.out / "results.md").write_text(markdown_table(all_results, command, args.limits))
    violin_figure(per_window, args.out / "fig4a.png")
    print(f"wrote {args.out}/results.md, results.json, fig4a.png")


if __name__ == "__main__":
    main()

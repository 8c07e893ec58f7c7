"""Train the CVAE planner on one leave-one-out split (CPU-friendly, seeded, resumable).

    python -m offline.planner.train --data $ETH_UCY --split zara1            # with STL
    python -m offline.planner.train --data $ETH_UCY --split zara1 --no-stl   # paper's L_0 only
    python -m offline.planner.train --data ... --split zara1 --decoder safe --no-stl    # safe by construction

Loss (paper Sec. II-B/C): ``L = KL + endpoint + average trajectory + a1 L_dtheta + a2 L_vel``
with ``L_vel = ReLU(-rho(phi_vel))`` and ``L_dtheta = ReLU(-rho(phi_dtheta))``. The STL
terms are applied to the posterior reconstruction (as in the paper) and, beyond the
paper, to ``prior_samples`` paths decoded from z ~ N(0, sigma^2): those are what the
planner emits at run time.

Model selection uses the validation part only (never test): best-of-20 ADE on a
fixed val subset with fixed latent draws; with the STL terms on, only among epochs
(then sampling sigmas) whose val violation rates are <= 5% (``validation_score``).
Every epoch writes ``checkpoint.pt``; ``--resume`` continues from it bit-for-bit
(RNG states included). The end writes ``best.pt``,
``metrics.json`` and, with ``--export``, the TorchScript planner.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import os
import time
from pathlib import Path
from typing import Any

import numpy as np
import torch
from tqdm import tqdm

from crowd_data.eth_ucy import EgoSamples, load_split
from offline.planner.export import REPO_ROOT, export_planner
from offline.planner.metrics import summarize
from offline.planner.model import ModelConfig, SocialCVAE
from services.planner.stl import biped_specs, path_signals, reference_heading, stl_losses
from shared.limits import LIMITS_PATH, load_limits


@dataclasses.dataclass(frozen=True)
class TrainConfig:
    split: str
    use_stl: bool = True
    decoder: str = "free"
    epochs: int = 40
    batch_size: int = 256
    lr: float = 1e-3
    lr_final_frac: float = 0.1  # cosine decay to lr * this
    kl_weight: float = 0.1  # PECNet uses 1 on scaled data; in meters 1 collapses the posterior (KL -> 0)
    a1_dtheta: float = 20.0
    a2_vel: float = 20.0
    stl_margin: float = 0.05  # train-time bound tightening (fraction of each range); eval uses 0
    stl_soft_k: float | None = None  # None = exact min (STLCG default); else soft-min temperature
    prior_samples: int = 2  # prior paths per window that the STL terms also see
    # STL weights ramp linearly from 0 over the first epochs: applied at full weight to an
    # untrained decoder they can win before the data terms and collapse it to one
    # input-independent path (seen on the univ split).
    stl_warmup_epochs: float = 5.0
    # Heading robustness has gradient ~1/|step| for short steps: clip the global norm so one
    # near-stationary path cannot blow up an Adam step.
    grad_clip: float = 0.0  # 0 = off
    # L_dtheta on the cone form of phi_dtheta (same satisfaction, robustness in m, bounded
    # gradients; see services.planner.stl.path_signals). False = the angle form (rad), as in the paper.
    heading_cone_loss: bool = True
    max_neighbours: int = 32
    mirror_augment: bool = True  # reflect scenes left/right (the model is already rotation invariant)
    val_windows: int = 2000
    # Test-time z ~ N(0, sigma^2): after training, sigma is picked from these on val (same score).
    sigma_candidates: tuple[float, ...] = (1.0, 1.3, 1.6, 2.0, 2.5, 3.0)
    # STL runs: epochs and sigma are chosen among those with val violation rates <= this.
    max_val_violation_rate: float = 0.05
    seed: int = 0


def _repo_relative(path: str | Path) -> str:
    """A path as recorded in checkpoints and models: relative to the repository when inside it."""
    p = Path(path).resolve()
    return str(p.relative_to(REPO_ROOT)) if p.is_relative_to(REPO_ROOT) else str(path)


def _batch_tensors(data: EgoSamples, idx: np.ndarray, max_neighbours: int) -> dict[str, torch.Tensor]:
    return {k: torch.from_numpy(v) for k, v in data.padded_batch(idx, max_neighbours).items()}


def _mirror(batch: dict[str, torch.Tensor], flip: torch.Tensor) -> dict[str, torch.Tensor]:
    """Reflect y for the windows where ``flip`` is set (a mirrored crowd is an equally valid crowd)."""
    sign = torch.where(flip, -1.0, 1.0)
    out = dict(batch)
    for k in ("ego_past", "future", "neigh_past", "goal"):
        v = batch[k].clone()
        shape = [-1] + [1] * (v.dim() - 2)
        v[..., 1] = v[..., 1] * sign.view(shape)
        out[k] = v
    return out


def loss_terms(
    model: SocialCVAE,
    batch: dict[str, torch.Tensor],
    cfg: TrainConfig,
    specs: Any,
    gen: torch.Generator,
    stl_scale: float = 1.0,
) -> dict[str, torch.Tensor]:
    B = batch["ego_past"].shape[0]
    z_prior = None
    if cfg.use_stl and cfg.prior_samples > 0:
        z_prior = model.cfg.sample_sigma * torch.randn(B, cfg.prior_samples, model.cfg.zdim, generator=gen)
    out = model(batch["ego_past"], batch["neigh_past"], batch["neigh_mask"], batch["goal"], batch["future"], z_prior)
    se = ((out["recon"] - batch["future"]) ** 2).sum(dim=-1)  # [B, T]
    mu, logvar = out["mu"], out["logvar"]
    terms = {
        "kl": (-0.5 * (1 + logvar - mu.pow(2) - logvar.exp()).sum(dim=-1)).mean(),
        "endpoint": se[:, -1].mean(),
        "traj": se.mean(),
    }
    total = cfg.kl_weight * terms["kl"] + terms["endpoint"] + terms["traj"]
    if cfg.use_stl:
        heading0 = reference_heading(batch["ego_past"], batch["goal"])
        dt = specs.limits.step_time_s
        cone = specs.dtheta_cone_rad if cfg.heading_cone_loss else None
        l_vel, l_th = stl_losses(
            path_signals(out["recon"], heading0, dt, cone_half_angle_rad=cone), specs, cfg.heading_cone_loss
        )
        terms["l_vel"], terms["l_dtheta"] = l_vel.mean(), l_th.mean()
        if z_prior is not None:
            h = heading0[:, None].expand(B, cfg.prior_samples)
            pv, pt = stl_losses(
                path_signals(out["prior"], h, dt, cone_half_angle_rad=cone), specs, cfg.heading_cone_loss
            )
            terms["l_vel"] = 0.5 * (terms["l_vel"] + pv.mean())
            terms["l_dtheta"] = 0.5 * (terms["l_dtheta"] + pt.mean())
        total = total + stl_scale * (cfg.a1_dtheta * terms["l_dtheta"] + cfg.a2_vel * terms["l_vel"])
    terms["total"] = total
    return terms


@torch.no_grad()
def evaluate_samples(
    model: SocialCVAE,
    data: EgoSamples,
    num_samples: int = 20,
    seed: int = 1234,
    batch_size: int = 1024,
    max_neighbours: int | None = None,
) -> torch.Tensor:
    """``[N, K, 8, 2]`` sampled paths with fixed latent draws (same seed = same paths)."""
    model.eval()
    gen = torch.Generator().manual_seed(seed)
    outs = []
    for start in range(0, len(data), batch_size):
        idx = np.arange(start, min(start + batch_size, len(data)))
        b = _batch_tensors(data, idx, max_neighbours or 10**9)
        z = model.planner.sample_sigma * torch.randn(len(idx), num_samples, model.cfg.zdim, generator=gen)
        outs.append(model.planner(b["ego_past"], b["neigh_past"], b["neigh_mask"], b["goal"], z))
    return torch.cat(outs)


def validation_score(metrics: dict[str, float], use_stl: bool, max_rate: float) -> float:
    """Lower is better. Without STL: val best-of-20 ADE. With STL, a constrained choice: the ADE
    if both val violation rates are <= ``max_rate``, else ``100 + rates`` (any compliant candidate
    beats every non-compliant one; among non-compliant ones the fewest violations win)."""
    if not use_stl or max(metrics["vel_rate"], metrics["dtheta_rate"]) <= max_rate:
        return metrics["ade_best"]
    return 100.0 + metrics["vel_rate"] + metrics["dtheta_rate"]


def train(
    cfg: TrainConfig,
    data_root: Path,
    run_dir: Path,
    model_cfg: ModelConfig,
    resume: bool = False,
    cache_dir: Path | None = None,
    progress: bool = True,
    stop_after: int | None = None,
    limits_path: Path = LIMITS_PATH,
) -> dict[str, Any]:
    """Train (or, with ``resume``, continue) one model; ``stop_after`` ends this run after that many epochs."""
    torch.manual_seed(cfg.seed)
    run_dir.mkdir(parents=True, exist_ok=True)
    limits = load_limits(limits_path)
    train_specs = biped_specs(limits, soft_k=cfg.stl_soft_k, margin=cfg.stl_margin)
    eval_specs = biped_specs(limits)
    t0 = time.perf_counter()
    train_data = load_split(data_root, cfg.split, "train", cache_dir=cache_dir)
    val_data = load_split(data_root, cfg.split, "val", cache_dir=cache_dir)
    val_idx = np.random.default_rng(cfg.seed).permutation(len(val_data))[: cfg.val_windows]
    val_sub = val_data.select(np.sort(val_idx))
    val_t = {k: torch.from_numpy(getattr(val_sub, k)) for k in ("future", "ego_past", "goal")}

    model = SocialCVAE(model_cfg, limits)
    opt = torch.optim.Adam(model.parameters(), lr=cfg.lr)
    steps_per_epoch = math.ceil(len(train_data) / cfg.batch_size)
    total_steps = cfg.epochs * steps_per_epoch

    def lr_at(step: int) -> float:
        frac = cfg.lr_final_frac + (1 - cfg.lr_final_frac) * 0.5 * (1 + math.cos(math.pi * step / total_steps))
        return cfg.lr * frac

    gen = torch.Generator().manual_seed(cfg.seed)
    state: dict[str, Any] = {"epoch": 0, "best_score": math.inf, "best_epoch": -1, "history": [], "train_s": 0.0}
    ckpt_path = run_dir / "checkpoint.pt"
    if resume and ckpt_path.exists():
        ckpt = torch.load(ckpt_path, map_location="cpu", weights_only=True)
        if ckpt["train_config"] != dataclasses.asdict(cfg):
            raise ValueError(f"{ckpt_path}: saved with a different TrainConfig; use a new --out or drop --resume")
        model.load_state_dict(ckpt["model"])
        opt.load_state_dict(ckpt["optimizer"])
        gen.set_state(ckpt["generator"])
        torch.set_rng_state(ckpt["torch_rng"])
        state = ckpt["state"]
        print(f"resumed {ckpt_path} at epoch {state['epoch']}")

    def save(path: Path, best_only: bool = False) -> None:
        payload: dict[str, Any] = {
            "model": model.state_dict(),
            "model_config": dataclasses.asdict(model_cfg),
            "train_config": dataclasses.asdict(cfg),
            "meta": {
                "split": cfg.split,
                "use_stl": cfg.use_stl,
                "decoder": model_cfg.decoder,
                "limits_file": _repo_relative(limits_path),
            },
        }
        if not best_only:
            payload.update(optimizer=opt.state_dict(), generator=gen.get_state(), torch_rng=torch.get_rng_state())
            payload["state"] = state
        tmp = path.with_suffix(".tmp")
        torch.save(payload, tmp)
        os.replace(tmp, path)

    last_epoch = cfg.epochs if stop_after is None else min(cfg.epochs, state["epoch"] + stop_after)
    for epoch in range(state["epoch"], last_epoch):
        e0 = time.perf_counter()
        model.train()
        perm = torch.randperm(len(train_data), generator=gen).numpy()
        sums: dict[str, float] = {}
        bar = tqdm(
            range(steps_per_epoch),
            desc=f"{cfg.split} ep {epoch + 1}/{cfg.epochs}",
            disable=not progress,
            mininterval=2.0,
            leave=False,
        )
        for i in bar:
            idx = perm[i * cfg.batch_size : (i + 1) * cfg.batch_size]
            batch = _batch_tensors(train_data, idx, cfg.max_neighbours)
            if cfg.mirror_augment:
                batch = _mirror(batch, torch.rand(len(idx), generator=gen) < 0.5)
            for g in opt.param_groups:
                g["lr"] = lr_at(epoch * steps_per_epoch + i)
            progress_epochs = epoch + i / steps_per_epoch
            stl_scale = min(1.0, progress_epochs / cfg.stl_warmup_epochs) if cfg.stl_warmup_epochs > 0 else 1.0
            terms = loss_terms(model, batch, cfg, train_specs, gen, stl_scale)
            opt.zero_grad(set_to_none=True)
            terms["total"].backward()
            if cfg.grad_clip > 0:
                terms["grad_norm"] = torch.nn.utils.clip_grad_norm_(model.parameters(), cfg.grad_clip)
            opt.step()
            for k, v in terms.items():
                sums[k] = sums.get(k, 0.0) + float(v.detach())
            if i % 20 == 0:
                bar.set_postfix(loss=f"{sums['total'] / (i + 1):.3f}")
        samples = evaluate_samples(model, val_sub, seed=cfg.seed + 1)
        val, _ = summarize(samples, val_t["future"], val_t["ego_past"], val_t["goal"], eval_specs)
        score = validation_score(val, cfg.use_stl, cfg.max_val_violation_rate)
        state["train_s"] += time.perf_counter() - e0
        row = {
            "epoch": epoch + 1,
            **{f"train_{k}": v / steps_per_epoch for k, v in sums.items()},
            **{f"val_{k}": v for k, v in val.items()},
            "val_score": score,
            "elapsed_s": state["train_s"],
        }
        state["history"].append(row)
        improved = score < state["best_score"]
        if improved:
            state["best_score"], state["best_epoch"] = score, epoch + 1
            save(run_dir / "best.pt", best_only=True)
        state["epoch"] = epoch + 1
        save(ckpt_path)
        print(
            f"[{cfg.split} {'stl' if cfg.use_stl else 'nostl'} {model_cfg.decoder}] epoch {epoch + 1}/{cfg.epochs} "
            f"loss {row['train_total']:.3f} val minADE {val['ade_best']:.3f} minFDE {val['fde_best']:.3f} "
            f"vel {val['vel_rate']:.3f} dth {val['dtheta_rate']:.3f} {'*' if improved else ''} "
            f"({state['train_s']:.0f}s)",
            flush=True,
        )

    best = state["history"][state["best_epoch"] - 1]
    sigma_scores: dict[str, float] = {}
    if state["epoch"] == cfg.epochs and cfg.sigma_candidates:
        best_ckpt = torch.load(run_dir / "best.pt", map_location="cpu", weights_only=True)
        model.load_state_dict(best_ckpt["model"])
        for sigma in cfg.sigma_candidates:
            model.planner.sample_sigma = float(sigma)
            samples = evaluate_samples(model, val_sub, seed=cfg.seed + 1)
            val, _ = summarize(samples, val_t["future"], val_t["ego_past"], val_t["goal"], eval_specs)
            sigma_scores[f"{sigma:g}"] = validation_score(val, cfg.use_stl, cfg.max_val_violation_rate)
        chosen = float(min(sigma_scores, key=sigma_scores.get))
        best_ckpt["model_config"] = {**best_ckpt["model_config"], "sample_sigma": chosen}
        torch.save(best_ckpt, run_dir / "best.pt")
    metrics = {
        "split": cfg.split,
        "train_config": dataclasses.asdict(cfg),
        "model_config": dataclasses.asdict(model_cfg),
        "train_windows": len(train_data),
        "val_windows_used": len(val_sub),
        "best_epoch": state["best_epoch"],
        "best_val": {k[4:]: v for k, v in best.items() if k.startswith("val_")},
        "val_score_by_sigma": sigma_scores,
        "train_seconds": state["train_s"],
        "wall_seconds_this_run": time.perf_counter() - t0,
        "torch_threads": torch.get_num_threads(),
        "history": state["history"],
    }
    (run_dir / "metrics.json").write_text(json.dumps(metrics, indent=1))
    return metrics


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description="Train the STL-CVAE planner on one ETH/UCY split.")
    ap.add_argument("--data", required=True, type=Path, help="dataset root holding eth/ hotel/ univ/ zara1/ zara2/")
    ap.add_argument("--split", required=True, choices=("eth", "hotel", "univ", "zara1", "zara2"))
    ap.add_argument("--no-stl", action="store_true", help="train with L_0 only (paper's baseline)")
    ap.add_argument("--decoder", choices=("free", "safe"), default="free")
    ap.add_argument("--epochs", type=int, default=TrainConfig.epochs)
    ap.add_argument("--batch-size", type=int, default=TrainConfig.batch_size)
    ap.add_argument("--lr", type=float, default=TrainConfig.lr)
    ap.add_argument("--kl-weight", type=float, default=TrainConfig.kl_weight)
    ap.add_argument("--a1", type=float, default=TrainConfig.a1_dtheta, help="weight of L_dtheta")
    ap.add_argument("--a2", type=float, default=TrainConfig.a2_vel, help="weight of L_vel")
    ap.add_argument("--stl-margin", type=float, default=TrainConfig.stl_margin)
    ap.add_argument("--stl-soft-k", type=float, default=None)
    ap.add_argument(
        "--max-val-violation-rate",
        type=float,
        default=TrainConfig.max_val_violation_rate,
        help="STL runs: select epochs/sigma only among those with val violation rates <= this",
    )
    ap.add_argument("--grad-clip", type=float, default=TrainConfig.grad_clip, help="global norm clip (0 = off)")
    ap.add_argument(
        "--heading-angle-loss",
        action="store_true",
        help="L_dtheta on the angle form of phi_dtheta (paper) instead of the cone form",
    )
    ap.add_argument("--stl-warmup-epochs", type=float, default=TrainConfig.stl_warmup_epochs)
    ap.add_argument(
        "--prior-samples",
        type=int,
        default=TrainConfig.prior_samples,
        help="prior paths per window that the STL terms also see (0 = paper: reconstruction only)",
    )
    ap.add_argument("--seed", type=int, default=TrainConfig.seed)
    ap.add_argument("--out", type=Path, default=None, help="run folder (default logs/planner/SPLIT-VARIANT)")
    ap.add_argument("--export", type=Path, default=None, help="write the TorchScript planner here at the end")
    ap.add_argument("--resume", action="store_true", help="continue from OUT/checkpoint.pt")
    ap.add_argument("--stop-after", type=int, default=None, help="stop this run after N epochs (resume later)")
    ap.add_argument("--cache-dir", type=Path, default=None)
    ap.add_argument("--limits", type=Path, default=LIMITS_PATH, help="STL bounds (default shared/limits.toml)")
    ap.add_argument("--threads", type=int, default=1, help="torch threads (the dev machine has 2 shared cores)")
    ap.add_argument("--no-progress", action="store_true")
    args = ap.parse_args(argv)
    torch.set_num_threads(args.threads)
    cfg = TrainConfig(
        split=args.split,
        use_stl=not args.no_stl,
        decoder=args.decoder,
        epochs=args.epochs,
        batch_size=args.batch_size,
        lr=args.lr,
        kl_weight=args.kl_weight,
        a1_dtheta=args.a1,
        a2_vel=args.a2,
        stl_margin=args.stl_margin,
        stl_soft_k=args.stl_soft_k,
        prior_samples=args.prior_samples,
        stl_warmup_epochs=args.stl_warmup_epochs,
        grad_clip=args.grad_clip,
        heading_cone_loss=not args.heading_angle_loss,
        max_val_violation_rate=args.max_val_violation_rate,
        seed=args.seed,
    )
    variant = variant_name(cfg.use_stl, cfg.decoder)
    run_dir = args.out or Path("logs/planner") / f"{args.split}-{variant}"
    metrics = train(
        cfg,
        args.data,
        run_dir,
        ModelConfig(decoder=args.decoder),
        resume=args.resume,
        cache_dir=args.cache_dir,
        progress=not args.no_progress,
        stop_after=args.stop_after,
        limits_path=args.limits,
    )
    if metrics["history"][-1]["epoch"] < cfg.epochs:
        print(f"stopped after epoch {metrics['history'][-1]['epoch']}/{cfg.epochs}; continue with --resume")
        return
    print(
        f"best epoch {metrics['best_epoch']}: {json.dumps(metrics['best_val'])}; train {metrics['train_seconds']:.0f}s"
    )
    if args.export:
        from offline.planner.export import model_from_checkpoint

        model, ckpt = model_from_checkpoint(run_dir / "best.pt", args.limits)
        meta = {
            **ckpt["meta"],
            "variant": variant,
            "best_epoch": metrics["best_epoch"],
            "best_val": metrics["best_val"],
            "train_seconds": metrics["train_seconds"],
        }
        path = export_planner(model, args.export, meta, args.limits)
        print(f"exported {path} ({path.stat().st_size / 1e6:.2f} MB)")


def variant_name(use_stl: bool, decoder: str) -> str:
    """File/run naming: ``nostl`` and ``stl`` (paper), ``safe`` (safe-by-construction decoder)."""
    if decoder == "safe":
        return "safe" if not use_stl else "safe_stl"
    return "stl" if use_stl else "nostl"


if __name__ == "__main__":
    main()

"""Per-path metrics shared by training (val model selection) and evaluation (docs/PLANNER.md "Evaluation")."""

from __future__ import annotations

import numpy as np
import torch

from services.planner.stl import BipedSpecs, path_signals, reference_heading


def displacement_errors(samples: torch.Tensor, future: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """ADE and FDE ``[N, K]`` (m) of samples ``[N, K, T, 2]`` against the ground truth ``[N, T, 2]``."""
    dist = torch.linalg.vector_norm(samples - future[:, None], dim=-1)
    return dist.mean(dim=-1), dist[..., -1]


def robustness(
    samples: torch.Tensor, ego_past: torch.Tensor, goal: torch.Tensor, specs: BipedSpecs
) -> tuple[torch.Tensor, torch.Tensor]:
    """rho(phi_vel) and rho(phi_dtheta) ``[N, K]`` of every sample (negative = violated)."""
    heading0 = reference_heading(ego_past, goal)[:, None].expand(samples.shape[:2])
    sig = path_signals(samples, heading0, specs.limits.step_time_s)
    return specs.phi_vel.robustness(sig), specs.phi_dtheta.robustness(sig)


def summarize(
    samples: torch.Tensor, future: torch.Tensor, ego_past: torch.Tensor, goal: torch.Tensor, specs: BipedSpecs
) -> tuple[dict[str, float], dict[str, np.ndarray]]:
    """Split-level numbers and the per-window / per-path arrays behind them.

    * ``ade_best``/``fde_best``: best-of-K (min over samples, each metric on its own, the usual protocol);
    * ``ade_mean``/``fde_mean``: mean over samples;
    * ``{vel,dtheta}_rate``: fraction of all N*K paths violating the spec;
    * ``{vel,dtheta}_mag``: mean violation magnitude -rho over violating paths (0 if none).
    """
    ade, fde = displacement_errors(samples, future)
    rho_v, rho_t = robustness(samples, ego_past, goal, specs)
    per = {
        "ade_best": ade.min(dim=1).values.numpy(),
        "fde_best": fde.min(dim=1).values.numpy(),
        "ade_mean": ade.mean(dim=1).numpy(),
        "fde_mean": fde.mean(dim=1).numpy(),
        "vel_violation": torch.relu(-rho_v).reshape(-1).numpy(),
        "dtheta_violation": torch.relu(-rho_t).reshape(-1).numpy(),
    }
    out = {k: float(per[k].mean()) for k in ("ade_best", "fde_best", "ade_mean", "fde_mean")}
    for name in ("vel", "dtheta"):
        v = per[f"{name}_violation"]
        out[f"{name}_rate"] = float((v > 0).mean())
        out[f"{name}_mag"] = float(v[v > 0].mean()) if (v > 0).any() else 0.0
    out["windows"] = int(samples.shape[0])
    out["samples_per_window"] = int(samples.shape[1])
    return out, per

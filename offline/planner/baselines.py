"""Non-learned baselines, evaluated on the same windows as the planners (docs/PLANNER.md "Evaluation").

All take ego-centred inputs (current position = origin) and return ``[N, K, T, 2]``.
"""

from __future__ import annotations

import math

import numpy as np
import torch

from offline.planner.model import SafeBounds
from services.planner.stl import reference_heading
from shared.limits import LocomotionLimits


def constant_velocity(ego_past: np.ndarray, horizon: int = 8) -> np.ndarray:
    """Last observed displacement extrapolated (deterministic, K = 1)."""
    v = ego_past[:, -1] - ego_past[:, -2]
    k = np.arange(1, horizon + 1, dtype=np.float32)
    return (v[:, None, :] * k[:, None])[:, None]


def constant_velocity_sampled(
    ego_past: np.ndarray, num_samples: int = 20, sigma_deg: float = 25.0, seed: int = 0, horizon: int = 8
) -> np.ndarray:
    """CVM-S (Schoeller et al.): the constant velocity rotated by an angle ~ N(0, sigma_deg) per sample."""
    rng = np.random.default_rng(seed)
    ang = np.deg2rad(sigma_deg) * rng.standard_normal((ego_past.shape[0], num_samples)).astype(np.float32)
    v = ego_past[:, -1] - ego_past[:, -2]
    c, s = np.cos(ang), np.sin(ang)
    vx = c * v[:, None, 0] - s * v[:, None, 1]
    vy = s * v[:, None, 0] + c * v[:, None, 1]
    k = np.arange(1, horizon + 1, dtype=np.float32)
    return np.stack([vx[..., None] * k, vy[..., None] * k], axis=-1).astype(np.float32)


def goal_directed(ego_past: np.ndarray, goal: np.ndarray, horizon: int = 8) -> np.ndarray:
    """Walk straight at the goal at the last observed speed, stopping on it (deterministic, K = 1)."""
    speed = np.linalg.norm(ego_past[:, -1] - ego_past[:, -2], axis=-1)  # m per step
    dist = np.linalg.norm(goal, axis=-1)
    u = goal / np.maximum(dist, 1e-9)[:, None]
    k = np.arange(1, horizon + 1, dtype=np.float32)
    travel = np.minimum(speed[:, None] * k, dist[:, None])
    return (travel[..., None] * u[:, None, :])[:, None].astype(np.float32)


def constant_velocity_sampled_feasible(
    ego_past: np.ndarray,
    goal: np.ndarray,
    limits: LocomotionLimits,
    num_samples: int = 20,
    sigma_deg: float = 25.0,
    seed: int = 0,
    horizon: int = 8,
) -> np.ndarray:
    """CVM-S made walkable: rotation clipped to the heading limit, speed to the velocity limits.

    Walks along the STL reference heading (the last step's direction, or the goal's when the ego
    stood still), so its first heading change is measured from the same heading as the evaluation's."""
    b = SafeBounds.from_limits(limits)
    rng = np.random.default_rng(seed)
    ang = np.clip(np.deg2rad(sigma_deg) * rng.standard_normal((ego_past.shape[0], num_samples)), -b.dth_max, b.dth_max)
    v = ego_past[:, -1] - ego_past[:, -2]
    step = np.clip(np.linalg.norm(v, axis=-1), 0.0, b.v_hi * limits.step_time_s)
    th = np.asarray(reference_heading(torch.from_numpy(ego_past), torch.from_numpy(goal)))[:, None] + ang
    k = np.arange(1, horizon + 1)
    # one heading change on the first step, then straight: satisfies phi_dtheta and phi_vel
    return (
        step[:, None, None, None] * k[None, None, :, None] * np.stack([np.cos(th), np.sin(th)], axis=-1)[:, :, None, :]
    ).astype(np.float32)


def feasible_oracle(
    future: torch.Tensor, ego_past: torch.Tensor, goal: torch.Tensor, limits: LocomotionLimits, iters: int = 300
) -> torch.Tensor:
    """Reference, not a method: the path closest to the ground truth (least squares) among paths that
    satisfy phi_vel and phi_dtheta by construction (the safe decoder's parameterisation, fitted per
    window with Adam). Its ADE bounds from above what any STL-compliant planner could reach."""
    b = SafeBounds.from_limits(limits)
    dt = limits.step_time_s
    th0 = reference_heading(ego_past, goal)
    prev = torch.cat([torch.zeros_like(future[:, :1]), future[:, :-1]], dim=1)
    d = future - prev
    speed = (torch.linalg.vector_norm(d, dim=-1) / dt).clamp(b.v_lo + 1e-3, b.v_hi - 1e-3)
    a = torch.logit((speed - b.v_lo) / (b.v_hi - b.v_lo)).detach().requires_grad_(True)
    ang = torch.atan2(d[..., 1], d[..., 0])
    dth = torch.remainder(torch.diff(torch.cat([th0[:, None], ang], dim=1), dim=1) + math.pi, 2 * math.pi) - math.pi
    bb = torch.atanh((dth / b.dth_max).clamp(-0.99, 0.99)).detach().requires_grad_(True)
    opt = torch.optim.Adam([a, bb], lr=0.05)

    def path() -> torch.Tensor:
        v = b.v_lo + (b.v_hi - b.v_lo) * torch.sigmoid(a)
        th = th0[:, None] + torch.cumsum(b.dth_max * torch.tanh(bb), dim=1)
        return torch.cumsum(torch.stack([v * dt * torch.cos(th), v * dt * torch.sin(th)], dim=-1), dim=1)

    with torch.enable_grad():
        for _ in range(iters):
            loss = ((path() - future) ** 2).sum()
            opt.zero_grad()
            loss.backward()
            opt.step()
    with torch.no_grad():
        return path()[:, None]

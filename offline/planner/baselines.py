"""Non-learned baselines, evaluated on the same windows as the planners (docs/PLANNER.md "Evaluation").

All take ego-centred inputs (current position = origin) and return ``[N, K, T, 2]``.
"""

from __future__ import annotations

import dataclasses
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


def goal_directed_sampled(
    ego_past: np.ndarray,
    goal: np.ndarray,
    num_samples: int = 20,
    sigma_heading_deg: float = 10.0,
    sigma_speed: float = 0.2,
    seed: int = 0,
    horizon: int = 8,
) -> np.ndarray:
    """Goal-aware CVM-S: straight at the destination at the last observed speed, each sample's
    heading turned by ~N(0, sigma_heading_deg) and its speed scaled by 1 + N(0, sigma_speed)
    (clipped at 0); it stops where it has travelled the goal's distance. Noise tuned on val."""
    rng = np.random.default_rng(seed)
    n = ego_past.shape[0]
    speed = np.linalg.norm(ego_past[:, -1] - ego_past[:, -2], axis=-1)[:, None]  # m per step
    speed = speed * np.maximum(0.0, 1.0 + sigma_speed * rng.standard_normal((n, num_samples)))
    dist = np.linalg.norm(goal, axis=-1)[:, None]
    th = np.arctan2(goal[:, 1], goal[:, 0])[:, None] + np.deg2rad(sigma_heading_deg) * rng.standard_normal(
        (n, num_samples)
    )
    k = np.arange(1, horizon + 1)
    travel = np.minimum(speed[..., None] * k, dist[..., None])  # [N, K, T]
    return (travel[..., None] * np.stack([np.cos(th), np.sin(th)], axis=-1)[:, :, None, :]).astype(np.float32)


@dataclasses.dataclass(frozen=True)
class SocialForceParams:
    """Helbing & Molnar (1995) social force, with the exponential repulsion and anisotropy of
    Helbing et al. (2000). Defaults: their published figures; the noise is tuned on val."""

    relaxation_s: float = 0.5  # tau: how fast the walker returns to its desired velocity
    repulsion_mps2: float = 2.1  # A
    range_m: float = 0.3  # B
    radius_m: float = 0.5  # r_i + r_j, two pedestrians
    anisotropy: float = 0.35  # lambda: weight of people behind
    sigma_heading_deg: float = 10.0  # per-sample turn of the desired direction
    sigma_speed: float = 0.2  # per-sample relative change of the desired speed
    substeps: int = 4  # Euler steps per 0.4 s step
    max_speed_mps: float = 2.5


def social_force(
    ego_past: np.ndarray,
    goal: np.ndarray,
    neigh_past: np.ndarray,
    neigh_mask: np.ndarray,
    params: SocialForceParams,
    step_time_s: float,
    num_samples: int = 20,
    seed: int = 0,
    horizon: int = 8,
) -> np.ndarray:
    """Goal-aware social force walker, sampled: the desired velocity points at the destination at
    the last observed speed (slowing to arrive), people push it away; the neighbours move at their
    last observed velocity (they do not react). ``neigh_past`` ``[N, M, 8, 2]``, ``neigh_mask`` ``[N, M]``.
    Returns ``[N, K, T, 2]``."""
    p = params
    rng = np.random.default_rng(seed)
    n, m = neigh_mask.shape
    dt = step_time_s / p.substeps
    v_obs = (ego_past[:, -1] - ego_past[:, -2]) / step_time_s  # [N, 2] m/s
    v0 = np.linalg.norm(v_obs, axis=-1)[:, None] * np.maximum(
        0.0, 1.0 + p.sigma_speed * rng.standard_normal((n, num_samples))
    )
    turn = np.deg2rad(p.sigma_heading_deg) * rng.standard_normal((n, num_samples))
    c, s = np.cos(turn), np.sin(turn)
    neigh = np.nan_to_num(neigh_past.astype(np.float64))
    q0 = neigh[:, :, -1]  # [N, M, 2]
    qv = (neigh[:, :, -1] - neigh[:, :, -2]) / step_time_s
    real = neigh_mask[:, None, :] > 0  # [N, 1, M]
    pos = np.zeros((n, num_samples, 2))
    vel = np.repeat(v_obs[:, None].astype(np.float64), num_samples, axis=1)
    out = np.zeros((n, num_samples, horizon, 2))
    g = goal.astype(np.float64)[:, None]  # [N, 1, 2]
    for k in range(horizon * p.substeps):
        t = (k + 1) * dt
        to_goal = g - pos
        dist = np.linalg.norm(to_goal, axis=-1)
        e = to_goal / np.maximum(dist, 1e-9)[..., None]
        e = np.stack([c * e[..., 0] - s * e[..., 1], s * e[..., 0] + c * e[..., 1]], axis=-1)
        speed = np.minimum(v0, dist / p.relaxation_s)  # arrive, do not orbit the goal
        force = (speed[..., None] * e - vel) / p.relaxation_s
        if m:
            q = q0[:, None] + qv[:, None] * t  # [N, 1, M, 2]
            d = pos[:, :, None] - q  # [N, K, M, 2]
            dn = np.maximum(np.linalg.norm(d, axis=-1), 1e-6)
            nrm = d / dn[..., None]
            heading = vel / np.maximum(np.linalg.norm(vel, axis=-1), 1e-6)[..., None]
            cos_phi = -(nrm * heading[:, :, None]).sum(-1)  # 1: the person is straight ahead
            w = p.anisotropy + (1 - p.anisotropy) * 0.5 * (1 + cos_phi)
            mag = np.where(real, p.repulsion_mps2 * np.exp((p.radius_m - dn) / p.range_m) * w, 0.0)
            force = force + (mag[..., None] * nrm).sum(axis=2)
        vel = vel + force * dt
        sp = np.linalg.norm(vel, axis=-1, keepdims=True)
        vel = vel * np.minimum(1.0, p.max_speed_mps / np.maximum(sp, 1e-9))
        pos = pos + vel * dt
        if (k + 1) % p.substeps == 0:
            out[:, :, (k + 1) // p.substeps - 1] = pos
    return out.astype(np.float32)

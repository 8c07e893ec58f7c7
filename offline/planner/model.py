"""The paper's CVAE path planner (Shamsah & Zhao, Sec. II-B), PECNet-style.

Sub-networks (all MLPs with ReLU):

* ``E_ped``: one neighbour's 8-step past -> feature; summed over neighbours
  (masked), so any count, including zero, gives a fixed-size feature.
* ``E_ego``: the ego's own 8-step past -> feature. The paper feeds "every
  pedestrian within 4 m" to E_ped; the ego is kept in its own slot so its
  history is not lost in the sum (PECNet's past encoder does the same).
* ``E_goal``: the goal G (final destination) -> feature.
  ``F_env = [E_ego, sum E_ped, E_goal]``.
* ``E_traj``: the ground-truth future (training only).
* ``E_latent``: ``[F_env, E_traj] -> (mu, logvar)``.
* ``D_latent``: ``[z, F_env] -> 8 waypoints``.

Beyond the paper:

* inputs are rotated into the ego's heading frame (``services.planner.stl.reference_heading``)
  and outputs rotated back: the network is rotation invariant by construction,
  which matters because every scene has its own axes;
* ``decoder="safe"``: D_latent outputs per-step speed and heading change through
  sigmoid/tanh scaled inside the limits of ``shared/limits.toml``, integrated to
  positions, so phi_vel and phi_dtheta hold for every sample by construction.
"""

from __future__ import annotations

import dataclasses
import math

import torch
from torch import nn

from services.planner.stl import HEADING_MIN_STEP_M, reference_heading
from shared.limits import LocomotionLimits

OBS_LEN = 8
PRED_LEN = 8


@dataclasses.dataclass(frozen=True)
class ModelConfig:
    enc_hidden: tuple[int, ...] = (128, 64)
    feat_dim: int = 32
    goal_hidden: tuple[int, ...] = (32, 32)
    goal_feat_dim: int = 16
    latent_hidden: tuple[int, ...] = (128, 64)
    zdim: int = 16
    dec_hidden: tuple[int, ...] = (384, 384)
    decoder: str = "free"  # "free" (paper) or "safe" (bounded speed / heading change)
    sample_sigma: float = 1.3  # test-time z ~ N(0, sigma^2) (PECNet: sigma > 1 helps best-of-20)
    goal_scale_m: float = 4.0  # goal fed as G / goal_scale_m, norm clipped at goal_clip_m
    goal_clip_m: float = 20.0

    def validate(self) -> None:
        if self.decoder not in ("free", "safe"):
            raise ValueError(f"decoder must be 'free' or 'safe', got {self.decoder!r}")


def mlp(in_dim: int, hidden: tuple[int, ...], out_dim: int) -> nn.Sequential:
    layers: list[nn.Module] = []
    d = in_dim
    for h in hidden:
        layers += [nn.Linear(d, h), nn.ReLU()]
        d = h
    layers.append(nn.Linear(d, out_dim))
    return nn.Sequential(*layers)


def _rotate(xy: torch.Tensor, c: torch.Tensor, s: torch.Tensor) -> torch.Tensor:
    """Rotate ``[..., 2]`` vectors by the angle with cosine ``c`` and sine ``s`` (broadcast on leading dims)."""
    x, y = xy[..., 0], xy[..., 1]
    return torch.stack([c * x - s * y, s * x + c * y], dim=-1)


@dataclasses.dataclass(frozen=True)
class SafeBounds:
    """Ranges of the safe decoder, derived from the limits so that phi_vel and phi_dtheta hold.

    Per step: speed v in [v_lo, v_hi], heading change |dth| <= dth_max. Then
    v_sag = v cos(dth) in [v_lo cos(dth_max), v_hi] and |v_lat| = v |sin(dth)| <= v_hi sin(dth_max).
    """

    v_lo: float
    v_hi: float
    dth_max: float

    @staticmethod
    def from_limits(lim: LocomotionLimits, slack: float = 0.02) -> SafeBounds:
        v_hi = lim.v_sag_max_mps * (1.0 - slack)
        dth = min(lim.dtheta_max_rad, math.asin(min(1.0, lim.v_lat_max_mps / v_hi))) * (1.0 - slack)
        # Every step must be long enough to define its heading (services.planner.stl.path_signals),
        # otherwise the measured heading change could add up over short steps.
        v_lo = max(max(0.0, lim.v_sag_min_mps) / math.cos(dth), HEADING_MIN_STEP_M / lim.step_time_s) * (1.0 + slack)
        if v_lo >= v_hi:
            raise ValueError(f"safe decoder: empty speed range [{v_lo}, {v_hi}] from the limits")
        return SafeBounds(v_lo, v_hi, dth)


class PlannerNet(nn.Module):
    """Inference part (E_ego, E_ped, E_goal, D_latent): TorchScript-compiled and shipped as is.

    ``forward(ego_past [B,8,2], neigh_past [B,N,8,2], neigh_mask [B,N], goal [B,2], z [B,K,zdim]) -> [B,K,8,2]``,
    all in meters relative to the ego's current position. ``z`` is drawn by the caller
    (``N(0, sample_sigma^2)``) so runs are reproducible from the caller's seed.
    """

    # Plain int/float/bool attributes stay readable on the scripted module
    # (zdim, horizon_steps, step_time_s, sample_sigma, safe_decoder, ...).

    def __init__(self, cfg: ModelConfig, limits: LocomotionLimits) -> None:
        super().__init__()
        cfg.validate()
        f, g = cfg.feat_dim, cfg.goal_feat_dim
        self.env_dim = 2 * f + g
        self.e_ego = mlp(OBS_LEN * 2, cfg.enc_hidden, f)
        self.e_ped = mlp(OBS_LEN * 2, cfg.enc_hidden, f)
        self.e_goal = mlp(2, cfg.goal_hidden, g)
        self.d_latent = mlp(cfg.zdim + self.env_dim, cfg.dec_hidden, PRED_LEN * 2)
        self.zdim = cfg.zdim
        self.horizon_steps = PRED_LEN
        self.obs_dim = OBS_LEN * 2
        self.step_time_s = float(limits.step_time_s)
        self.sample_sigma = float(cfg.sample_sigma)
        self.safe_decoder = cfg.decoder == "safe"
        self.goal_scale_m, self.goal_clip_m = float(cfg.goal_scale_m), float(cfg.goal_clip_m)
        b = SafeBounds.from_limits(limits)
        self.v_lo, self.v_hi, self.dth_max = b.v_lo, b.v_hi, b.dth_max

    def frame(self, ego_past: torch.Tensor, goal: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """cos/sin ``[B]`` of the ego's reference heading: the canonical frame's x axis."""
        th = reference_heading(ego_past, goal)
        return torch.cos(th), torch.sin(th)

    def encode_env(
        self,
        ego_past: torch.Tensor,
        neigh_past: torch.Tensor,
        neigh_mask: torch.Tensor,
        goal: torch.Tensor,
        c: torch.Tensor,
        s: torch.Tensor,
    ) -> torch.Tensor:
        """F_env ``[B, env_dim]`` (paper Sec. II-B) from ego-centred inputs."""
        B = ego_past.shape[0]
        ego = _rotate(ego_past, c[:, None], -s[:, None]).reshape(B, self.obs_dim)
        neigh = _rotate(neigh_past, c[:, None, None], -s[:, None, None]).reshape(B, -1, self.obs_dim)
        g = _rotate(goal, c, -s)
        gn = torch.linalg.vector_norm(g, dim=-1, keepdim=True)
        # Far goals only say "that way": clip so scene-sized distances stay in the trained range.
        g = g * torch.clamp(self.goal_clip_m / (gn + 1e-6), max=1.0) / self.goal_scale_m
        # paper: E_ped features summed over neighbours; padding slots masked to zero.
        ped = (self.e_ped(neigh) * neigh_mask[..., None]).sum(dim=1)
        return torch.cat([self.e_ego(ego), ped, self.e_goal(g)], dim=-1)

    def decode(self, z: torch.Tensor, env: torch.Tensor, c: torch.Tensor, s: torch.Tensor) -> torch.Tensor:
        """D_latent: ``z [B, K, zdim]`` -> waypoints ``[B, K, 8, 2]`` in the ego-centred world frame."""
        B, K = z.shape[0], z.shape[1]
        x = torch.cat([z, env[:, None, :].expand(B, K, env.shape[-1])], dim=-1)
        out = self.d_latent(x).reshape(B, K, self.horizon_steps, 2)
        if self.safe_decoder:
            # Safe by construction: bounded speed and heading change, integrated (unicycle).
            speed = self.v_lo + (self.v_hi - self.v_lo) * torch.sigmoid(out[..., 0])
            heading = torch.cumsum(self.dth_max * torch.tanh(out[..., 1]), dim=-1)
            step = speed * self.step_time_s
            out = torch.cumsum(torch.stack([step * torch.cos(heading), step * torch.sin(heading)], dim=-1), dim=-2)
        return _rotate(out, c[:, None, None], s[:, None, None])

    def forward(
        self,
        ego_past: torch.Tensor,
        neigh_past: torch.Tensor,
        neigh_mask: torch.Tensor,
        goal: torch.Tensor,
        z: torch.Tensor,
    ) -> torch.Tensor:
        c, s = self.frame(ego_past, goal)
        return self.decode(z, self.encode_env(ego_past, neigh_past, neigh_mask, goal, c, s), c, s)


class SocialCVAE(nn.Module):
    """Training-time CVAE: the shipped :class:`PlannerNet` plus E_traj and E_latent."""

    def __init__(self, cfg: ModelConfig, limits: LocomotionLimits) -> None:
        super().__init__()
        self.cfg = cfg
        self.planner = PlannerNet(cfg, limits)
        self.e_traj = mlp(PRED_LEN * 2, cfg.enc_hidden, cfg.feat_dim)
        self.e_latent = mlp(self.planner.env_dim + cfg.feat_dim, cfg.latent_hidden, 2 * cfg.zdim)

    def forward(
        self,
        ego_past: torch.Tensor,
        neigh_past: torch.Tensor,
        neigh_mask: torch.Tensor,
        goal: torch.Tensor,
        future: torch.Tensor,
        z_prior: torch.Tensor | None = None,
    ) -> dict[str, torch.Tensor]:
        """Posterior reconstruction ``recon [B,8,2]`` (and, given ``z_prior [B,K,zdim]``, ``prior [B,K,8,2]``)."""
        p = self.planner
        c, s = p.frame(ego_past, goal)
        env = p.encode_env(ego_past, neigh_past, neigh_mask, goal, c, s)
        fut = _rotate(future, c[:, None], -s[:, None]).reshape(future.shape[0], PRED_LEN * 2)
        mu, logvar = self.e_latent(torch.cat([env, self.e_traj(fut)], dim=-1)).chunk(2, dim=-1)
        z = mu + torch.randn_like(mu) * torch.exp(0.5 * logvar)  # reparameterisation
        out = {"recon": p.decode(z[:, None, :], env, c, s)[:, 0], "mu": mu, "logvar": logvar}
        if z_prior is not None:
            out["prior"] = p.decode(z_prior, env, c, s)
        return out

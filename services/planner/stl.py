"""A small differentiable Signal Temporal Logic (STL) robustness module.

Quantitative semantics as in STLCG (docs/PLANNER.md "STL specifications", paper
Sec. II-C): ``rho(s <= c) = c - s``, ``rho(s >= c) = s - c``, ``and`` = min,
``or`` = max, ``not`` = negation, ``always_[a,b]`` = min over the window,
``eventually_[a,b]`` = max over the window. Windows are in samples and are
truncated at the end of the signal (bounded-horizon semantics). The min/max
are exact by default (differentiable almost everywhere: the gradient goes to
the arg-min), or soft with temperature ``k``: ``softmin(x) = -logsumexp(-k x)/k``,
which lower-bounds the exact min and spreads the gradient over time steps.

Signals are tensors ``[..., T]``; a formula's :meth:`Formula.trace` is the
robustness at every time step ``[..., T]`` and :meth:`Formula.robustness` is
the value at t = 0.

The paper's specs (``phi_vel = phi_sag and phi_lat``, ``phi_dtheta``) are built
by :func:`biped_specs` with bounds from ``shared/limits.toml`` and evaluated
on :func:`path_signals` (sagittal/lateral velocity and heading change of a
path, in the path's own frame).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

import torch

from shared.limits import LocomotionLimits, load_limits

# A step shorter than this does not define a new heading (stepping in place);
# without it the heading of a near-stationary path is pure noise. The
# safe-by-construction decoder keeps every step above it.
HEADING_MIN_STEP_M = 0.02

Signals = Mapping[str, torch.Tensor]


def _min(x: torch.Tensor, dim: int, soft_k: float | None) -> torch.Tensor:
    if soft_k is None:
        return torch.amin(x, dim=dim)
    return -torch.logsumexp(-soft_k * x, dim=dim) / soft_k


def _max(x: torch.Tensor, dim: int, soft_k: float | None) -> torch.Tensor:
    if soft_k is None:
        return torch.amax(x, dim=dim)
    return torch.logsumexp(soft_k * x, dim=dim) / soft_k


class Formula:
    """Base class: subclasses implement :meth:`trace`."""

    def trace(self, signals: Signals) -> torch.Tensor:
        raise NotImplementedError

    def robustness(self, signals: Signals) -> torch.Tensor:
        """Robustness at t = 0, shape ``[...]``; >= 0 means satisfied (> 0 strictly)."""
        return self.trace(signals)[..., 0]

    # Operator sugar: a & b, a | b, ~a
    def __and__(self, other: Formula) -> Formula:
        return And(self, other)

    def __or__(self, other: Formula) -> Formula:
        return Or(self, other)

    def __invert__(self) -> Formula:
        return Not(self)


@dataclass(frozen=True, eq=False)
class Predicate(Formula):
    """``signal op threshold`` with op in ``<=, <, >=, >`` (strict and non-strict share robustness)."""

    signal: str
    op: str
    threshold: float

    def __post_init__(self) -> None:
        if self.op not in ("<=", "<", ">=", ">"):
            raise ValueError(f"Predicate op must be one of <=, <, >=, >, got {self.op!r}")

    def trace(self, signals: Signals) -> torch.Tensor:
        s = signals[self.signal]
        return self.threshold - s if self.op in ("<=", "<") else s - self.threshold


@dataclass(frozen=True, eq=False)
class Not(Formula):
    phi: Formula

    def trace(self, signals: Signals) -> torch.Tensor:
        return -self.phi.trace(signals)


class And(Formula):
    def __init__(self, *phis: Formula, soft_k: float | None = None) -> None:
        if len(phis) < 2:
            raise ValueError("And needs at least two formulas")
        self.phis = phis
        self.soft_k = soft_k

    def trace(self, signals: Signals) -> torch.Tensor:
        return _min(torch.stack([p.trace(signals) for p in self.phis], dim=-1), -1, self.soft_k)


class Or(Formula):
    def __init__(self, *phis: Formula, soft_k: float | None = None) -> None:
        if len(phis) < 2:
            raise ValueError("Or needs at least two formulas")
        self.phis = phis
        self.soft_k = soft_k

    def trace(self, signals: Signals) -> torch.Tensor:
        return _max(torch.stack([p.trace(signals) for p in self.phis], dim=-1), -1, self.soft_k)


class _Temporal(Formula):
    """Shared windowing for always/eventually over ``[t + a, t + b]`` (b=None: to the end)."""

    is_min = True

    def __init__(self, phi: Formula, interval: tuple[int, int | None] = (0, None), soft_k: float | None = None):
        a, b = interval
        if a < 0 or (b is not None and b < a):
            raise ValueError(f"interval must satisfy 0 <= a <= b, got {interval}")
        self.phi, self.a, self.b, self.soft_k = phi, a, b, soft_k

    def trace(self, signals: Signals) -> torch.Tensor:
        inner = self.phi.trace(signals)
        T = inner.shape[-1]
        b = T - 1 if self.b is None else min(self.b, T - 1)
        # Neutral element outside the signal: +inf for min, -inf for max, so the
        # window is truncated at the end (an empty window is vacuously true/false).
        fill = math.inf if self.is_min else -math.inf
        pad = inner.new_full((*inner.shape[:-1], b + 1), fill)
        padded = torch.cat([inner, pad], dim=-1)
        window = torch.stack([padded[..., k : k + T] for k in range(self.a, b + 1)], dim=-1)
        if self.is_min:
            return _min(window, -1, self.soft_k)
        return _max(window, -1, self.soft_k)


class Always(_Temporal):
    is_min = True


class Eventually(_Temporal):
    is_min = False


# --------------------------------------------------------------------------- biped specs


def reference_heading(
    ego_past: torch.Tensor, goal: torch.Tensor, min_step_m: float = HEADING_MIN_STEP_M
) -> torch.Tensor:
    """Heading (rad) the path starts from, ``[...]``.

    The direction of the ego's most recent observed step longer than
    ``min_step_m``; if it stood still for the whole history, the direction to
    the goal; if the goal is also at the origin, 0. Used by the STL signals,
    the canonical frame of the model and the safe decoder alike, so all agree.
    """
    d = ego_past[..., 1:, :] - ego_past[..., :-1, :]
    heading = torch.atan2(goal[..., 1], goal[..., 0])
    heading = torch.where(torch.linalg.vector_norm(goal, dim=-1) > 1e-6, heading, torch.zeros_like(heading))
    for k in range(d.shape[-2]):  # oldest -> newest, so the newest valid step wins
        dk = d[..., k, :]
        valid = torch.linalg.vector_norm(dk, dim=-1) > min_step_m
        heading = torch.where(valid, torch.atan2(dk[..., 1], dk[..., 0]), heading)
    return heading


def path_signals(
    path: torch.Tensor,
    heading0: torch.Tensor,
    step_time_s: float,
    min_step_m: float = HEADING_MIN_STEP_M,
    cone_half_angle_rad: float | None = None,
) -> dict[str, torch.Tensor]:
    """Signals of a path ``[..., T, 2]`` that starts at the origin with heading ``heading0 [...]``.

    For step k (displacement d_k from waypoint k-1, waypoint -1 = origin), in
    the frame of the previous heading u: ``v_sag = <d_k, u>/dt``,
    ``v_lat = u x d_k / dt``, ``dtheta = angle(u -> d_k)``. A step shorter
    than ``min_step_m`` has dtheta 0 and keeps the previous heading.

    With ``cone_half_angle_rad = a`` it also returns ``cone_left = sin(a) along - cos(a) across``
    and ``cone_right = sin(a) along + cos(a) across`` (m): both >= 0 exactly when
    ``|dtheta| <= a``, and ``min(cone_left, cone_right) = |d| sin(a - |dtheta|)``. They are linear
    in the step, whereas d(dtheta)/d(step) ~ 1/|step| explodes for short steps, so training uses
    them as a well-conditioned surrogate of phi_dtheta (see :func:`biped_specs`).
    """
    prev = torch.cat([torch.zeros_like(path[..., :1, :]), path[..., :-1, :]], dim=-2)
    d = path - prev
    ux, uy = torch.cos(heading0), torch.sin(heading0)
    v_sag, v_lat, dtheta, cone_l, cone_r = [], [], [], [], []
    for k in range(path.shape[-2]):
        dx, dy = d[..., k, 0], d[..., k, 1]
        along = dx * ux + dy * uy
        across = ux * dy - uy * dx
        norm = torch.sqrt(dx * dx + dy * dy + 1e-12)
        valid = norm > min_step_m
        # Double-where: atan2/normalise only see safe inputs, so no NaN gradients at d = 0.
        safe_along = torch.where(valid, along, torch.ones_like(along))
        safe_across = torch.where(valid, across, torch.zeros_like(across))
        dtheta.append(torch.where(valid, torch.atan2(safe_across, safe_along), torch.zeros_like(along)))
        v_sag.append(along / step_time_s)
        v_lat.append(across / step_time_s)
        if cone_half_angle_rad is not None:
            sa, ca = math.sin(cone_half_angle_rad), math.cos(cone_half_angle_rad)
            slack = torch.full_like(along, min_step_m * sa)  # short step: no heading, satisfied
            cone_l.append(torch.where(valid, sa * along - ca * across, slack))
            cone_r.append(torch.where(valid, sa * along + ca * across, slack))
        safe_norm = torch.where(valid, norm, torch.ones_like(norm))
        ux = torch.where(valid, dx / safe_norm, ux)
        uy = torch.where(valid, dy / safe_norm, uy)
    out = {
        "v_sag": torch.stack(v_sag, dim=-1),
        "v_lat": torch.stack(v_lat, dim=-1),
        "dtheta": torch.stack(dtheta, dim=-1),
    }
    if cone_half_angle_rad is not None:
        out["cone_left"] = torch.stack(cone_l, dim=-1)
        out["cone_right"] = torch.stack(cone_r, dim=-1)
    return out


@dataclass(frozen=True)
class BipedSpecs:
    """The paper's specifications (Sec. II-C) for one set of limits."""

    phi_sag: Formula
    phi_lat: Formula
    phi_vel: Formula
    phi_dtheta: Formula
    limits: LocomotionLimits
    # Equisatisfiable with phi_dtheta on signals from path_signals(..., cone_half_angle_rad=
    # dtheta_cone_rad); robustness in meters, well-conditioned gradients (training surrogate).
    phi_dtheta_cone: Formula
    dtheta_cone_rad: float


def biped_specs(limits: LocomotionLimits | None = None, soft_k: float | None = None, margin: float = 0.0) -> BipedSpecs:
    """phi_sag, phi_lat, phi_vel = phi_sag and phi_lat, phi_dtheta (bounds from limits.toml).

    ``margin`` (>= 0, a fraction) tightens every bound by that share of its
    range; training can use it so sampled paths keep clear of the boundary.
    Evaluation always uses ``margin=0``.
    """
    lim = limits or load_limits()
    span_sag = lim.v_sag_max_mps - lim.v_sag_min_mps
    m_sag, m_lat, m_th = margin * span_sag, margin * lim.v_lat_max_mps, margin * lim.dtheta_max_rad
    always = lambda phi: Always(phi, soft_k=soft_k)  # noqa: E731
    phi_sag = always(
        And(
            Predicate("v_sag", ">=", lim.v_sag_min_mps + m_sag),
            Predicate("v_sag", "<=", lim.v_sag_max_mps - m_sag),
            soft_k=soft_k,
        )
    )
    phi_lat = always(
        And(
            Predicate("v_lat", ">=", -lim.v_lat_max_mps + m_lat),
            Predicate("v_lat", "<=", lim.v_lat_max_mps - m_lat),
            soft_k=soft_k,
        )
    )
    phi_dtheta = always(
        And(
            Predicate("dtheta", ">", -lim.dtheta_max_rad + m_th),
            Predicate("dtheta", "<", lim.dtheta_max_rad - m_th),
            soft_k=soft_k,
        )
    )
    cone = lim.dtheta_max_rad - m_th
    phi_cone = always(And(Predicate("cone_left", ">=", 0.0), Predicate("cone_right", ">=", 0.0), soft_k=soft_k))
    return BipedSpecs(phi_sag, phi_lat, And(phi_sag, phi_lat, soft_k=soft_k), phi_dtheta, lim, phi_cone, cone)


def stl_losses(signals: Signals, specs: BipedSpecs, heading_cone: bool = False) -> tuple[torch.Tensor, torch.Tensor]:
    """Per-path ``(L_vel, L_dtheta) = (ReLU(-rho(phi_vel)), ReLU(-rho(phi_dtheta)))`` (paper Sec. II-C).

    ``heading_cone=True`` uses the equisatisfiable cone form of phi_dtheta (needs signals computed
    with ``cone_half_angle_rad=specs.dtheta_cone_rad``).
    """
    phi_th = specs.phi_dtheta_cone if heading_cone else specs.phi_dtheta
    return torch.relu(-specs.phi_vel.robustness(signals)), torch.relu(-phi_th.robustness(signals))

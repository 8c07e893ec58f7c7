"""STL robustness against hand-computed values, the biped specs, and the gradient of the STL loss."""

from __future__ import annotations

import math

import pytest
import torch

from services.planner.stl import (
    Always,
    And,
    Eventually,
    Not,
    Or,
    Predicate,
    biped_specs,
    path_signals,
    reference_heading,
    stl_losses,
)
from shared.limits import load_limits

S = {"x": torch.tensor([1.0, 3.0, 2.0, 5.0]), "y": torch.tensor([0.0, -1.0, 4.0, 1.0])}


def test_predicates_and_boolean_operators() -> None:
    assert Predicate("x", "<=", 4.0).trace(S).tolist() == [3.0, 1.0, 2.0, -1.0]
    assert Predicate("x", ">", 2.0).trace(S).tolist() == [-1.0, 1.0, 0.0, 3.0]
    both = And(Predicate("x", "<=", 4.0), Predicate("y", ">=", 0.0))  # min(4 - x, y)
    assert both.trace(S).tolist() == [0.0, -1.0, 2.0, -1.0]
    either = Predicate("x", "<=", 4.0) | Predicate("y", ">=", 0.0)  # max(4 - x, y)
    assert either.trace(S).tolist() == [3.0, 1.0, 4.0, 1.0]
    assert Not(Predicate("x", "<=", 4.0)).robustness(S).item() == -3.0
    assert (
        isinstance(~Predicate("x", "<", 1.0), Not) and isinstance(both & either, And) and isinstance(both | either, Or)
    )


def test_temporal_operators_over_intervals() -> None:
    p = Predicate("x", "<=", 4.0)  # trace [3, 1, 2, -1]
    assert Always(p).robustness(S).item() == -1.0
    assert Always(p, (0, 2)).trace(S).tolist() == [1.0, -1.0, -1.0, -1.0]  # window truncated at the end
    assert Eventually(p, (1, 2)).trace(S).tolist() == [2.0, 2.0, -1.0, -math.inf]  # empty window: false
    assert Always(p, (1, 1)).robustness(S).item() == 1.0
    # nested: eventually_[0,1] always_[0,1] (x <= 4) at t=0: max(min(3,1), min(1,2)) = 1
    assert Eventually(Always(p, (0, 1)), (0, 1)).robustness(S).item() == 1.0
    with pytest.raises(ValueError):
        Always(p, (2, 1))


def test_soft_min_lower_bounds_and_converges() -> None:
    p = Predicate("x", "<=", 4.0)
    exact = Always(p).robustness(S).item()
    loose = Always(p, soft_k=1.0).robustness(S).item()
    tight = Always(p, soft_k=100.0).robustness(S).item()
    assert loose < tight <= exact + 1e-6
    assert tight == pytest.approx(exact, abs=0.02)
    assert exact - loose <= math.log(4) + 1e-6  # softmin >= min - log(T)/k


def test_path_signals_hand_path() -> None:
    # heading 0; step 1: 0.4 m ahead; step 2: 0.4 m at +90 deg; step 3: stands still; step 4: 0.2 m ahead of +90
    path = torch.tensor([[0.4, 0.0], [0.4, 0.4], [0.4, 0.4], [0.4, 0.6]])
    sig = path_signals(path, torch.tensor(0.0), step_time_s=0.4)
    torch.testing.assert_close(sig["v_sag"], torch.tensor([1.0, 0.0, 0.0, 0.5]))
    torch.testing.assert_close(sig["v_lat"], torch.tensor([0.0, 1.0, 0.0, 0.0]))
    torch.testing.assert_close(sig["dtheta"], torch.tensor([0.0, math.pi / 2, 0.0, 0.0]))


def test_biped_specs_hand_values() -> None:
    lim = load_limits()
    specs = biped_specs(lim)
    path = torch.tensor([[0.4, 0.0], [0.4, 0.4], [0.4, 0.4], [0.4, 0.6]])
    sig = path_signals(path, torch.tensor(0.0), lim.step_time_s)
    # v_sag in [v_min, v_max]: min over t of min(v - v_min, v_max - v): worst is v = 1.0 -> v_max - 1.0
    assert specs.phi_sag.robustness(sig).item() == pytest.approx(min(lim.v_sag_max_mps - 1.0, 0.0 - lim.v_sag_min_mps))
    assert specs.phi_lat.robustness(sig).item() == pytest.approx(lim.v_lat_max_mps - 1.0)
    assert specs.phi_vel.robustness(sig).item() == pytest.approx(min(lim.v_sag_max_mps - 1.0, lim.v_lat_max_mps - 1.0))
    assert specs.phi_dtheta.robustness(sig).item() == pytest.approx(lim.dtheta_max_rad - math.pi / 2)
    gentle = torch.cumsum(torch.tensor([[0.2, 0.0]] * 8), dim=0)
    s2 = path_signals(gentle, torch.tensor(0.0), lim.step_time_s)
    assert specs.phi_vel.robustness(s2).item() == pytest.approx(
        min(lim.v_sag_max_mps - 0.5, 0.5 - lim.v_sag_min_mps, lim.v_lat_max_mps)
    )
    assert specs.phi_dtheta.robustness(s2).item() == pytest.approx(lim.dtheta_max_rad)


def test_reference_heading_falls_back_to_goal() -> None:
    walking = torch.tensor([[-0.3 * (7 - k), 0.0] for k in range(8)])  # walking +x
    assert reference_heading(walking, torch.tensor([0.0, 5.0])).item() == pytest.approx(0.0)
    standing = torch.zeros(8, 2)
    assert reference_heading(standing, torch.tensor([0.0, 5.0])).item() == pytest.approx(math.pi / 2)
    assert reference_heading(standing, torch.zeros(2)).item() == 0.0


@pytest.mark.parametrize("heading_cone", [False, True])
def test_stl_loss_gradient_pushes_violating_path_inside_bounds(heading_cone: bool) -> None:
    """Gradient descent on L_vel + L_dtheta alone moves a violating path inside the bounds
    (angle form as in the paper, and the cone form training uses)."""
    lim = load_limits()
    specs = biped_specs(lim)
    # Too fast (1.5 m/s) and zig-zagging 0.6 rad per step: violates phi_vel and phi_dtheta.
    ang = torch.tensor([0.6 * (-1) ** k for k in range(8)])
    steps = 0.6 * torch.stack([torch.cos(ang), torch.sin(ang)], dim=-1)
    path = torch.cumsum(steps, dim=0).clone().requires_grad_(True)
    h0 = torch.tensor(0.0)
    l_vel, l_th = stl_losses(path_signals(path, h0, lim.step_time_s), specs)
    assert l_vel.item() > 0 and l_th.item() > 0
    train_specs = biped_specs(lim, margin=0.05)
    cone = train_specs.dtheta_cone_rad if heading_cone else None
    opt = torch.optim.Adam([path], lr=0.05)
    for _ in range(600):
        sig = path_signals(path, h0, lim.step_time_s, cone_half_angle_rad=cone)
        l_vel, l_th = stl_losses(sig, train_specs, heading_cone)
        loss = l_vel + l_th
        if loss.item() == 0:
            break
        opt.zero_grad()
        loss.backward()
        assert torch.isfinite(path.grad).all()
        opt.step()
    sig = path_signals(path.detach(), h0, lim.step_time_s)
    assert specs.phi_vel.robustness(sig).item() > 0
    assert specs.phi_dtheta.robustness(sig).item() > 0


def test_no_nan_gradient_for_standing_path() -> None:
    path = torch.zeros(8, 2, requires_grad=True)
    l_vel, l_th = stl_losses(path_signals(path, torch.tensor(0.3), 0.4), biped_specs())
    (l_vel + l_th + path.sum() * 0).backward()
    assert torch.isfinite(path.grad).all()


def test_heading_cone_form_is_equisatisfiable() -> None:
    """min(cone_left, cone_right) = |d| sin(a - |dtheta|): same sign as the angle robustness."""
    lim = load_limits()
    specs = biped_specs(lim)
    g = torch.Generator().manual_seed(0)
    steps = 0.3 * torch.randn(500, 8, 2, generator=g)
    path = torch.cumsum(steps, dim=1)
    h0 = torch.rand(500, generator=g) * 6.0
    sig = path_signals(path, h0, lim.step_time_s, cone_half_angle_rad=specs.dtheta_cone_rad)
    rho_angle = specs.phi_dtheta.robustness(sig)
    rho_cone = specs.phi_dtheta_cone.robustness(sig)
    assert ((rho_angle > 0) == (rho_cone > 0)).all()
    a = specs.dtheta_cone_rad
    per_step = torch.minimum(sig["cone_left"], sig["cone_right"])
    moving = torch.linalg.vector_norm(steps, dim=-1) > 0.02
    expect = torch.linalg.vector_norm(steps, dim=-1) * torch.sin(a - sig["dtheta"].abs())
    torch.testing.assert_close(per_step[moving], expect[moving], atol=1e-5, rtol=1e-4)

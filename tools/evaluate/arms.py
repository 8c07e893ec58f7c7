"""MPC bound arms of the paper's Remark 1 experiment (``python -m tools.evaluate --mpc-bounds ...``).

Remark 1: the MPC's velocity box may be what the walking controller can actually do, not a
conservative margin below it. Each arm is a set of MPC ``--set`` overrides (EpisodeSpec.overrides):

- ``conservative``: the shipped services/mpc/config.toml (touchdown speed box 0.8 m/s, path
  references 0.3-0.65 m/s): no overrides, today's behaviour;
- ``relaxed``: the box at the shared v_sag_max (1.4 m/s, shared/limits.toml, what the walking
  suite holds) and references up to 1.2 m/s; the heading box stays the flat 15 deg per step,
  which the walking controller clips above 0.5 m/s (its turn envelope);
- ``walkable``: ``relaxed`` plus the turn envelope in the MPC (``service.model_turn_envelope``):
  heading changes per step as the walking controller executes them, from the same
  shared/limits.toml figures. Speed and turning are then both what the controller can do.

Both keys act in MpcCore: ``max_touchdown_speed_mps`` caps the velocity box (``min`` with the
shared v_sag_max), ``max_reference_speed_mps`` caps the path-following references.
"""

from __future__ import annotations

from services.mpc.config import MpcConfig, load_mpc_config
from shared.limits import load_limits
from shared.service import overrides_from

CONSERVATIVE, RELAXED, WALKABLE = "conservative", "relaxed", "walkable"
ARMS = (CONSERVATIVE, RELAXED, WALKABLE)
RELAXED_REFERENCE_MPS = 1.2  # below the box: the WBC's speed loop overshoots while accelerating


def _relaxed() -> tuple[tuple[str, str], ...]:
    # tied to the shared limit, so the arm follows limits.toml if the walking envelope changes
    v_max = load_limits().v_sag_max_mps
    return (
        ("mpc", f"service.max_touchdown_speed_mps={float(v_max)!r}"),
        ("mpc", f"service.max_reference_speed_mps={RELAXED_REFERENCE_MPS!r}"),
    )


def arm_overrides(arm: str) -> tuple[tuple[str, str], ...]:
    """EpisodeSpec.overrides of one arm (ValueError for an unknown arm)."""
    if arm == CONSERVATIVE:
        return ()
    if arm == RELAXED:
        return _relaxed()
    if arm == WALKABLE:
        return (*_relaxed(), ("mpc", "service.model_turn_envelope=true"))
    raise ValueError(f"unknown MPC bound arm {arm!r}, expected one of {', '.join(ARMS)}")


def parse_arms(text: str) -> list[str]:
    """``"conservative,relaxed"`` -> the arms, validated, duplicates dropped, order kept."""
    arms = list(dict.fromkeys(a.strip() for a in text.split(",") if a.strip()))
    for a in arms:
        arm_overrides(a)
    if not arms:
        raise ValueError("--mpc-bounds: no arm given")
    return arms


def arm_config(arm: str) -> MpcConfig:
    """The MPC config an arm's service loads (the shipped file plus the arm's ``--set``)."""
    sets = [kv for svc, kv in arm_overrides(arm) if svc == "mpc"]
    return load_mpc_config(overrides=overrides_from(sets) or None)


def describe(arm: str) -> str:
    """One line for the reports: the arm's effective velocity box and reference cap."""
    svc = arm_config(arm).service
    cap = min(load_limits().v_sag_max_mps, svc.max_touchdown_speed_mps)
    sets = ", ".join(f"`--set {kv}`" for _, kv in arm_overrides(arm)) or "no overrides"
    turn = "the WBC's turn envelope" if svc.model_turn_envelope else "a flat 15 deg"
    return (
        f"{arm}: touchdown speed box {cap:.2f} m/s, references "
        f"{svc.min_reference_speed_mps:.2f}-{svc.max_reference_speed_mps:.2f} m/s, heading box {turn} ({sets})"
    )

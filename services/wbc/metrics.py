"""Pass/fail figures of the walking scenarios (shared by tests/wbc and walk_report.py)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from services.wbc.controller import LEFT
from services.wbc.scenarios import ScenarioResult


@dataclass(frozen=True)
class StraightFigures:
    speed_mps: float  # average CoM speed over the evaluation window
    left_offset_m: float  # mean lateral offset of left/right footholds from the CoM path
    right_offset_m: float
    n_steps: int


def drift_m(result: ScenarioResult, window_s: float = 0.8) -> float:
    """Horizontal distance between the initial CoM and the CoM averaged over the last ``window_s``."""
    i0 = np.searchsorted(result.t, result.t[-1] - window_s)
    end = result.com[i0:, :2].mean(axis=0)
    return float(np.linalg.norm(end - result.com[0, :2]))


def max_excursion_m(result: ScenarioResult) -> float:
    return float(np.max(np.linalg.norm(result.com[:, :2] - result.com[0, :2], axis=1)))


def straight_figures(result: ScenarioResult, n_eval_steps: int = 12) -> StraightFigures:
    """Speed and step-width figures over the last ``n_eval_steps`` steps of a straight walk."""
    steps = result.steps[-n_eval_steps:]
    t0, t1 = steps[0].t_touchdown, steps[-1].t_touchdown
    speed = result.speed_over(t0, t1)
    i0, i1 = np.searchsorted(result.t, [t0, t1])
    # CoM path: least-squares line through the CoM over the window, in the walking direction
    com = result.com[i0:i1, :2]
    yaw = float(np.mean(result.pelvis_yaw[i0:i1]))
    lateral = np.array((-math.sin(yaw), math.cos(yaw)))
    path_lat = float(np.mean(com @ lateral))
    left = [np.dot(s.landed_xy, lateral) - path_lat for s in steps if s.foot == LEFT]
    right = [np.dot(s.landed_xy, lateral) - path_lat for s in steps if s.foot != LEFT]
    return StraightFigures(speed, float(np.mean(left)), float(np.mean(right)), len(steps))


def final_heading_error_rad(result: ScenarioResult, target_rad: float, window_s: float = 0.8) -> float:
    i0 = np.searchsorted(result.t, result.t[-1] - window_s)
    return float(math.remainder(float(np.mean(result.pelvis_yaw[i0:])) - target_rad, 2 * math.pi))


def placement_error_m(result: ScenarioResult) -> np.ndarray:
    """Distance between each landed foothold and its (frozen) ALIP target."""
    return np.array([math.dist(s.landed_xy, s.target_xy) for s in result.steps[1:]])


def saturation_percent(result: ScenarioResult) -> float:
    """Mean percentage of saturated joints over the run."""
    return 100.0 * float(np.mean(result.saturation))


def slip_p99_mps(result: ScenarioResult) -> float:
    """99th percentile of the stance-sole horizontal speed (docs/WALKING.md sec. 5: log foot slip).

    Dominated by the ~30 ms after each touchdown (impact slide); mid-stance it is a few mm/s.
    """
    return float(np.percentile(result.stance_slip_mps, 99)) if len(result.stance_slip_mps) else 0.0


def slip_median_mps(result: ScenarioResult) -> float:
    return float(np.median(result.stance_slip_mps)) if len(result.stance_slip_mps) else 0.0


# ---------------------------------------------------------------------------- stability verdict


@dataclass(frozen=True)
class StabilityCriteria:
    """Bounds over the final ``window_s`` of a run that say "walking normally again", not only "up".

    Defaults sit at 2-3x what undisturbed straight walking shows at 0.3-0.8 m/s (passivity law,
    lockstep, 1 s windows): saturation 2-6 % of joint-ticks, slip median 1-8 mm/s and p95 below
    0.25 m/s (the impact slide), speed within 0.015 m/s, lateral speed within 0.06 m/s, heading
    within 2.5 deg.
    """

    window_s: float = 1.0
    settle_s: float = 3.0  # the window must end at least this long after the last push ends
    max_saturation: float = 0.15  # mean fraction of saturated joints (joint-ticks)
    max_slip_median_mps: float = 0.05  # the stance foot sliding, not the impact slide
    max_slip_p95_mps: float = 0.4
    speed_tol_mps: float = 0.05  # plus speed_tol_frac of the command
    speed_tol_frac: float = 0.1
    max_lateral_speed_mps: float = 0.15
    heading_tol_deg: float = 10.0


@dataclass(frozen=True)
class StabilityVerdict:
    stable: bool
    reasons: tuple[str, ...]  # why not stable; empty when stable
    figures: dict[str, float]  # what was measured over the window


def commanded_heading_rad(result: ScenarioResult) -> float:
    """The heading the commands asked for: the sum of their per-step heading changes."""
    return float(sum(c[2] for c in result.commanded))


def stability_verdict(
    result: ScenarioResult,
    criteria: StabilityCriteria | None = None,
    v_cmd_mps: float | None = None,
    heading_rad: float | None = None,
) -> StabilityVerdict:
    """Is the robot walking stably at the end of the run? Judged over the final ``window_s``.

    ``v_cmd_mps`` defaults to the last commanded speed, ``heading_rad`` to the commanded heading
    (commanded_heading_rad). A fall, a window too soon after the last push, a saturation storm,
    a sliding stance foot, the CoM speed off the command, sideways drift or a heading off the
    command each add a reason.
    """
    c = criteria or StabilityCriteria()
    # after a fall the other checks only describe a robot going down: the fall is the reason
    fell = f"fell at t = {result.fall_time_s:.2f} s: {result.fall_reason}" if result.fallen else ""
    reasons: list[str] = []
    figs: dict[str, float] = {}
    n = len(result.t)
    t_end = float(result.t[-1]) if n else 0.0
    t0 = t_end - c.window_s
    if result.pushes:
        last = max(p.t_s + p.duration_s for p in result.pushes)
        figs["after_last_push_s"] = t_end - last
        if t_end - last < c.settle_s:
            reasons.append(f"window ends {t_end - last:.2f} s after the last push (< {c.settle_s} s)")
    i0 = int(np.searchsorted(result.t, t0))
    if n < 2 or t0 < result.t[0] or n - i0 < 2:
        reasons.append(f"run shorter than the {c.window_s} s window")
        return StabilityVerdict(False, (fell,) if fell else tuple(reasons), figs)
    if v_cmd_mps is None:
        v_cmd_mps = result.commanded[-1][1] if result.commanded else 0.0
    if heading_rad is None:
        heading_rad = commanded_heading_rad(result)
    sat = float(np.mean(result.saturation[i0:]))
    slip = result.stance_slip_mps[i0:]
    slip_med, slip_p95 = float(np.median(slip)), float(np.percentile(slip, 95))
    yaw = float(np.mean(result.pelvis_yaw[i0:]))
    d = result.com[-1, :2] - result.com[i0, :2]
    dt = float(result.t[-1] - result.t[i0])
    v_along = float((math.cos(yaw) * d[0] + math.sin(yaw) * d[1]) / dt)
    v_lat = float((-math.sin(yaw) * d[0] + math.cos(yaw) * d[1]) / dt)
    heading_err = math.degrees(math.remainder(yaw - heading_rad, 2 * math.pi))
    figs.update(
        saturation=sat,
        slip_median_mps=slip_med,
        slip_p95_mps=slip_p95,
        speed_mps=v_along,
        speed_cmd_mps=float(v_cmd_mps),
        lateral_speed_mps=v_lat,
        heading_error_deg=heading_err,
    )
    if sat > c.max_saturation:
        reasons.append(f"saturation storm: {100 * sat:.1f} % of joint-ticks (> {100 * c.max_saturation:.0f} %)")
    if slip_med > c.max_slip_median_mps:
        reasons.append(f"stance foot sliding: median {slip_med:.3f} m/s (> {c.max_slip_median_mps} m/s)")
    if slip_p95 > c.max_slip_p95_mps:
        reasons.append(f"stance foot slip p95 {slip_p95:.3f} m/s (> {c.max_slip_p95_mps} m/s)")
    tol = c.speed_tol_mps + c.speed_tol_frac * abs(v_cmd_mps)
    if abs(v_along - v_cmd_mps) > tol:
        reasons.append(f"speed {v_along:.3f} m/s, command {v_cmd_mps:.3f} m/s (tolerance {tol:.3f})")
    if abs(v_lat) > c.max_lateral_speed_mps:
        reasons.append(f"lateral drift {v_lat:.3f} m/s (> {c.max_lateral_speed_mps} m/s)")
    if abs(heading_err) > c.heading_tol_deg:
        reasons.append(f"heading off by {heading_err:.1f} deg (> {c.heading_tol_deg} deg)")
    if fell:
        reasons = [fell]
    return StabilityVerdict(not reasons, tuple(reasons), figs)


# ---------------------------------------------------------------------------- terrain, speed envelope


def speed_from_x(result: ScenarioResult, x0_m: float) -> tuple[float, float]:
    """(average horizontal speed along the heading from when the CoM passes x = ``x0_m`` to the
    end of the log, how far past ``x0_m`` the CoM got). (nan, progress) if it never got there."""
    progress = float(np.max(result.com[:, 0]) - x0_m) if len(result.t) else math.nan
    past = np.nonzero(result.com[:, 0] >= x0_m)[0]
    if len(past) == 0 or past[0] >= len(result.t) - 2:
        return math.nan, progress
    return result.speed_over(float(result.t[past[0]]), float(result.t[-1])), progress


@dataclass(frozen=True)
class HoldFigures:
    v_cmd_mps: float  # the held command
    held: bool  # walked the whole hold without falling
    speed_mps: float  # measured over the hold, one step of lag skipped at its start; nan if not held
    stood_at_end: bool  # ramped down and stands on both feet at the end


def hold_figures(result: ScenarioResult, hold_steps: int = 20) -> HoldFigures:
    """Figures of a speed-envelope run (scenarios.speed_envelope): the hold is the commands at the top speed.

    Held = all ``hold_steps`` hold commands were sent (a fall stops the commands) and no fall came
    before the last of those steps ended."""
    if not result.commanded:
        return HoldFigures(0.0, False, math.nan, False)
    v_top = max(c[1] for c in result.commanded)
    times = [c[0] for c in result.commanded if c[1] == v_top]
    step_s = float(np.median(np.diff([c[0] for c in result.commanded]))) if len(result.commanded) > 1 else 0.4
    t_end_hold = times[-1] + step_s
    held = len(times) >= max(hold_steps, 2) and (not result.fallen or result.fall_time_s > t_end_hold)
    speed = result.speed_over(times[1] + step_s, t_end_hold) if held else math.nan
    stood = not result.fallen and bool(result.mode[-1] == 0)
    return HoldFigures(float(v_top), bool(held), float(speed), stood)


def top_sustained_speed(holds: list[HoldFigures]) -> float:
    """Highest measured speed held through a whole hold without falling (0 if none)."""
    speeds = [h.speed_mps for h in holds if h.held and not math.isnan(h.speed_mps)]
    return max(speeds, default=0.0)

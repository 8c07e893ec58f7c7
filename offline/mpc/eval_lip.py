"""Paper Fig. 4b without the full body: a LIP robot replaces one ETH/UCY pedestrian.

``python -m offline.mpc.eval_lip --data $ETH_UCY --episodes 50 --plot logs/mpc/fig4b.png``

In a test scene of each split, one pedestrian (from its 8th annotation on) is
replaced by the LIP walker of ``services.mpc.lip_sim`` driven by planner +
``MpcCore`` at 10 Hz; every other pedestrian replays its recorded track and
does not react. The robot starts at the person's position, heading and
speed (clipped to the limits) and is sent to the person's final destination.
Which people, and the start / goal, come from ``crowd_data.substitution``
(the same choice as the full-body ``python -m tools.evaluate --dataset``).

Definitions (per episode):

* goal reached: within ``service.goal_tolerance_m`` of the goal before
  ``max(2 x GT duration, GT length / 0.4 m/s) + 10 s``;
* clearance: centre distance minus robot and pedestrian radii (shared limits),
  sampled every 0.02 s; a collision is clearance < 0;
* barrier h = clearance - ``barrier.margin_m`` (the MPC's barrier). A barrier
  violation is a touchdown where h < 0 for a pedestrian that had h >= 0 at the
  previous touchdown while the MPC call that committed the step (the last one
  before that touchdown) saw the pedestrian and reported a feasible plan: the
  discrete CBF promise h_{k+1} >= (1-gamma) h_k >= 0 broken, i.e. by a
  prediction error. Each violation also records that error (constant-velocity
  prediction of the committing call vs the recorded position) and whether it
  exceeded the MPC's allowance min(prediction_error_mps x tau,
  prediction_error_cap_m), the only case the barrier does not cover.
  Touchdowns with h < 0 that are not attributable (after an infeasible call,
  a pedestrian that appeared after the commitment, inside already at the
  previous touchdown or at the start) are counted separately
  ("h<0 unattributed"), as are infeasible MPC calls;
* path length ratio: robot path / the person's remaining GT path;
* time to goal, and the CoM path against the person's GT: mean distance at
  equal times over the GT duration (ADE-like) and at the GT end time.

Planners: ``straight`` is a STAND-IN (goal-directed straight path at the
person's mean speed, clipped, blind to the crowd), used until the learned
planner exists; ``stl`` / ``nostl`` use ``services.planner.social_planner`` with
``services/planner/models/<split>_<stl|nostl>.pt`` when present (a missing
model is skipped and noted under the table).
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np

from crowd_data.eth_ucy import SPLITS
from crowd_data.substitution import OBS_STEPS, pick_substitutions, substitution
from offline.mpc.scenes import STEP_S, Scene, load_test_scenes
from services.mpc.config import MpcConfig, load_mpc_config
from services.mpc.core import CrowdInput, MpcCore, PathInput, StepCommandOut
from services.mpc.lip_sim import LipWalker
from shared.limits import LocomotionLimits, load_limits

TICK_S = 0.1  # MPC re-plan period (10 Hz)
SUBSTEPS = 5  # clearance sampled every TICK_S / SUBSTEPS
NEIGHBOUR_RADIUS_M = 4.0
MODELS_DIR = Path(__file__).resolve().parents[1] / "planner" / "models"

# A planner maps (time, robot past [8, 2] ending at its current position, goal,
# neighbour pasts [M, 8, 2]) to 8 world-frame waypoints, 0.4 s apart after `time`.
Planner = Callable[[float, np.ndarray, np.ndarray, np.ndarray], np.ndarray]


def straight_line_planner(limits: LocomotionLimits, mean_speed_mps: float, horizon: int) -> Planner:
    """STAND-IN planner: waypoints on the straight line to the goal at a constant mean speed."""

    def plan(t_s: float, past: np.ndarray, goal: np.ndarray, neighbours: np.ndarray) -> np.ndarray:
        p = past[-1]
        d = goal - p
        dist = float(np.linalg.norm(d))
        along = np.minimum(mean_speed_mps * STEP_S * np.arange(1, horizon + 1), dist)
        return p + along[:, None] * (d / dist if dist > 1e-9 else np.zeros(2))

    return plan


def learned_planner(model_path: Path, seed: int = 0) -> Planner | None:
    """The trained TorchScript planner through ``services.planner.social_planner`` (None if the file is missing)."""
    if not model_path.exists():
        return None
    import torch  # noqa: PLC0415 - only the learned planners need torch

    from services.planner.social_planner import SocialPlanner  # noqa: PLC0415

    torch.set_num_threads(1)  # 2 shared cores; the planner runs in its own process in the stack too
    planner = SocialPlanner(model_path, seed=seed)

    def plan(t_s: float, past: np.ndarray, goal: np.ndarray, neighbours: np.ndarray) -> np.ndarray:
        return planner.plan(past, neighbours, goal).path

    return plan


@dataclasses.dataclass
class EpisodeResult:
    split: str
    scene: str
    ped_id: int
    planner: str
    goal_reached: bool
    time_to_goal_s: float  # nan when not reached
    gt_duration_s: float
    min_clearance_m: float  # distance minus radii, over the episode (inf if alone)
    collisions: int  # 0.02 s samples with clearance < 0
    barrier_violations: int  # see module docstring
    violations_beyond_prediction_bound: int  # ... of which the person moved off its prediction by more than
    # the MPC's allowance min(prediction_error_mps x tau, prediction_error_cap_m)
    inside_unattributed: int
    touchdowns: int
    mpc_calls: int
    infeasible_calls: int
    path_length_ratio: float
    ade_to_gt_m: float
    fde_to_gt_m: float
    solve_times_us: list[float] = dataclasses.field(default_factory=list, repr=False)
    # violations: (time, person, h before, h after, prediction error, allowance)
    events: list[tuple[float, int, float, float, float, float]] = dataclasses.field(default_factory=list)
    robot_xy: np.ndarray | None = dataclasses.field(default=None, repr=False)
    foot_xy: np.ndarray | None = dataclasses.field(default=None, repr=False)
    window_s: tuple[float, float] = (0.0, 0.0)


def run_episode(
    scene: Scene,
    track_idx: int,
    core: MpcCore,
    planner: Planner,
    split: str = "",
    planner_name: str = "",
    keep_trajectory: bool = False,
) -> EpisodeResult:
    """Substitute track ``track_idx`` by the LIP robot and run to the goal or the time limit."""
    limits, cfg = core.limits, core.config
    track = scene.tracks[track_idx]
    sub = substitution(scene.tracks, track_idx)  # start, heading and goal: shared with tools.evaluate
    start = sub.start_index
    t0 = sub.t0_s
    p0 = np.asarray(sub.start_xy)
    d0 = track.xy_m[start] - track.xy_m[start - 1]
    heading0 = sub.start_yaw_rad
    speed0 = min(max(float(np.linalg.norm(d0)) / STEP_S, 0.0), limits.v_sag_max_mps)
    goal = np.asarray(sub.goal_xy)
    gt_t = track.t_s[start:] - t0
    gt_xy = sub.gt_path(track)
    gt_length = sub.gt_length_m
    gt_duration = sub.gt_duration_s
    t_limit = max(2.0 * gt_duration, gt_length / 0.4) + 10.0

    walker = LipWalker(core.model, float(p0[0]), float(p0[1]), heading0, speed0)
    core.reset()
    core.set_goal(float(goal[0]), float(goal[1]))
    past = list(track.xy_m[start - OBS_STEPS + 1 : start + 1])  # robot's own 0.4 s history
    r_hit = limits.robot_radius_m + limits.pedestrian_radius_m
    r_safe = r_hit + cfg.barrier.margin_m
    res = EpisodeResult(
        split=split,
        scene=scene.name,
        ped_id=track.ped_id,
        planner=planner_name,
        goal_reached=False,
        time_to_goal_s=math.nan,
        gt_duration_s=gt_duration,
        min_clearance_m=math.inf,
        collisions=0,
        barrier_violations=0,
        violations_beyond_prediction_bound=0,
        inside_unattributed=0,
        touchdowns=0,
        mpc_calls=0,
        infeasible_calls=0,
        path_length_ratio=math.nan,
        ade_to_gt_m=math.nan,
        fde_to_gt_m=math.nan,
    )
    ids0, pos0, _ = scene.crowd_at(t0, exclude=track_idx)
    h_prev = {int(i): float(v) for i, v in zip(ids0, np.linalg.norm(pos0 - p0, axis=1) - r_safe)}
    cmd: StepCommandOut | None = None
    # the latest call's feasibility and the pedestrians it knew; its command starts the next step
    latest_feasible, latest_known, latest_crowd = True, set(), (0.0, {})
    step_feasible, step_known, step_crowd = False, set(), (0.0, {})  # the call that started this step (none yet)
    b = cfg.barrier
    robot_xy = [walker.position.copy()]
    feet = []
    gt_err = []
    length = 0.0
    n_ticks = int(math.ceil(t_limit / TICK_S))
    for tick in range(n_ticks):
        t_rel = tick * TICK_S
        t_abs = t0 + t_rel
        if tick % int(round(STEP_S / TICK_S)) == 0:  # planner at 2.5 Hz
            neigh = _neighbour_pasts(scene, track_idx, t_abs, walker.position)
            wp = planner(t_rel, np.asarray(past[-OBS_STEPS:]), goal, neigh)
            core.set_path(PathInput(t_rel, np.asarray(wp, dtype=float), STEP_S))
        ids, pos, vel = scene.crowd_at(t_abs, exclude=track_idx)
        core.set_crowd(CrowdInput(t_rel, pos, vel))
        state = walker.state()
        if core.due(t_rel, state.step_index):
            cmd = core.step(state)
            res.mpc_calls += 1
            res.solve_times_us.append(cmd.solve_time_us)
            if cmd.infeasible:
                res.infeasible_calls += 1
            latest_feasible, latest_known = not cmd.infeasible, {int(i) for i in ids}
            latest_crowd = (t_rel, {int(i): (p, v) for i, p, v in zip(ids, pos, vel)})
        if np.linalg.norm(walker.position - goal) <= core.goal_tolerance_m:
            res.goal_reached = True
            res.time_to_goal_s = t_rel
            break
        # advance, sampling clearance and checking the barrier at touchdowns
        for _ in range(SUBSTEPS):
            prev_xy = walker.position
            touched = walker.advance(TICK_S / SUBSTEPS, cmd)
            xy = walker.position
            length += float(np.linalg.norm(xy - prev_xy))
            ids_s, pos_s, _ = scene.crowd_at(t0 + walker.time_s, exclude=track_idx)
            if len(ids_s):
                clearance = np.linalg.norm(pos_s - xy, axis=1) - r_hit
                c_min = float(clearance.min())
                res.min_clearance_m = min(res.min_clearance_m, c_min)
                res.collisions += int(c_min < 0.0)
            if touched:
                res.touchdowns += 1
                feet.append(walker.foot.copy())
                h_now = {}
                if len(ids_s):
                    h = np.linalg.norm(pos_s - xy, axis=1) - r_safe
                    h_now = {int(i): float(v) for i, v in zip(ids_s, h)}
                for pid, hv in h_now.items():
                    if hv < 0.0:
                        before = h_prev.get(pid)
                        if not step_feasible or pid not in step_known or before is None or before < 0.0:
                            res.inside_unattributed += 1  # infeasible / unaware call, or not outside before
                        else:
                            res.barrier_violations += 1
                            # the committing call's constant-velocity prediction of this person, vs the truth
                            t_call, seen = step_crowd
                            p_c, v_c = seen[pid]
                            tau = walker.time_s - t_call
                            err = float(np.linalg.norm(p_c + tau * v_c - pos_s[list(ids_s).index(pid)]))
                            bound = min(b.prediction_error_mps * tau, b.prediction_error_cap_m)
                            res.violations_beyond_prediction_bound += int(err > bound)
                            res.events.append((walker.time_s, pid, before, hv, err, bound))
                h_prev = h_now
                step_feasible, step_known, step_crowd = latest_feasible, latest_known, latest_crowd
        if (tick + 1) % int(round(STEP_S / TICK_S)) == 0:
            past.append(walker.position.copy())
        robot_xy.append(walker.position.copy())
        if walker.time_s <= gt_duration + 1e-9:
            g = np.array([np.interp(walker.time_s, gt_t, gt_xy[:, 0]), np.interp(walker.time_s, gt_t, gt_xy[:, 1])])
            gt_err.append(float(np.linalg.norm(walker.position - g)))
    res.path_length_ratio = length / gt_length if gt_length > 1e-6 else math.nan
    if gt_err:
        res.ade_to_gt_m = float(np.mean(gt_err))
        res.fde_to_gt_m = gt_err[-1]
    if keep_trajectory:
        res.robot_xy = np.asarray(robot_xy)
        res.foot_xy = np.asarray(feet) if feet else np.zeros((0, 2))
        res.window_s = (t0, t0 + walker.time_s)
    return res


def _neighbour_pasts(scene: Scene, exclude: int, t_abs: float, robot_xy: np.ndarray) -> np.ndarray:
    """8-step pasts of pedestrians within 4 m of the robot now (planner input)."""
    ids, pos, _ = scene.crowd_at(t_abs, exclude=exclude)
    if len(ids) == 0:
        return np.zeros((0, OBS_STEPS, 2))
    near = np.flatnonzero(np.linalg.norm(pos - robot_xy, axis=1) <= NEIGHBOUR_RADIUS_M)
    out = []
    for j in near:
        h = scene.history(scene.index_of(int(ids[j])), t_abs, OBS_STEPS)
        if len(h) == OBS_STEPS:
            out.append(h)
    return np.asarray(out) if out else np.zeros((0, OBS_STEPS, 2))


# --------------------------------------------------------------------------- reporting


def summarise(results: Sequence[EpisodeResult]) -> dict[str, float]:
    n = len(results)
    reached = [r for r in results if r.goal_reached]
    finite_clear = [r.min_clearance_m for r in results if math.isfinite(r.min_clearance_m)]
    solve = np.concatenate([np.asarray(r.solve_times_us) for r in results]) if results else np.zeros(0)
    return {
        "episodes": n,
        "goal_reached_pct": 100.0 * len(reached) / n if n else math.nan,
        "min_clearance_m": float(np.min(finite_clear)) if finite_clear else math.inf,
        "median_min_clearance_m": float(np.median(finite_clear)) if finite_clear else math.inf,
        "collision_episodes": sum(r.collisions > 0 for r in results),
        "barrier_violations": sum(r.barrier_violations for r in results),
        "violations_beyond_bound": sum(r.violations_beyond_prediction_bound for r in results),
        "inside_unattributed": sum(r.inside_unattributed for r in results),
        "infeasible_calls": sum(r.infeasible_calls for r in results),
        "mpc_calls": sum(r.mpc_calls for r in results),
        "infeasible_episodes": sum(r.infeasible_calls > 0 for r in results),
        "path_length_ratio": float(np.nanmean([r.path_length_ratio for r in results])) if n else math.nan,
        "time_to_goal_s": float(np.mean([r.time_to_goal_s for r in reached])) if reached else math.nan,
        "gt_time_s": float(np.mean([r.gt_duration_s for r in reached])) if reached else math.nan,
        "ade_to_gt_m": float(np.nanmean([r.ade_to_gt_m for r in results])) if n else math.nan,
        "fde_to_gt_m": float(np.nanmean([r.fde_to_gt_m for r in results])) if n else math.nan,
        "solve_median_us": float(np.median(solve)) if solve.size else math.nan,
        "solve_p99_us": float(np.percentile(solve, 99)) if solve.size else math.nan,
    }


def markdown_table(rows: list[tuple[str, str, dict[str, float]]]) -> str:
    head = (
        "| split | planner | episodes | goal reached % | min clearance m (min / median) | collision episodes "
        "| barrier violations while feasible (beyond prediction bound) | h<0 unattributed "
        "| infeasible calls / episodes "
        "| path length ratio | time to goal s (GT) | CoM vs GT ADE / FDE m | solve median / p99 us |"
    )
    sep = "|" + "---|" * 13
    lines = [head, sep]
    for split, planner, s in rows:
        lines.append(
            f"| {split} | {planner} | {s['episodes']} | {s['goal_reached_pct']:.1f} "
            f"| {s['min_clearance_m']:.2f} / {s['median_min_clearance_m']:.2f} | {s['collision_episodes']} "
            f"| {s['barrier_violations']} ({s['violations_beyond_bound']}) | {s['inside_unattributed']} "
            f"| {s['infeasible_calls']} of {s['mpc_calls']} / {s['infeasible_episodes']} "
            f"| {s['path_length_ratio']:.2f} | {s['time_to_goal_s']:.1f} ({s['gt_time_s']:.1f}) "
            f"| {s['ade_to_gt_m']:.2f} / {s['fde_to_gt_m']:.2f} "
            f"| {s['solve_median_us']:.0f} / {s['solve_p99_us']:.0f} |"
        )
    return "\n".join(lines)


def plot_episode(scene: Scene, res: EpisodeResult, track_idx: int, path: Path) -> None:
    """Fig. 4b-style top view: crowd tracks, GT of the substituted person, LIP CoM path, footsteps."""
    import matplotlib  # noqa: PLC0415 - only the plotting path needs it

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt  # noqa: PLC0415

    t_lo, t_hi = res.window_s
    fig, ax = plt.subplots(figsize=(7, 6))
    for i, tr in enumerate(scene.tracks):
        if i == track_idx:
            continue
        sel = (tr.t_s >= t_lo) & (tr.t_s <= t_hi)
        if sel.sum() >= 2:
            ax.plot(tr.xy_m[sel, 0], tr.xy_m[sel, 1], color="0.6", lw=1)
            ax.plot(tr.xy_m[sel, 0][-1], tr.xy_m[sel, 1][-1], "o", color="0.6", ms=3)
    gt = scene.tracks[track_idx]
    sel = gt.t_s >= t_lo
    ax.plot(gt.xy_m[sel, 0], gt.xy_m[sel, 1], "--", color="tab:green", lw=2, label="substituted person (GT)")
    if res.robot_xy is not None:
        ax.plot(res.robot_xy[:, 0], res.robot_xy[:, 1], color="tab:blue", lw=2, label="LIP CoM (planner + MPC)")
    if res.foot_xy is not None and len(res.foot_xy):
        ax.plot(res.foot_xy[:, 0], res.foot_xy[:, 1], ".", color="tab:orange", ms=5, label="foot placements")
    ax.plot(*gt.xy_m[-1], "*", color="tab:red", ms=14, label="goal")
    ax.set_aspect("equal")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_title(
        f"{res.split}/{res.scene} ped {res.ped_id}, planner {res.planner}: "
        f"goal {'reached' if res.goal_reached else 'missed'}, min clearance {res.min_clearance_m:.2f} m"
    )
    ax.legend(loc="best", fontsize=8)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120, bbox_inches="tight")
    plt.close(fig)


# --------------------------------------------------------------------------- CLI


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--data", type=Path, required=True, help="ETH/UCY root (folders eth, hotel, univ, zara1, zara2)")
    ap.add_argument("--splits", nargs="+", default=list(SPLITS), choices=SPLITS)
    ap.add_argument("--episodes", type=int, default=50, help="substitutions per split")
    ap.add_argument("--planners", nargs="+", default=["stl", "nostl", "straight"])
    ap.add_argument("--config", type=Path, default=None, help="MPC config TOML (default services/mpc/config.toml)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--plot", type=Path, default=None, help="PNG of one episode (Fig. 4b style)")
    ap.add_argument("--out", type=Path, default=None, help="also write the markdown table here")
    ap.add_argument("--no-progress", action="store_true")
    args = ap.parse_args(argv)

    from tqdm import tqdm  # noqa: PLC0415

    limits = load_limits()
    cfg: MpcConfig = load_mpc_config(args.config) if args.config else load_mpc_config()
    core = MpcCore(limits, cfg)
    rows: list[tuple[str, str, dict[str, float]]] = []
    plotted = False
    notes = []
    t_start = time.perf_counter()
    for split in args.splits:
        scenes = load_test_scenes(args.data, split)
        subs = pick_substitutions([sc.tracks for sc in scenes], args.episodes, np.random.default_rng(args.seed))
        for pname in args.planners:
            planner_for: Callable[[Scene, int], Planner] | None
            if pname == "straight":
                label = "straight (STAND-IN)"

                def planner_for(sc: Scene, ti: int) -> Planner:
                    tr = sc.tracks[ti]
                    mean = tr.path_length_m / max(tr.duration_s, 1e-6)
                    speed = min(max(mean, 0.3), limits.v_sag_max_mps / core.model.touchdown_to_mean_speed)
                    return straight_line_planner(limits, speed, core.N)
            else:
                label = pname
                learned = learned_planner(MODELS_DIR / f"{split}_{pname}.pt")
                if learned is None:
                    notes.append(f"{split}/{pname}: model file {MODELS_DIR.name}/{split}_{pname}.pt missing, skipped")
                    continue

                def planner_for(sc: Scene, ti: int, _p: Planner = learned) -> Planner:
                    return _p

            results = []
            for si, ti in tqdm(subs, desc=f"{split}/{pname}", disable=args.no_progress, file=sys.stderr):
                want_plot = args.plot is not None and not plotted
                r = run_episode(scenes[si], ti, core, planner_for(scenes[si], ti), split, label, want_plot)
                interacting = cfg.barrier.margin_m <= r.min_clearance_m < 0.8  # passed close, stayed outside
                if want_plot and r.goal_reached and interacting and r.infeasible_calls == 0:
                    plot_episode(scenes[si], r, ti, args.plot)
                    plotted = True
                results.append(r)
            rows.append((split, label, summarise(results)))
    table = markdown_table(rows)
    all_rows = [s for _, _, s in rows]
    text = table + "\n"
    if all_rows:
        text += (
            f"\nTotal: {sum(s['episodes'] for s in all_rows)} episodes, "
            f"{sum(s['barrier_violations'] for s in all_rows)} barrier violations while feasible "
            f"({sum(s['violations_beyond_bound'] for s in all_rows)} with a prediction error beyond the "
            f"MPC's allowance), "
            f"{sum(s['infeasible_calls'] for s in all_rows)} infeasible MPC calls; "
            f"wall time {time.perf_counter() - t_start:.0f} s.\n"
        )
    for n in notes:
        text += f"\nNote: {n}"
    print(text)
    if args.out:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(text + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

"""Fig. 4b evaluation plumbing on a synthetic two-person scene (no dataset needed)."""

from __future__ import annotations

import math

import numpy as np

from offline.mpc import eval_lip
from offline.mpc.scenes import STEP_S, Scene, Track
from services.mpc.config import load_mpc_config
from services.mpc.core import MpcCore
from shared.limits import load_limits


def _scene() -> Scene:
    t = np.arange(30) * STEP_S
    walker = Track(1, t, np.column_stack([0.4 * np.arange(30) * 0.8, np.zeros(30)]))  # substituted, 0.8 m/s
    oncoming = Track(2, t, np.column_stack([12.0 - 0.5 * np.arange(30), 0.05 * np.ones(30)]))  # 1.25 m/s head-on
    return Scene("synthetic", [walker, oncoming])


def test_crowd_query_interpolates_and_excludes() -> None:
    sc = _scene()
    ids, pos, vel = sc.crowd_at(1.0, exclude=0)
    assert list(ids) == [2]
    np.testing.assert_allclose(pos[0], [12.0 - 1.25 * 1.0, 0.05], atol=1e-9)
    np.testing.assert_allclose(vel[0], [-1.25, 0.0], atol=1e-9)
    assert len(sc.crowd_at(100.0)[0]) == 0


def test_substituted_episode_reaches_goal_and_keeps_the_barrier() -> None:
    limits, cfg = load_limits(), load_mpc_config()
    core = MpcCore(limits, cfg)
    sc = _scene()
    planner = eval_lip.straight_line_planner(limits, 0.8, core.N)
    res = eval_lip.run_episode(sc, 0, core, planner, "synthetic", "straight", keep_trajectory=True)
    assert res.goal_reached and math.isfinite(res.time_to_goal_s)
    assert res.barrier_violations == 0 and res.collisions == 0
    assert res.min_clearance_m >= cfg.barrier.margin_m
    assert res.mpc_calls >= res.touchdowns  # 10 Hz re-plans between steps
    again = eval_lip.run_episode(sc, 0, core, planner, "synthetic", "straight", keep_trajectory=True)
    np.testing.assert_array_equal(res.robot_xy, again.robot_xy)  # episodes reproduce exactly
    table = eval_lip.markdown_table([("synthetic", "straight", eval_lip.summarise([res, again]))])
    assert table.splitlines()[0].startswith("| split | planner |") and "| synthetic | straight | 2 |" in table

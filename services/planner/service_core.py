"""Pure planner step (no Zenoh, no clock): what the planner service runs at 2.5 Hz.

``PlannerCore.step(crowd, robot, goal, now_s=..., robot_stamp_s=..., crowd_stamp_s=...)``
returns ``(path_xy [8,2], samples [K,8,2], scores)``. Inputs are world-frame meters.

Stale / invalid input handling (docs/ARCHITECTURE.md "Failure behaviour"):

* robot history missing, non-finite or older than ``robot_timeout_s``: no plan is
  made; the path holds the last known robot position (``fallback="hold"``), and
  the MPC's own goal-directed fallback takes over;
* goal missing or non-finite: hold as well (``goal_missing``);
* crowd older than ``crowd_timeout_s``: still planned with, but flagged
  (``crowd_stale``) so the consumer can slow down;
* people whose current position is non-finite are dropped and counted
  (``dropped_people``); earlier NaN steps are a normal partial history.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from services.planner.social_planner import SocialPlanner


@dataclasses.dataclass(frozen=True)
class PlannerCoreConfig:
    model_path: Path
    num_samples: int = 20
    seed: int = 0
    max_neighbours: int = 64
    robot_timeout_s: float = 0.5
    crowd_timeout_s: float = 0.5
    selection: str = "mode"


@dataclasses.dataclass(frozen=True)
class PlanScores:
    violation: np.ndarray  # [K'] normalised STL violation per candidate (empty on fallback)
    goal_distance_m: np.ndarray  # [K'] endpoint-to-goal distance per candidate
    selected: int  # index of the returned path in the candidates, -1 on fallback
    num_neighbours: int
    dropped_people: int
    robot_stale: bool
    crowd_stale: bool
    goal_missing: bool
    fallback: str  # "" (planned) or "hold"


class PlannerCore:
    """Configure once (load the TorchScript file), then call :meth:`step` per cycle."""

    def __init__(self, cfg: PlannerCoreConfig) -> None:
        self.cfg = cfg
        self.planner = SocialPlanner(
            cfg.model_path,
            num_samples=cfg.num_samples,
            seed=cfg.seed,
            max_neighbours=cfg.max_neighbours,
            selection=cfg.selection,
        )
        self.horizon = self.planner.horizon
        self._last_robot_xy: np.ndarray | None = None

    def step(
        self,
        crowd_xy_histories: np.ndarray | Sequence[np.ndarray],
        robot_xy_history: np.ndarray | None,
        goal_xy: np.ndarray | Sequence[float] | None,
        now_s: float | None = None,
        robot_stamp_s: float | None = None,
        crowd_stamp_s: float | None = None,
    ) -> tuple[np.ndarray, np.ndarray, PlanScores]:
        robot = None if robot_xy_history is None else np.asarray(robot_xy_history, dtype=np.float64)
        robot_ok = (
            robot is not None
            and robot.ndim == 2
            and robot.shape[0] > 0
            and robot.shape[1] == 2
            and bool(np.isfinite(robot).all())
        )
        robot_stale = not robot_ok or self._older(now_s, robot_stamp_s, self.cfg.robot_timeout_s)
        crowd_stale = self._older(now_s, crowd_stamp_s, self.cfg.crowd_timeout_s)
        goal = None if goal_xy is None else np.asarray(goal_xy, dtype=np.float64).reshape(-1)
        goal_missing = goal is None or goal.shape != (2,) or not bool(np.isfinite(goal).all())
        if robot_ok:
            self._last_robot_xy = robot[-1].copy()
        people, dropped = self._clean_crowd(crowd_xy_histories)
        if robot_stale or goal_missing:
            return self._hold(
                people_count=0,
                dropped=dropped,
                robot_stale=robot_stale,
                crowd_stale=crowd_stale,
                goal_missing=goal_missing,
            )
        res = self.planner.plan(robot, people, goal)
        scores = PlanScores(
            res.violation, res.goal_distance_m, res.index, res.num_neighbours, dropped, False, crowd_stale, False, ""
        )
        # every candidate (samples, mode decode, arrival paths), so ``selected`` indexes into them
        return res.path, res.samples, scores

    @staticmethod
    def _older(now_s: float | None, stamp_s: float | None, timeout_s: float) -> bool:
        return now_s is not None and stamp_s is not None and now_s - stamp_s > timeout_s

    @staticmethod
    def _clean_crowd(crowd: np.ndarray | Sequence[np.ndarray]) -> tuple[list[np.ndarray], int]:
        kept, dropped = [], 0
        for h in crowd:
            a = np.asarray(h, dtype=np.float64)
            if a.ndim != 2 or a.shape[1] != 2 or a.shape[0] == 0 or not np.isfinite(a[-1]).all():
                dropped += 1
                continue
            kept.append(a)
        return kept, dropped

    def _hold(
        self, people_count: int, dropped: int, robot_stale: bool, crowd_stale: bool, goal_missing: bool
    ) -> tuple[np.ndarray, np.ndarray, PlanScores]:
        here = self._last_robot_xy if self._last_robot_xy is not None else np.full(2, np.nan)
        path = np.repeat(here[None], self.horizon, axis=0)
        scores = PlanScores(
            np.zeros(0), np.zeros(0), -1, people_count, dropped, robot_stale, crowd_stale, goal_missing, "hold"
        )
        return path, np.zeros((0, self.horizon, 2)), scores

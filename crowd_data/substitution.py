"""ETH/UCY substitution episodes: the robot takes the place of one recorded pedestrian.

One place for the choice used by both evaluations (paper Sec. IV-C): the LIP-only one
(``offline.mpc.eval_lip``) and the full-body one (``python -m tools.evaluate --dataset``).

* eligible person: a track of at least 16 annotations (8 to observe, then some walking) that
  travels at least 3 m from its 8th annotation to its end;
* the episode starts at that 8th annotation (the planner's 8 observed steps, 3.2 s): the robot
  starts at the person's position there, heading along the person's last step (toward the goal
  if the person stood still), and is sent to the person's last position (end of the track);
* ``count`` substitutions per split are drawn without replacement from all eligible
  (scene, person) pairs of the split's test recordings, seeded.

Times: ``Track.t_s`` is the absolute dataset time (frame id / 10 x 0.4 s); the sim's replay
counts from the file's first frame (``crowd.dataset_start_s``), hence ``replay_start_s``.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from crowd_data.eth_ucy import FRAME_ID_STEP, read_trajectory_file

STEP_S = 0.4  # 10 frame ids = 0.4 s (dataset README)
OBS_STEPS = 8  # the planner's observed steps: the episode starts at the 8th annotation
MIN_STEPS = 16
MIN_TRAVEL_M = 3.0


@dataclasses.dataclass(frozen=True)
class Track:
    ped_id: int
    t_s: np.ndarray  # (K,) annotation times, 0.4 s apart, no gaps (dataset README)
    xy_m: np.ndarray  # (K, 2)

    @property
    def duration_s(self) -> float:
        return float(self.t_s[-1] - self.t_s[0])

    @property
    def path_length_m(self) -> float:
        return float(np.linalg.norm(np.diff(self.xy_m, axis=0), axis=1).sum())


def tracks_from_rows(rows: np.ndarray) -> list[Track]:
    """Per-pedestrian tracks (ascending id) of parsed ``frame ped x y`` rows."""
    tracks = []
    for pid in np.unique(rows[:, 1]):
        sel = rows[rows[:, 1] == pid]
        sel = sel[np.argsort(sel[:, 0], kind="stable")]
        tracks.append(Track(int(pid), sel[:, 0] / FRAME_ID_STEP * STEP_S, sel[:, 2:4].copy()))
    return tracks


def read_tracks(path: str | Path) -> list[Track]:
    return tracks_from_rows(read_trajectory_file(path))


def eligible_tracks(
    tracks: Sequence[Track], min_steps: int = MIN_STEPS, min_travel_m: float = MIN_TRAVEL_M
) -> list[int]:
    """Track indices long enough to observe 8 steps and then walk somewhere."""
    out = []
    for i, tr in enumerate(tracks):
        long_enough = len(tr.t_s) >= max(min_steps, OBS_STEPS + 2)
        if long_enough and np.linalg.norm(tr.xy_m[-1] - tr.xy_m[OBS_STEPS - 1]) >= min_travel_m:
            out.append(i)
    return out


def pick_substitutions(
    scenes: Sequence[Sequence[Track]], count: int, rng: np.random.Generator
) -> list[tuple[int, int]]:
    """``count`` (scene index, track index) pairs drawn without replacement, spread over the scenes.

    ``scenes``: one track list per recording. Fewer eligible pairs than ``count``: all of them.
    """
    pool = [(si, ti) for si, tracks in enumerate(scenes) for ti in eligible_tracks(tracks)]
    if count >= len(pool):
        return pool
    pick = rng.choice(len(pool), size=count, replace=False)
    return [pool[i] for i in sorted(pick)]


@dataclasses.dataclass(frozen=True)
class Substitution:
    """Robot start and goal taken from one person's track (see the module docstring)."""

    ped_id: int
    track_index: int
    start_index: int  # annotation index of the start
    t0_s: float  # absolute dataset time of the start
    replay_start_s: float  # the same, counted from the recording's first frame (crowd.dataset_start_s)
    start_xy: tuple[float, float]
    start_yaw_rad: float
    goal_xy: tuple[float, float]
    gt_duration_s: float  # the person's time from start to goal
    gt_length_m: float  # the person's path length from start to goal

    def gt_path(self, track: Track) -> np.ndarray:
        """The person's recorded positions from the start on (``[K, 2]``)."""
        return track.xy_m[self.start_index :]


def substitution(tracks: Sequence[Track], track_index: int) -> Substitution:
    """The substitution of ``tracks[track_index]`` (all tracks of the recording give its time origin)."""
    track = tracks[track_index]
    if len(track.t_s) < OBS_STEPS + 1:
        raise ValueError(f"pedestrian {track.ped_id}: {len(track.t_s)} annotations, need at least {OBS_STEPS + 1}")
    start = OBS_STEPS - 1
    t0 = float(track.t_s[start])
    first_t = min(float(tr.t_s[0]) for tr in tracks)
    p0 = track.xy_m[start]
    goal = track.xy_m[-1]
    d0 = track.xy_m[start] - track.xy_m[start - 1]
    if float(np.linalg.norm(d0)) < 1e-6:  # standing still at the start: face the goal
        d0 = goal - p0
    gt_xy = track.xy_m[start:]
    return Substitution(
        ped_id=int(track.ped_id),
        track_index=track_index,
        start_index=start,
        t0_s=t0,
        replay_start_s=round(t0 - first_t, 6),  # a multiple of 0.4 s: no 380.40000000000003
        start_xy=(float(p0[0]), float(p0[1])),
        start_yaw_rad=math.atan2(float(d0[1]), float(d0[0])),
        goal_xy=(float(goal[0]), float(goal[1])),
        gt_duration_s=float(track.t_s[-1] - t0),
        gt_length_m=float(np.linalg.norm(np.diff(gt_xy, axis=0), axis=1).sum()),
    )

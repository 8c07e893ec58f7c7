"""ETH/UCY substitution episodes for the full-body evaluation (paper Sec. IV-C).

Digit takes the place of one pedestrian of a held-out test recording: start pose and goal from
that person's track (``crowd_data.substitution``, the same choice as the LIP-only
``offline.mpc.eval_lip``), the person is left out of the replay (``crowd.dataset_exclude_ids``)
and everybody else is replayed as recorded from the person's start on (``crowd.dataset_start_s``).
The replayed people do not react to the robot.

``--dataset`` is the ETH/UCY root (``<split>/test/*.txt`` per leave-one-out split; each split
uses its own planner model, trained without that scene) or one trajectory file (its stem is
the "split"; the planner is ``--planner-split``'s).

Time limit per episode: ``min(cap, max(2 x the person's time, the person's path / 0.4 m/s) +
5 s)``. The floor speed matters: ETH people walk ~2.3 m/s in this data (HOTEL ~1.5, ZARA
~1.2), twice their time would ask Digit for more than its 1 m/s top speed; the 5 s cover the
stand-to-walk start (the person is already walking at the start, the robot stands).
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np

from crowd_data.eth_ucy import SPLITS, split_files
from crowd_data.substitution import Substitution, pick_substitutions, read_tracks, substitution
from tools.demo.episode import EpisodeSpec

TIME_FACTOR = 2.0  # x the person's own time from start to goal
MIN_SPEED_MPS = 0.4  # ... but never asking for more than this mean speed
START_SLACK_S = 5.0  # stand-to-walk start of the robot
DEFAULT_CAP_S = 60.0


@dataclasses.dataclass(frozen=True)
class SubstitutionEpisode:
    split: str
    file: str  # the recording replayed
    index: int  # episode index within the split (also the episode seed)
    sub: Substitution
    time_limit_s: float
    gt_path: tuple[tuple[float, float], ...]  # the person's recorded positions from the start on

    @property
    def scene(self) -> str:
        return Path(self.file).stem

    @property
    def name(self) -> str:
        return f"{self.split}-{self.scene}-p{self.sub.ped_id}"

    def meta(self) -> dict:
        """Fields merged into the episode's result row (``scenario`` = split, for the tables)."""
        return {
            "scenario": self.split,
            "seed": self.index,
            "dataset_file": self.file,
            "scene": self.scene,
            "ped_id": self.sub.ped_id,
            "dataset_start_s": self.sub.replay_start_s,
            "start_xy": list(self.sub.start_xy),
            "start_yaw_rad": self.sub.start_yaw_rad,
            "goal_xy": list(self.sub.goal_xy),
            "gt_duration_s": self.sub.gt_duration_s,
            "gt_length_m": self.sub.gt_length_m,
            "time_limit_s": self.time_limit_s,
            "gt_path": [list(p) for p in self.gt_path],
        }


def time_limit_s(sub: Substitution, cap_s: float = DEFAULT_CAP_S) -> float:
    """See the module docstring."""
    return min(cap_s, max(TIME_FACTOR * sub.gt_duration_s, sub.gt_length_m / MIN_SPEED_MPS) + START_SLACK_S)


def dataset_scenes(path: str | Path, splits: list[str] | None = None) -> list[tuple[str, list[Path]]]:
    """``(split, test files)`` for an ETH/UCY root, or ``(stem, [file])`` for one trajectory file."""
    path = Path(path)
    if path.is_file():
        if splits:
            raise ValueError(f"--splits needs the ETH/UCY root as --dataset, got the file {path}")
        return [(path.stem, [path])]
    if not path.is_dir():
        raise FileNotFoundError(f"--dataset {path}: no such file or folder")
    chosen = list(splits or SPLITS)
    bad = [s for s in chosen if s not in SPLITS]
    if bad:
        raise ValueError(f"unknown split(s) {bad}, expected some of {', '.join(SPLITS)}")
    return [(s, split_files(path, s, "test")) for s in chosen]


def substitution_episodes(
    path: str | Path,
    per_split: int,
    splits: list[str] | None = None,
    seed: int = 0,
    cap_s: float = DEFAULT_CAP_S,
) -> list[SubstitutionEpisode]:
    """``per_split`` substitutions of each split's test recordings (seeded, as eval_lip draws them)."""
    episodes = []
    for split, files in dataset_scenes(path, splits):
        scenes = [read_tracks(f) for f in files]
        picks = pick_substitutions(scenes, per_split, np.random.default_rng(seed))
        for k, (si, ti) in enumerate(picks):
            sub = substitution(scenes[si], ti)
            gt = tuple((float(x), float(y)) for x, y in sub.gt_path(scenes[si][ti]))
            episodes.append(SubstitutionEpisode(split, str(files[si]), k, sub, time_limit_s(sub, cap_s), gt))
    return episodes


def episode_spec(ep: SubstitutionEpisode, planner: str, planner_split: str, **kw) -> EpisodeSpec:
    """The lockstep full-stack episode of one substitution (no scenario: empty world + replay)."""
    return EpisodeSpec(
        scenario="",
        planner=planner,
        planner_split=planner_split,
        mode="lockstep",
        time_limit_s=ep.time_limit_s,
        seed=ep.index,
        dataset=str(Path(ep.file).resolve()),
        start_sim_last=True,  # sim time 0 = the person's start, with the planner and the goal ready
        **kw,
    ).substituting(ep.sub)

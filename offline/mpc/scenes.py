"""Replay of recorded ETH/UCY pedestrians as a crowd at any time (for the LIP evaluation).

Parsing is ``crowd_data.eth_ucy.read_trajectory_file``; this module only turns
the rows into per-pedestrian tracks and answers "where is everyone at t",
the way the simulator's crowd state would (position linearly interpolated
between the 0.4 s annotations, velocity of the segment being walked).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from crowd_data.eth_ucy import split_files
from crowd_data.substitution import STEP_S, Track, read_tracks

__all__ = ["STEP_S", "Scene", "Track", "load_test_scenes"]


class Scene:
    """All tracks of one recording; crowd queries are vectorised over pedestrians."""

    def __init__(self, name: str, tracks: list[Track]) -> None:
        self.name = name
        self.tracks = tracks
        self.ids = np.array([t.ped_id for t in tracks])
        t0 = min(float(t.t_s[0]) for t in tracks)
        t1 = max(float(t.t_s[-1]) for t in tracks)
        self.t0_s = t0
        n_steps = int(round((t1 - t0) / STEP_S)) + 1
        # dense [ped, step] grid, NaN where not annotated
        self.grid = np.full((len(tracks), n_steps, 2), np.nan)
        for i, tr in enumerate(tracks):
            k = np.rint((tr.t_s - t0) / STEP_S).astype(int)
            self.grid[i, k] = tr.xy_m

    @classmethod
    def from_file(cls, path: str | Path) -> Scene:
        return cls(Path(path).stem, read_tracks(path))

    def index_of(self, ped_id: int) -> int:
        return int(np.flatnonzero(self.ids == ped_id)[0])

    def crowd_at(self, t_s: float, exclude: int | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(ids, positions, velocities) of pedestrians present at ``t_s``, minus track index ``exclude``.

        Present = annotated at the step starting at or before t and at the next
        one (or exactly at its last annotation).
        """
        u = (t_s - self.t0_s) / STEP_S
        k = int(np.floor(u + 1e-9))
        n_steps = self.grid.shape[1]
        if k < 0 or k >= n_steps:
            return np.zeros(0, dtype=int), np.zeros((0, 2)), np.zeros((0, 2))
        frac = max(0.0, u - k)
        a = self.grid[:, k]
        b = self.grid[:, k + 1] if k + 1 < n_steps else np.full_like(a, np.nan)
        prev = self.grid[:, k - 1] if k >= 1 else np.full_like(a, np.nan)
        has_a, has_b = ~np.isnan(a[:, 0]), ~np.isnan(b[:, 0])
        here = has_a & (has_b | (frac < 1e-9))
        if exclude is not None:
            here[exclude] = False
        vel = np.where(has_b[:, None], b - a, np.where(np.isnan(prev), 0.0, a - prev)) / STEP_S
        pos = np.where(has_b[:, None], a + frac * (b - a), a)
        return self.ids[here], pos[here], vel[here]

    def history(self, idx: int, t_s: float, steps: int) -> np.ndarray:
        """Last ``steps`` annotated positions (0.4 s apart, ending at or before t) of pedestrian ``idx``."""
        k = int(np.floor((t_s - self.t0_s) / STEP_S + 1e-9))
        lo = max(0, k - steps + 1)
        h = self.grid[idx, lo : k + 1]
        h = h[~np.isnan(h[:, 0])]
        if len(h) == 0:
            return h
        if len(h) < steps:  # pad the start with the first seen position (as crowd_data.eth_ucy does)
            h = np.vstack([np.repeat(h[:1], steps - len(h), axis=0), h])
        return h


def load_test_scenes(data_root: str | Path, split: str) -> list[Scene]:
    """The held-out test recordings of one leave-one-out split."""
    return [Scene.from_file(f) for f in split_files(data_root, split, "test")]

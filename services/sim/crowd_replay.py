"""ETH/UCY scene replay: recorded pedestrians as kinematic obstacles.

The Social-GAN text format has one row per observation, ``frame ped x y`` (meters), with 10
frame ids = one 0.4 s sample. Positions are interpolated linearly between consecutive samples
of a pedestrian (2.5 Hz -> the crowd rate); the velocity is the segment's slope. A pedestrian is
in the scene from its first to its last sample and out of it across a missing sample (tracking
gap). Replayed pedestrians do not react to the robot: it is a recording.

``exclude_ids`` leaves pedestrians out (the one the robot replaces in an ETH/UCY substitution
episode); the time base stays the file's first frame, whoever is excluded. An id the file does
not have raises ValueError naming the file and the ids it has.

Slots are assigned once at load (greedy interval colouring by first appearance), so the MuJoCo
pool is exactly the largest number of pedestrians present at once and a slot never changes hands
while its pedestrian is in the scene.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from services.sim.crowd import Crowd

SAMPLE_PERIOD_S = 0.4
FRAME_ID_STEP = 10

try:  # the project's loader (strict format checks with file:line errors) when it is present
    from crowd_data.eth_ucy import read_trajectory_file as _shared_reader
except ImportError:  # pragma: no cover - the shared loader ships with the repository
    _shared_reader = None


def read_trajectories(path: str | Path) -> np.ndarray:
    """``[N, 4]`` float array ``frame, ped, x, y`` sorted by frame (crowd_data.eth_ucy if available)."""
    if _shared_reader is not None:
        return _shared_reader(path)
    rows = np.loadtxt(path, dtype=float, ndmin=2)
    if rows.shape[1] != 4:
        raise ValueError(f"{path}: expected 4 columns 'frame ped x y', got {rows.shape[1]}")
    return rows[np.argsort(rows[:, 0], kind="stable")]


class ReplayCrowd(Crowd):
    """Pedestrians of one recorded scene, interpolated at any sim time."""

    name = "eth_ucy_replay"

    def __init__(
        self,
        rows: np.ndarray,
        start_s: float = 0.0,
        offset_m: tuple[float, float] = (0.0, 0.0),
        radius_m: float | None = None,
        exclude_ids: tuple[int, ...] | list[int] = (),
        source: str = "dataset",
    ) -> None:
        frames = rows[:, 0]
        step_all = np.rint((frames - frames.min()) / FRAME_ID_STEP).astype(np.int64)
        num_steps = int(step_all.max()) + 2  # one NaN column past the end: no bounds checks later
        all_ids = rows[:, 1].astype(np.int64)
        keep = np.ones(len(rows), dtype=bool)
        if len(exclude_ids):
            have = np.unique(all_ids)
            missing = sorted({int(i) for i in exclude_ids} - {int(i) for i in have})
            if missing:
                raise ValueError(
                    f"crowd.dataset_exclude_ids: pedestrian id(s) {missing} not in {source} "
                    f"({len(have)} pedestrians, ids {_id_summary(have)})"
                )
            keep = ~np.isin(all_ids, np.asarray(list(exclude_ids), dtype=np.int64))
        step = step_all[keep]
        ped_ids, ped_idx = np.unique(all_ids[keep], return_inverse=True)
        rows = rows[keep]
        # Dense [ped, sample] grid, NaN = not observed.
        self._grid = np.full((len(ped_ids), num_steps, 2), np.nan)
        self._grid[ped_idx, step] = rows[:, 2:4] + np.asarray(offset_m, dtype=float)
        present = ~np.isnan(self._grid[:, :, 0])
        first = np.argmax(present, axis=1)
        last = present.shape[1] - 1 - np.argmax(present[:, ::-1], axis=1)
        slot_of_ped = _assign_slots(first, last)
        super().__init__(int(slot_of_ped.max()) + 1 if len(slot_of_ped) else 0)
        if radius_m is not None:
            self.radius[:] = radius_m
        self.ped_ids = ped_ids.astype(np.uint32)
        self.excluded_ids = tuple(sorted({int(i) for i in exclude_ids}))
        self.slot_of_ped = slot_of_ped
        self.start_s = start_s
        self.num_samples = num_steps - 1
        # For each sample index, the pedestrians whose track spans it (no per-update search).
        self._candidates = [np.flatnonzero((first <= k) & (last >= k)) for k in range(num_steps)]
        self.reset()

    @classmethod
    def from_file(
        cls,
        path: str | Path,
        start_s: float = 0.0,
        offset_m: tuple[float, float] = (0.0, 0.0),
        exclude_ids: tuple[int, ...] | list[int] = (),
    ) -> ReplayCrowd:
        return cls(
            read_trajectories(path), start_s=start_s, offset_m=offset_m, exclude_ids=exclude_ids, source=str(path)
        )

    @property
    def duration_s(self) -> float:
        return (self.num_samples - 1) * SAMPLE_PERIOD_S - self.start_s

    def reset(self) -> None:
        self.step(0.0, np.zeros(2), np.zeros(2))

    def step(self, t_s: float, robot_xy: np.ndarray, robot_vxy: np.ndarray) -> None:
        self.active[:] = False
        u = (t_s + self.start_s) / SAMPLE_PERIOD_S
        k = int(np.floor(u + 1e-9))  # 1e-9: a sample instant must not fall into the previous segment
        if k < 0 or k >= self.num_samples:
            return
        alpha = max(u - k, 0.0)
        cand = self._candidates[k]
        p0 = self._grid[cand, k]
        p1 = self._grid[cand, k + 1]
        has0 = ~np.isnan(p0[:, 0])
        has1 = ~np.isnan(p1[:, 0])
        # Between samples both ends must exist; exactly on a sample (alpha 0) the sample suffices.
        ok = has0 & (has1 | (alpha < 1e-9))
        seg = np.where(has1[:, None], p1 - p0, 0.0)
        if not has1.all():
            # On a pedestrian's last sample: keep the velocity of the segment that led there.
            prev = self._grid[cand, k - 1] if k > 0 else p0
            back = np.where(np.isnan(prev), 0.0, p0 - prev)
            seg = np.where(has1[:, None], seg, back)
        slots = self.slot_of_ped[cand[ok]]
        self.active[slots] = True
        self.ids[slots] = self.ped_ids[cand[ok]]
        self.pos[slots] = p0[ok] + alpha * seg[ok]
        self.vel[slots] = seg[ok] / SAMPLE_PERIOD_S


def _id_summary(ids: np.ndarray, limit: int = 12) -> str:
    ids = [int(i) for i in ids]
    return ", ".join(map(str, ids)) if len(ids) <= limit else f"{ids[0]}..{ids[-1]}"


def _assign_slots(first: np.ndarray, last: np.ndarray) -> np.ndarray:
    """Greedy interval colouring: each pedestrian gets the lowest slot free at its first sample."""
    slot = np.zeros(len(first), dtype=np.int64)
    busy_until: list[int] = []  # per slot: last sample of its current pedestrian
    for p in np.argsort(first, kind="stable"):
        for s, until in enumerate(busy_until):
            if until < first[p]:
                busy_until[s] = int(last[p])
                slot[p] = s
                break
        else:
            slot[p] = len(busy_until)
            busy_until.append(int(last[p]))
    return slot

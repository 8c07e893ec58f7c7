"""ETH/UCY trajectories (Social-GAN text format) -> ego-centric planner samples.

Protocol (docs/PLANNER.md "Data", paper Sec. II-B):

* one row per observation, ``frame ped x y`` in meters, 10 frame ids = 0.4 s;
* a window is 8 observed + 8 future steps; every pedestrian fully observed in
  the window is an ego sample in turn;
* neighbours are the other pedestrians present at the ego's current step
  (last observed) within 4 m of the ego; their 8-step past is given even when
  they were seen for fewer steps (missing leading steps repeat the first seen
  position, which is what a robot's tracker would also have to do);
* everything is relative to the ego's current position;
* the goal is the ego's final destination (last position of its whole track),
  not the window's endpoint.

Parsing and windowing are numpy only; each file's samples are cached as an
``.npz`` keyed by the file's SHA-256 and the windowing parameters, so the
second load of a split is a few milliseconds and never goes stale.
"""

from __future__ import annotations

import dataclasses
import hashlib
import math
import os
from collections.abc import Sequence
from pathlib import Path

import numpy as np

OBS_LEN = 8
PRED_LEN = 8
FRAME_ID_STEP = 10  # 10 frame ids = one 0.4 s step in this format
NEIGHBOUR_RADIUS_M = 4.0
SPLITS = ("eth", "hotel", "univ", "zara1", "zara2")
PARTS = ("train", "val", "test")
# Bump when the sample layout or semantics change: invalidates every cache.
LOADER_VERSION = 2


class DatasetFormatError(ValueError):
    """A trajectory file does not match the Social-GAN text format."""


def default_cache_dir() -> Path:
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "digit_social_nav" / "eth_ucy"


# --------------------------------------------------------------------------- parsing


def read_trajectory_file(path: str | Path) -> np.ndarray:
    """Parse one file into an ``[N, 4]`` float64 array ``frame, ped, x, y``.

    Raises :class:`DatasetFormatError` naming ``file:line`` and what was
    expected for: a wrong column count, a non-numeric or non-finite value,
    a non-integral frame/ped id, a frame id off the 10-id grid, rows not
    sorted by frame, or a (frame, ped) pair seen twice.
    """
    path = Path(path)
    rows: list[tuple[float, float, float, float]] = []
    seen: set[tuple[int, int]] = set()
    last_frame = -math.inf
    with path.open("r", encoding="utf-8") as fh:
        for lineno, line in enumerate(fh, start=1):
            text = line.strip()
            if not text:
                continue
            parts = text.split()
            where = f"{path}:{lineno}"
            if len(parts) != 4:
                raise DatasetFormatError(
                    f"{where}: expected 4 whitespace-separated columns 'frame ped x y', got {len(parts)}: {text!r}"
                )
            try:
                frame, ped, x, y = (float(p) for p in parts)
            except ValueError:
                raise DatasetFormatError(f"{where}: expected 4 numbers 'frame ped x y', got {text!r}") from None
            if not all(math.isfinite(v) for v in (frame, ped, x, y)):
                raise DatasetFormatError(f"{where}: expected finite values, got {text!r}")
            if frame != int(frame) or ped != int(ped):
                raise DatasetFormatError(f"{where}: expected whole-number frame and ped ids, got {text!r}")
            if int(frame) % FRAME_ID_STEP:
                raise DatasetFormatError(
                    f"{where}: expected a frame id that is a multiple of {FRAME_ID_STEP}, got {int(frame)}"
                )
            if frame < last_frame:
                raise DatasetFormatError(
                    f"{where}: expected rows sorted by frame, got frame {int(frame)} after {int(last_frame)}"
                )
            key = (int(frame), int(ped))
            if key in seen:
                raise DatasetFormatError(f"{where}: expected one row per (frame, ped), got ({key[0]}, {key[1]}) again")
            seen.add(key)
            last_frame = frame
            rows.append((frame, ped, x, y))
    if not rows:
        raise DatasetFormatError(f"{path}:1: expected at least one 'frame ped x y' row, got an empty file")
    return np.asarray(rows, dtype=np.float64)


# --------------------------------------------------------------------------- samples


@dataclasses.dataclass(frozen=True)
class EgoSamples:
    """Ego-centric windows, neighbours stored ragged (CSR) to allow any count.

    All positions are float32 meters relative to the ego's current position
    (the last observed step, index ``OBS_LEN - 1`` of ``ego_past``, which is
    therefore always (0, 0)).
    """

    ego_past: np.ndarray  # [N, OBS_LEN, 2]
    future: np.ndarray  # [N, PRED_LEN, 2]
    goal: np.ndarray  # [N, 2] final destination of the ego's track
    neigh_past: np.ndarray  # [M, OBS_LEN, 2] every sample's neighbours, concatenated
    neigh_offsets: np.ndarray  # [N + 1] int64: sample i owns neigh_past[off[i]:off[i+1]]
    frame: np.ndarray  # [N] int64 frame id of the current step
    ped: np.ndarray  # [N] int64 ego pedestrian id
    window_peds: np.ndarray  # [N] int32 pedestrians fully observed in the window (Social-GAN's >= 2 rule)
    file_index: np.ndarray  # [N] int16 index into ``files``
    files: tuple[str, ...]

    def __len__(self) -> int:
        return int(self.ego_past.shape[0])

    @property
    def num_neighbours(self) -> np.ndarray:
        return np.diff(self.neigh_offsets)

    def neighbours(self, i: int) -> np.ndarray:
        """``[n_i, OBS_LEN, 2]`` neighbour histories of sample ``i``."""
        return self.neigh_past[self.neigh_offsets[i] : self.neigh_offsets[i + 1]]

    def select(self, index: np.ndarray) -> EgoSamples:
        """Samples ``index`` (bool mask or integer indices), neighbours re-packed."""
        index = np.asarray(index)
        if index.dtype == bool:
            index = np.flatnonzero(index)
        counts = self.num_neighbours[index]
        gather = _ragged_gather_index(self.neigh_offsets[index], counts)
        offsets = np.zeros(len(index) + 1, dtype=np.int64)
        np.cumsum(counts, out=offsets[1:])
        return EgoSamples(
            ego_past=self.ego_past[index],
            future=self.future[index],
            goal=self.goal[index],
            neigh_past=self.neigh_past[gather],
            neigh_offsets=offsets,
            frame=self.frame[index],
            ped=self.ped[index],
            window_peds=self.window_peds[index],
            file_index=self.file_index[index],
            files=self.files,
        )

    def padded_batch(self, index: np.ndarray, max_neighbours: int | None = None) -> dict[str, np.ndarray]:
        """Dense batch: neighbours zero-padded to the batch's largest count.

        Returns ``ego_past [B,8,2]``, ``future [B,8,2]``, ``goal [B,2]``,
        ``neigh_past [B,Nmax,8,2]`` and ``neigh_mask [B,Nmax]`` (1 = real).
        ``max_neighbours`` keeps the nearest ones (by current distance).
        """
        index = np.asarray(index, dtype=np.int64)
        counts = self.num_neighbours[index]
        starts = self.neigh_offsets[index]
        if max_neighbours is not None and counts.size and counts.max() > max_neighbours:
            # Neighbours are stored nearest-first (see _file_samples), so truncation keeps the nearest.
            counts = np.minimum(counts, max_neighbours)
        nmax = int(counts.max()) if counts.size else 0
        slot = np.arange(nmax)[None, :]
        mask = slot < counts[:, None]
        gather = np.where(mask, starts[:, None] + slot, 0)
        neigh = self.neigh_past[gather] if self.neigh_past.shape[0] else np.zeros((len(index), nmax, OBS_LEN, 2))
        neigh = np.where(mask[:, :, None, None], neigh, 0.0).astype(np.float32)
        return {
            "ego_past": self.ego_past[index],
            "future": self.future[index],
            "goal": self.goal[index],
            "neigh_past": neigh,
            "neigh_mask": mask.astype(np.float32),
        }


def _ragged_gather_index(starts: np.ndarray, counts: np.ndarray) -> np.ndarray:
    total = int(counts.sum())
    if total == 0:
        return np.zeros(0, dtype=np.int64)
    seg_start = np.repeat(np.cumsum(counts) - counts, counts)
    return np.repeat(starts, counts) + (np.arange(total) - seg_start)


def _file_samples(rows: np.ndarray, obs_len: int, pred_len: int, radius_m: float) -> dict[str, np.ndarray]:
    """Window one parsed file. Pure numpy; see the module docstring for the protocol."""
    frames_idx = (rows[:, 0] // FRAME_ID_STEP).astype(np.int64)
    f0 = int(frames_idx.min())
    num_frames = int(frames_idx.max()) - f0 + 1
    ped_ids, ped_idx = np.unique(rows[:, 1].astype(np.int64), return_inverse=True)
    # Dense [ped, frame] grid, NaN = not annotated; obs_len leading NaN columns let
    # neighbour histories reach before the first frame without bounds checks.
    pad = obs_len
    grid = np.full((len(ped_ids), num_frames + pad, 2), np.nan, dtype=np.float64)
    grid[ped_idx, frames_idx - f0 + pad] = rows[:, 2:4]
    present = ~np.isnan(grid[:, :, 0])

    # Final destination = last annotated position of each pedestrian's track.
    last_col = present.shape[1] - 1 - np.argmax(present[:, ::-1], axis=1)
    destination = grid[np.arange(len(ped_ids)), last_col]

    win = obs_len + pred_len
    csum = np.concatenate([np.zeros((len(ped_ids), 1), dtype=np.int64), np.cumsum(present, axis=1)], axis=1)
    # full[p, t] == ped p observed at every column t .. t+win-1
    full = (csum[:, win:] - csum[:, :-win]) == win
    window_peds_by_start = full.sum(axis=0)

    out: dict[str, list[np.ndarray]] = {k: [] for k in ("ego_past", "future", "goal", "frame", "ped", "window_peds")}
    neigh_list: list[np.ndarray] = []
    counts: list[int] = []
    starts_with_egos = np.flatnonzero(full.any(axis=0))
    for t in starts_with_egos:
        cur = t + obs_len - 1
        egos = np.flatnonzero(full[:, t])
        here = np.flatnonzero(present[:, cur])
        here_pos = grid[here, cur]
        hist = grid[here, cur - obs_len + 1 : cur + 1].copy()  # [n_here, obs_len, 2]
        # Fill steps before a neighbour was first seen (or a tracking gap) with the next seen position.
        for k in range(obs_len - 2, -1, -1):
            missing = np.isnan(hist[:, k, 0])
            hist[missing, k] = hist[missing, k + 1]
        for e in egos:
            origin = grid[e, cur]
            d = np.linalg.norm(here_pos - origin, axis=1)
            sel = (here != e) & (d <= radius_m)
            order = np.flatnonzero(sel)
            order = order[np.argsort(d[order], kind="stable")]  # nearest first: truncation keeps the nearest
            out["ego_past"].append(grid[e, t : t + obs_len] - origin)
            out["future"].append(grid[e, t + obs_len : t + win] - origin)
            out["goal"].append(destination[e] - origin)
            out["frame"].append(np.int64((cur - pad + f0) * FRAME_ID_STEP))
            out["ped"].append(ped_ids[e])
            out["window_peds"].append(window_peds_by_start[t])
            neigh_list.append(hist[order] - origin)
            counts.append(len(order))
    n = len(counts)
    offsets = np.zeros(n + 1, dtype=np.int64)
    np.cumsum(np.asarray(counts, dtype=np.int64), out=offsets[1:])
    return {
        "ego_past": np.asarray(out["ego_past"], dtype=np.float32).reshape(n, obs_len, 2),
        "future": np.asarray(out["future"], dtype=np.float32).reshape(n, pred_len, 2),
        "goal": np.asarray(out["goal"], dtype=np.float32).reshape(n, 2),
        "neigh_past": (
            np.concatenate(neigh_list).astype(np.float32) if offsets[-1] else np.zeros((0, obs_len, 2), np.float32)
        ),
        "neigh_offsets": offsets,
        "frame": np.asarray(out["frame"], dtype=np.int64),
        "ped": np.asarray(out["ped"], dtype=np.int64),
        "window_peds": np.asarray(out["window_peds"], dtype=np.int32),
    }


_ARRAY_KEYS = ("ego_past", "future", "goal", "neigh_past", "neigh_offsets", "frame", "ped", "window_peds")


def load_file(
    path: str | Path,
    cache_dir: str | Path | None = None,
    obs_len: int = OBS_LEN,
    pred_len: int = PRED_LEN,
    radius_m: float = NEIGHBOUR_RADIUS_M,
    use_cache: bool = True,
) -> EgoSamples:
    """Samples of one file, read from / written to the ``.npz`` cache."""
    path = Path(path)
    data = path.read_bytes()
    key = hashlib.sha256(data).hexdigest()[:20]
    tag = f"v{LOADER_VERSION}-o{obs_len}-p{pred_len}-r{radius_m:g}"
    cache_path = Path(cache_dir or default_cache_dir()) / f"{path.stem}-{key}-{tag}.npz"
    arrays: dict[str, np.ndarray] | None = None
    if use_cache and cache_path.exists():
        try:
            with np.load(cache_path, allow_pickle=False) as npz:
                arrays = {k: npz[k] for k in _ARRAY_KEYS}
        except (OSError, KeyError, ValueError):
            arrays = None  # corrupt or old cache: rebuild
    if arrays is None:
        arrays = _file_samples(read_trajectory_file(path), obs_len, pred_len, radius_m)
        if use_cache:
            cache_path.parent.mkdir(parents=True, exist_ok=True)
            tmp = cache_path.with_suffix(f".tmp{os.getpid()}.npz")
            np.savez(tmp, **arrays)
            os.replace(tmp, cache_path)
    n = arrays["ego_past"].shape[0]
    return EgoSamples(file_index=np.zeros(n, dtype=np.int16), files=(str(path),), **arrays)


def concat(parts: Sequence[EgoSamples]) -> EgoSamples:
    """Concatenate sample sets (file indices re-based onto the joined file list)."""
    if not parts:
        raise ValueError("concat needs at least one EgoSamples")
    files: list[str] = []
    file_index = []
    offsets = [np.zeros(1, dtype=np.int64)]
    base = 0
    for p in parts:
        file_index.append(p.file_index.astype(np.int16) + len(files))
        files.extend(p.files)
        offsets.append(p.neigh_offsets[1:] + base)
        base += int(p.neigh_offsets[-1])
    return EgoSamples(
        ego_past=np.concatenate([p.ego_past for p in parts]),
        future=np.concatenate([p.future for p in parts]),
        goal=np.concatenate([p.goal for p in parts]),
        neigh_past=np.concatenate([p.neigh_past for p in parts]),
        neigh_offsets=np.concatenate(offsets),
        frame=np.concatenate([p.frame for p in parts]),
        ped=np.concatenate([p.ped for p in parts]),
        window_peds=np.concatenate([p.window_peds for p in parts]),
        file_index=np.concatenate(file_index),
        files=tuple(files),
    )


def split_files(root: str | Path, split: str, part: str) -> list[Path]:
    """The ``*.txt`` files of ``root/split/part`` (sorted, so loading is deterministic)."""
    if split not in SPLITS:
        raise ValueError(f"unknown split {split!r}, expected one of {', '.join(SPLITS)}")
    if part not in PARTS:
        raise ValueError(f"unknown part {part!r}, expected one of {', '.join(PARTS)}")
    folder = Path(root) / split / part
    files = sorted(folder.glob("*.txt"))
    if not files:
        raise FileNotFoundError(f"{folder}: no *.txt trajectory files")
    return files


def load_split(
    root: str | Path,
    split: str,
    part: str,
    cache_dir: str | Path | None = None,
    min_window_peds: int = 1,
    use_cache: bool = True,
) -> EgoSamples:
    """All samples of one part of a leave-one-out split.

    ``min_window_peds=2`` reproduces Social-GAN's ``num_peds > 1`` window rule;
    the default 1 keeps every fully observed pedestrian (Trajectron++-style).
    Train/val/test come from separate folders, so no test frame can leak.
    """
    samples = concat([load_file(f, cache_dir=cache_dir, use_cache=use_cache) for f in split_files(root, split, part)])
    if min_window_peds > 1:
        samples = samples.select(samples.window_peds >= min_window_peds)
    return samples

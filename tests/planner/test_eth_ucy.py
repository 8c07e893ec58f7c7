"""Loader on generated files with known answers."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from crowd_data.eth_ucy import DatasetFormatError, load_file, load_split, read_trajectory_file


def write_rows(path: Path, rows: list[tuple[float, float, float, float]]) -> Path:
    rows = sorted(rows, key=lambda r: (r[0], r[1]))
    path.write_text("".join(f"{f:.1f}\t{p:.1f}\t{x:.6f}\t{y:.6f}\n" for f, p, x, y in rows))
    return path


def scene(tmp_path: Path) -> Path:
    """ped 1: 20 steps along +x at 0.4 m/step from (0,0), frames 0..190.
    ped 2: 16 steps, 1 m above ped 1, frames 0..150 (one full window with ped 1).
    ped 3: only seen at frames 40..70 (4 steps), 3 m from ped 1 at frame 70: a partial neighbour.
    ped 4: far away (10 m), frames 0..150.
    """
    rows = []
    for k in range(20):
        rows.append((10 * k, 1, 0.4 * k, 0.0))
    for k in range(16):
        rows.append((10 * k, 2, 0.4 * k, 1.0))
        rows.append((10 * k, 4, 0.4 * k, 10.0))
    for k in range(4, 8):
        rows.append((10 * k, 3, 0.4 * 7 + 3.0, 0.1 * k))
    return write_rows(tmp_path / "scene.txt", rows)


def test_windows_neighbours_and_goal(tmp_path: Path) -> None:
    s = load_file(scene(tmp_path), cache_dir=tmp_path / "cache")
    # ped 1 has 20 - 16 + 1 = 5 windows; peds 2 and 4 one each; ped 3 none.
    assert len(s) == 7
    assert sorted(s.ped.tolist()) == [1, 1, 1, 1, 1, 2, 4]
    first = np.flatnonzero((s.ped == 1) & (s.frame == 70))[0]
    np.testing.assert_allclose(s.ego_past[first, -1], [0, 0], atol=1e-6)
    np.testing.assert_allclose(s.ego_past[first, 0], [-0.4 * 7, 0], atol=1e-5)
    np.testing.assert_allclose(s.future[first, -1], [0.4 * 8, 0], atol=1e-5)
    # goal = last position of the whole track (frame 190, x = 7.6), not the window end
    np.testing.assert_allclose(s.goal[first], [0.4 * 19 - 0.4 * 7, 0], atol=1e-5)
    nb = s.neighbours(first)
    assert nb.shape == (2, 8, 2)  # ped 2 (1 m) then ped 3 (3 m); ped 4 (10 m) is out of range
    np.testing.assert_allclose(nb[0, -1], [0, 1], atol=1e-6)
    np.testing.assert_allclose(nb[1, -1], [3.0, 0.7], atol=1e-5)
    # ped 3 was first seen at frame 40 (history index 4): earlier steps repeat that position
    np.testing.assert_allclose(nb[1, :5], np.repeat(nb[1, 4:5], 5, axis=0), atol=1e-6)
    assert s.window_peds[first] == 3  # peds 1, 2, 4 fully observed in frames 0..150
    later = np.flatnonzero((s.ped == 1) & (s.frame == 80))[0]
    assert s.window_peds[later] == 1 and s.num_neighbours[later] == 1  # ped 3 left; ped 2 still within 4 m
    far = np.flatnonzero(s.ped == 4)[0]
    assert s.num_neighbours[far] == 0 and s.neighbours(far).shape == (0, 8, 2)  # nobody within 4 m


def test_padded_batch_masks_and_cache(tmp_path: Path) -> None:
    path = scene(tmp_path)
    s = load_file(path, cache_dir=tmp_path / "cache")
    assert len(list((tmp_path / "cache").glob("*.npz"))) == 1
    again = load_file(path, cache_dir=tmp_path / "cache")  # from the cache
    np.testing.assert_array_equal(s.neigh_past, again.neigh_past)
    b = s.padded_batch(np.arange(len(s)))
    assert b["neigh_past"].shape == (len(s), 2, 8, 2)
    np.testing.assert_array_equal(b["neigh_mask"].sum(1), s.num_neighbours)
    assert np.all(b["neigh_past"][b["neigh_mask"] == 0] == 0)
    sub = s.select(s.ped == 1)
    assert len(sub) == 5 and sub.neigh_offsets[-1] == s.num_neighbours[s.ped == 1].sum()


def test_split_layout_and_min_peds(tmp_path: Path) -> None:
    for part in ("train", "val", "test"):
        (tmp_path / "zara1" / part).mkdir(parents=True)
        write_rows(tmp_path / "zara1" / part / "a.txt", [(10 * k, 1, 0.1 * k, 0) for k in range(16)])
    scene(tmp_path / "zara1" / "test")
    s = load_split(tmp_path, "zara1", "test", cache_dir=tmp_path / "c")
    assert len(s) == 8 and len(s.files) == 2
    assert len(load_split(tmp_path, "zara1", "test", cache_dir=tmp_path / "c", min_window_peds=2)) == 3


@pytest.mark.parametrize(
    ("text", "lineno", "expect"),
    [
        ("0\t1\t0.0\t0.0\n10\t1\t0.1\n", 2, "expected 4"),
        ("0\t1\t0.0\t0.0\n10\t1\tabc\t0.0\n", 2, "expected 4 numbers"),
        ("0\t1\tnan\t0.0\n", 1, "finite"),
        ("5\t1\t0.0\t0.0\n", 1, "multiple of 10"),
        ("20\t1\t0.0\t0.0\n10\t1\t0.0\t0.0\n", 2, "sorted by frame"),
        ("0\t1\t0.0\t0.0\n0\t1\t0.5\t0.0\n", 2, "one row per"),
        ("0\t1.5\t0.0\t0.0\n", 1, "whole-number"),
    ],
)
def test_malformed_files_name_file_and_line(tmp_path: Path, text: str, lineno: int, expect: str) -> None:
    p = tmp_path / "bad.txt"
    p.write_text(text)
    with pytest.raises(DatasetFormatError) as err:
        read_trajectory_file(p)
    assert f"{p}:{lineno}:" in str(err.value) and expect in str(err.value)

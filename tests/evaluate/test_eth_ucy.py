"""ETH/UCY substitution episodes of the full-body evaluation, on a synthetic dataset (no shared data)."""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path

import numpy as np
import pytest

from services.sim.config import SimConfig
from services.sim.core import SimCore
from shared.config import from_dict
from shared.service import overrides_from
from tools.demo.episode import EpisodeSpec, build_launch
from tools.evaluate import __main__ as evaluate
from tools.evaluate.eth_ucy import dataset_scenes, episode_spec, substitution_episodes, time_limit_s
from tools.evaluate.report import closest_pair, eth_ucy_report, rescore

WALKER = 7  # the only eligible person: 20 annotations, 0.5 m per step along +x then +y


def walker_xy(k: int) -> tuple[float, float]:
    return (1.0 + 0.5 * k, 2.0) if k < 14 else (1.0 + 0.5 * 13, 2.0 + 0.5 * (k - 13))


def write_root(root: Path) -> Path:
    """``root/eth/test/synthetic.txt``: a bystander from frame 50, the walker from frame 100, a stander."""
    rows = []
    for frame in range(50, 400, 10):
        k = (frame - 100) // 10
        if frame <= 300:
            rows.append((frame, 3, 8.0 - 0.01 * (frame - 50), 4.0))  # walks -x slowly: 1.8 m, not eligible
        if 0 <= k < 20:
            rows.append((frame, WALKER, *walker_xy(k)))
        if 150 <= frame <= 250:
            rows.append((frame, 9, 3.0, -1.0))  # stands: not eligible (no travel), but replayed
    path = root / "eth" / "test" / "synthetic.txt"
    path.parent.mkdir(parents=True)
    path.write_text("".join(f"{f:.1f}\t{p:.1f}\t{x:.4f}\t{y:.4f}\n" for f, p, x, y in rows))
    return path


def sim_from_launch(spec) -> SimCore:
    """The SimCore the episode's launch would start (its --set arguments, on the shipped config)."""
    launch = build_launch(spec, 7447, Path("/tmp/unused"), spec.robot().goal_m, 0.3)
    args = next(s.args for s in launch.service if s.name == "sim")
    sets = [args[i + 1] for i, a in enumerate(args) if a == "--set"]
    table = overrides_from(sets)
    return SimCore(from_dict(table, SimConfig, "launch"))


def test_episode_comes_from_the_persons_track_and_removes_them(tmp_path: Path) -> None:
    path = write_root(tmp_path)
    (ep,) = substitution_episodes(tmp_path, 5, ["eth"])
    sub = ep.sub
    assert ep.split == "eth" and ep.file == str(path) and sub.ped_id == WALKER
    assert sub.start_xy == walker_xy(7) and sub.goal_xy == walker_xy(19)  # 8th annotation -> last one
    assert math.isclose(sub.start_yaw_rad, 0.0, abs_tol=1e-12)  # walking +x at the start
    assert math.isclose(sub.replay_start_s, (170 - 50) / 10 * 0.4)  # from the file's first frame (the bystander)
    assert math.isclose(sub.gt_duration_s, 12 * 0.4) and math.isclose(sub.gt_length_m, 6.0)
    assert ep.time_limit_s == time_limit_s(sub) == min(60.0, max(2 * 4.8, 6.0 / 0.4) + 5.0)
    assert ep.gt_path[0] == walker_xy(7) and ep.gt_path[-1] == walker_xy(19)
    spec = episode_spec(ep, "stl", "eth")
    assert spec.dataset_exclude_ids == (WALKER,) and spec.time_limit_s == ep.time_limit_s
    assert spec.robot().start_m == sub.start_xy and spec.robot().goal_m == sub.goal_xy

    names = [s.name for s in build_launch(spec, 7447, Path("/tmp/unused"), sub.goal_xy, 0.3).service]
    assert names[-2:] == ["sim", "wbc"]  # sim time 0 (= the person's start) finds planner and goal ready
    default = [
        s.name
        for s in build_launch(dataclasses.replace(spec, start_sim_last=False), 7447, Path("/x"), (0, 0), 0.3).service
    ]
    assert default.index("sim") < default.index("planner")

    core = sim_from_launch(spec)
    np.testing.assert_allclose(core.data.qpos[0:2], walker_xy(7))
    assert tuple(core.goal) == walker_xy(19) and core.goal_enabled
    assert WALKER not in core.crowd.ped_ids.tolist()
    c = core.crowd
    here = {int(c.ids[s]): c.pos[s].copy() for s in np.flatnonzero(c.active)}
    assert set(here) == {3, 9}  # everyone else present at the walker's start (frame 170), as recorded
    np.testing.assert_allclose(here[3], (8.0 - 0.01 * 120, 4.0), atol=1e-9)
    np.testing.assert_allclose(here[9], (3.0, -1.0), atol=1e-9)


def test_bad_dataset_arguments_are_clear_errors(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = write_root(tmp_path)
    with pytest.raises(ValueError, match="unknown split"):
        dataset_scenes(tmp_path, ["nope"])
    with pytest.raises(FileNotFoundError, match="no \\*.txt"):
        dataset_scenes(tmp_path, ["hotel"])
    with pytest.raises(ValueError, match="--splits needs the ETH/UCY root"):
        dataset_scenes(path, ["eth"])
    assert dataset_scenes(path) == [("synthetic", [path])]
    assert evaluate.main(["--dataset", str(tmp_path / "missing"), "--out", str(tmp_path / "o")]) == 2
    assert "no such file or folder" in capsys.readouterr().err
    assert evaluate.main(["--dataset", str(tmp_path), "--splits", "zara9", "--out", str(tmp_path / "o")]) == 2
    assert "unknown split" in capsys.readouterr().err
    # an id the recording does not have: the sim refuses it, naming the id
    (ep,) = substitution_episodes(path, 1)
    spec = episode_spec(ep, "stl", "zara1")
    with pytest.raises(ValueError, match=r"\[42\] not in .*synthetic.txt"):
        sim_from_launch(dataclasses.replace(spec, dataset_exclude_ids=(42,)))


def test_report_tables_and_the_plotted_pair() -> None:
    def row(planner, split, seed, ok, dmin):
        return {
            "planner": planner,
            "scenario": split,
            "seed": seed,
            "scene": "s",
            "ped_id": 10 + seed,
            "success": ok,
            "goal_reached": ok,
            "collisions": 0 if ok else 1,
            "falls": 0,
            "time_to_goal_s": 9.0 if ok else None,
            "gt_duration_s": 5.0,
            "time_limit_s": 20.0,
            "min_distance_m": dmin,
            "log_dir": "x",
        }

    rows = [row("stl", "eth", 0, True, 0.9), row("nostl", "eth", 0, True, 1.2)]
    rows += [row("stl", "eth", 1, False, 0.4), row("nostl", "eth", 1, True, 0.5)]
    rows += [row("stl", "hotel", 0, True, 2.0)]  # no nostl row: not a pair
    text = eth_ucy_report(rows)
    assert "| stl | **ALL** | 3 | 66.7 [" in text and "| nostl | eth | 2 | 100.0 [100.0, 100.0] (>= 0.0) |" in text
    episode_rows = [ln for ln in text.splitlines() if ln.startswith("| eth |") or ln.startswith("| hotel |")]
    assert len(episode_rows) == 5
    by_key: dict = {}
    for r in rows:
        by_key.setdefault((r["scenario"], r["seed"]), {})[r["planner"]] = r
    assert closest_pair(by_key) == ("eth", 0)  # both planners succeeded there


def test_contacts_in_the_report_say_who_closed_the_gap(tmp_path: Path) -> None:
    t = np.arange(0.0, 5.0, 0.1)
    robot = np.column_stack([t, 0.1 * t, np.zeros_like(t)])  # creeping +x at 0.1 m/s
    ped = np.column_stack([np.full_like(t, 5), t, 4.0 - 1.0 * t, np.zeros_like(t)])  # walks into it at 1 m/s
    (tmp_path / "ep").mkdir()
    np.savez(tmp_path / "ep" / "trace.npz", robot=robot, people=ped, step_cmds=np.zeros((0, 3)))
    row = {"planner": "stl", "scenario": "eth", "seed": 0, "ped_id": 2, "goal_reached": True, "collisions": 1}
    (tmp_path / "results.jsonl").write_text(json.dumps(row | {"log_dir": str(tmp_path / "ep")}) + "\n")
    ((new,), _) = rescore(tmp_path)
    (c,) = new["contacts"]
    assert c["ped_id"] == 5 and 3.0 < c["t_start_s"] < 3.4 and c["cause"] == "person"
    assert c["person_share_m"] > 0.9 and c["robot_share_m"] < 0.11 and new["success_no_fault"]
    text = (tmp_path / "eth_ucy.md").read_text()  # a substitution run: its table is rewritten
    assert "1, 0 robot-caused and 1 person-caused" in text


def test_demo_replace_ped_builds_the_same_substitution(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from tools.demo.__main__ import main as demo_main
    from tools.demo.__main__ import substituted

    path = write_root(tmp_path)
    (ep,) = substitution_episodes(tmp_path, 5, ["eth"])
    spec = substituted(EpisodeSpec(scenario="head_on", mode="realtime", dataset=str(path)), WALKER)
    assert spec.dataset_exclude_ids == (WALKER,) and spec.dataset_start_s == ep.sub.replay_start_s
    assert spec.robot().start_m == ep.sub.start_xy and spec.robot().goal_m == ep.sub.goal_xy
    core = sim_from_launch(spec)
    assert WALKER not in core.crowd.ped_ids.tolist()
    np.testing.assert_allclose(core.data.qpos[0:2], walker_xy(7))
    # real time: the WBC listens before the sim's clock starts (else the robot waits in damping)
    names = [s.name for s in build_launch(spec, 7447, Path("/tmp/unused"), spec.robot().goal_m, 0.3).service]
    assert names[-2:] == ["wbc", "sim"] and names[0] == "router"
    # a person the file does not have, or no dataset: one clear line, exit code 2
    assert demo_main(["--dataset", str(path), "--replace-ped", "42", "--out", str(tmp_path / "o")]) == 2
    assert "pedestrian 42 not in" in capsys.readouterr().err
    assert demo_main(["--replace-ped", "7", "--out", str(tmp_path / "o")]) == 2
    assert "needs --dataset" in capsys.readouterr().err

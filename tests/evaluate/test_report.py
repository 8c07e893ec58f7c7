"""Aggregation of episode results into the evaluation table."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from tools.evaluate.report import aggregate, summary_table, write_tables


def row(planner, scenario, success, falls=0, collisions=0, ttg=10.0, dtheta=0.1):
    return {
        "planner": planner,
        "scenario": scenario,
        "success": success,
        "falls": falls,
        "collisions": collisions,
        "time_to_goal_s": ttg if success else None,
        "path_length_ratio": 1.1,
        "min_distance_m": 1.0,
        "time_in_personal_space_s": 0.0,
        "mean_abs_heading_change_rad": dtheta,
        "max_abs_heading_change_rad": 2 * dtheta,
        "mean_com_speed_mps": 0.5,
        "max_com_speed_mps": 0.8,
        "torque_saturation": 0.01,
    }


def test_aggregate_rates_and_means():
    rows = [row("stl", "a", True), row("stl", "a", False, falls=1), row("stl", "a", True, ttg=20.0)]
    agg = aggregate(rows)
    assert agg["episodes"] == 3
    assert math.isclose(agg["success"], 200 / 3)
    assert math.isclose(agg["falls"], 100 / 3)
    assert agg["time_to_goal_s"] == 15.0  # failed episode has no time to goal
    assert math.isclose(agg["max_abs_heading_change_rad"], math.degrees(0.2))
    assert math.isclose(agg["torque_saturation"], 1.0)


def test_table_has_a_row_per_planner_scenario_and_totals():
    rows = [row("stl", "a", True), row("nostl", "a", False, falls=1), row("stl", "b", True)]
    table = summary_table(rows)
    outcomes, motion = table.split("### Motion")
    for part in (outcomes, motion):
        lines = [ln for ln in part.splitlines() if ln.startswith("| stl") or ln.startswith("| nostl")]
        assert len(lines) == 5  # stl a, stl b, stl ALL, nostl a, nostl ALL
    nostl_all = next(ln for ln in outcomes.splitlines() if ln.startswith("| nostl | **ALL**"))
    # 0 of 1 successes: the interval is the point, so the rule-of-three bound is added
    assert "| 0.0 [0.0, 0.0] (<= 100.0) |" in nostl_all
    assert "percentile bootstrap" in table and "2000 resamples" in table


def test_cells_are_intervals_and_a_never_seen_rate_gets_the_rule_of_three() -> None:
    rows = [row("stl", "a", k % 2 == 0, ttg=10.0 + k) | {"contacts_robot_caused": 0} for k in range(10)]
    table = summary_table(rows)
    stl_all = next(ln for ln in table.split("### Motion")[0].splitlines() if ln.startswith("| stl | **ALL**"))
    cells = [c.strip() for c in stl_all.strip("|").split("|")]
    assert cells[2] == "10" and cells[3].startswith("50.0 [") and cells[3].endswith("]")
    lo, hi = (float(x) for x in cells[3][len("50.0 [") : -1].split(","))
    assert 10.0 <= lo < 50.0 < hi <= 90.0
    assert "0.0 [0.0, 0.0] (<= 30.0)" in cells[6]  # robot-caused contacts 0 of 10: 3/n
    assert cells[5] == cells[8] == "0.0 [0.0, 0.0] (<= 30.0)"  # collision, fall
    assert cells[7] == "-"  # person-caused: no row knows it
    assert cells[9].startswith("14.0 [")  # time to goal over the 5 that got there: 10, 12, ..., 18


def test_bound_arms_are_grouped_and_remark1_is_written(tmp_path: Path) -> None:
    rows = []
    for k in range(4):
        for arm, v in (("conservative", 0.6), ("relaxed", 1.1)):
            name = f"ep{k}-stl-{arm}"
            (tmp_path / name).mkdir()
            t = np.arange(0.0, 8.0, 0.4)
            cmds = np.column_stack([t, np.full_like(t, v), 0.1 * np.sin(t)])
            np.savez(tmp_path / name / "trace.npz", step_cmds=cmds, robot=np.zeros((0, 3)), people=np.zeros((0, 4)))
            r = row("stl", "a", True) | {"seed": k, "mpc_bounds": arm, "mean_cmd_velocity_mps": v}
            fault = int(arm == "relaxed" and k == 0)
            rows.append(r | {"log_dir": str(tmp_path / name), "contacts_robot_caused": fault})
    text, paths = write_tables(tmp_path, rows, dataset=False)
    assert "| planner | MPC bounds | scenario | n |" in text
    assert any(ln.startswith("| stl | relaxed | **ALL** | 4 |") for ln in text.splitlines())
    remark = (tmp_path / "remark1.md").read_text()
    assert {p.name for p in paths} == {"summary.md", "remark1.md", "remark1.png"}
    line = next(ln for ln in remark.splitlines() if ln.startswith("| stl | relaxed |"))
    assert "| 1.10 [1.10, 1.10] |" in line and "25.0 [" in line  # mean cmd v; 1 of 4 robot-caused
    assert "touchdown speed box 1.40 m/s" in remark and "touchdown speed box 0.80 m/s" in remark
    assert (tmp_path / "remark1.png").stat().st_size > 10_000


def test_a_sim_collision_the_tracks_do_not_resolve_is_reported() -> None:
    rows = [row("stl", "a", False, collisions=1) | {"contacts": [], "contacts_robot_caused": 0}]
    assert "1 episode(s) with a sim collision (1 kHz) but no contact" in summary_table(rows)
    assert "but no contact" not in summary_table([row("stl", "a", False, collisions=1)])  # not classified yet


def test_remark1_compares_arms_on_the_episodes_every_arm_ran() -> None:
    from tools.evaluate.report import paired, remark1_report

    def row(seed: int, arm: str, ok: bool) -> dict:
        return {"scenario": "zara1", "seed": seed, "ped_id": seed, "planner": "stl", "mpc_bounds": arm, "success": ok}

    rows = [row(i, "conservative", True) for i in range(4)] + [row(i, "walkable", False) for i in range(2)]
    kept, pairs = paired(rows)
    assert pairs == 4 and sorted((r["seed"], r["mpc_bounds"]) for r in kept) == [
        (0, "conservative"),
        (0, "walkable"),
        (1, "conservative"),
        (1, "walkable"),
    ]
    text = remark1_report(rows)
    assert "2 of 4 (episode, planner) pairs ran under every arm" in text
    assert "| stl | conservative | 2 |" in text

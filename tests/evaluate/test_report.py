"""Aggregation of episode results into the evaluation table."""

from __future__ import annotations

import math

from tools.evaluate.report import aggregate, summary_table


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
    lines = [ln for ln in table.splitlines() if ln.startswith("| stl") or ln.startswith("| nostl")]
    assert len(lines) == 5  # stl a, stl b, stl ALL, nostl a, nostl ALL
    assert any("**ALL**" in ln and ln.startswith("| nostl") and "| 0.0 |" in ln for ln in lines)

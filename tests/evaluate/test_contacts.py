"""Contact events and who caused them, on synthetic tracks (robot 25 Hz, people 10 Hz, as recorded)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from tools.demo.episode import EpisodeMonitor, EpisodeSpec
from tools.evaluate.contacts import PERSON, ROBOT, find_contacts, rescore_row
from tools.evaluate.report import main as report_main

CONTACT_M = 0.55
T_END = 8.0


def robot_track(x_of_t, y_of_t=lambda t: 0.0 * t) -> np.ndarray:
    t = np.arange(0.0, T_END, 0.04)
    return np.column_stack([t, x_of_t(t), y_of_t(t)])


def person(pid: int, x_of_t, y_of_t=lambda t: 0.0 * t) -> np.ndarray:
    t = np.arange(0.0, T_END, 0.1)
    return np.column_stack([np.full_like(t, pid), t, x_of_t(t), y_of_t(t)])


def test_robot_walking_into_a_standing_person_is_robot_caused() -> None:
    robot = robot_track(lambda t: np.minimum(0.5 * t, 2.6))  # walks +x at 0.5 m/s, stops 0.4 m short
    ppl = person(3, lambda t: np.full_like(t, 3.0))
    (c,) = find_contacts(robot, ppl, CONTACT_M)
    assert c.cause == ROBOT and c.ped_id == 3
    assert c.t_start_s == pytest.approx((3.0 - CONTACT_M) / 0.5, abs=1e-6)
    assert c.robot_share_m == pytest.approx(0.5, abs=1e-3) and c.person_share_m == pytest.approx(0.0, abs=1e-9)
    assert c.window_s == pytest.approx(1.0) and c.min_distance_m == pytest.approx(0.4, abs=1e-6)


def test_person_walking_into_a_standing_robot_is_person_caused() -> None:
    robot = robot_track(lambda t: 0.0 * t)
    ppl = person(4, lambda t: 4.0 - 1.0 * t)  # walks through the robot at 1 m/s
    (c,) = find_contacts(robot, ppl, CONTACT_M)
    assert c.cause == PERSON
    assert c.person_share_m == pytest.approx(1.0, abs=1e-3) and c.robot_share_m == pytest.approx(0.0, abs=1e-9)
    # both moving: the robot creeps towards a faster person -> still the person's
    robot = robot_track(lambda t: 0.3 * t)
    (c,) = find_contacts(robot, ppl, CONTACT_M)
    assert c.cause == PERSON and c.robot_share_m == pytest.approx(0.3, abs=1e-2)
    # the robot backing away while hit: its share is negative, the person's
    robot = robot_track(lambda t: -0.2 * t)
    (c,) = find_contacts(robot, ppl, CONTACT_M)
    assert c.cause == PERSON and c.robot_share_m < 0


def test_near_miss_is_no_contact() -> None:
    robot = robot_track(lambda t: 0.0 * t)
    ppl = person(5, lambda t: 4.0 - 1.0 * t, lambda t: np.full_like(t, 0.6))  # passes 0.6 m beside it
    assert find_contacts(robot, ppl, CONTACT_M) == []


def test_two_separate_contacts_with_one_person_and_hysteresis() -> None:
    robot = robot_track(lambda t: 0.0 * t)
    # walks in to 0.3 m, out to 2 m, in again: two contacts (the dict layout of the monitor)
    t = np.arange(0.0, T_END, 0.1)
    x = 1.15 + 0.85 * np.cos(2 * np.pi * t / 4.0)
    (a, b) = find_contacts(robot, {7: list(zip(t, x, 0 * t))}, CONTACT_M)
    assert a.ped_id == b.ped_id == 7 and a.t_end_s < b.t_start_s
    assert a.cause == b.cause == PERSON
    # jitter of +-2 cm around the threshold inside one contact (within the hysteresis): one event
    d = np.where((t > 2.0) & (t < 4.0), CONTACT_M + 0.02 * np.sin(20 * t), 2.0)
    assert len(find_contacts(robot, person(8, lambda _t: d), CONTACT_M)) == 1


def test_rescore_fills_an_old_folder_and_the_monitor_scores_alike(tmp_path: Path) -> None:
    robot = robot_track(lambda t: np.minimum(0.5 * t, 2.6))
    bystander = person(4, lambda t: 6.0 - 1.0 * t, lambda t: 0 * t + 3)  # passes 3 m away
    ppl = np.vstack([person(3, lambda t: np.full_like(t, 3.0)), bystander])
    cmds = np.column_stack([np.arange(0.0, 6.0, 0.4), np.full(15, 0.5), np.zeros(15)])
    run = tmp_path / "eval"
    for name in ("ep-stl", "ep-nostl"):
        (run / name).mkdir(parents=True)
        np.savez(run / name / "trace.npz", robot=robot, people=ppl, step_cmds=cmds, goal=np.array([3.0, 0.0]))
    rows = [
        {"planner": p, "scenario": "head_on", "seed": 0, "success": False, "goal_reached": True, "falls": 0}
        | {"collisions": 1, "log_dir": f"/elsewhere/{n}"}  # the folder moved since the run
        for n, p in (("ep-stl", "stl"), ("ep-nostl", "nostl"))
    ]
    rows.append({"planner": "stl", "scenario": "head_on", "seed": 1, "error": "boom", "success": False})
    (run / "results.jsonl").write_text("".join(json.dumps(r) + "\n" for r in rows))
    assert report_main(["--rescore", str(run)]) == 0
    new = [json.loads(x) for x in (run / "results_rescored.jsonl").read_text().splitlines()]
    assert new[0]["contacts_robot_caused"] == 1 and new[0]["contacts_person_caused"] == 0
    assert new[0]["success_no_fault"] is False and new[0]["mean_cmd_velocity_mps"] == pytest.approx(0.5)
    assert "contacts" not in new[2]  # no trace: left as recorded
    summary = (run / "summary.md").read_text()
    assert "robot-caused contact %" in summary and "100.0 [100.0, 100.0] (>= " in summary
    assert not (run / "remark1.md").exists()  # one arm only
    assert rescore_row(rows[0], run / "ep-stl" / "trace.npz")["contacts"][0]["cause"] == ROBOT

    # the live monitor (same tracks) gives the same verdict
    class NoBus:
        def subscribe(self, *_a, **_k) -> None:
            pass

        def key(self, k: str) -> str:
            return k

    mon = EpisodeMonitor(NoBus(), (3.0, 0.0), 0.3)
    mon.robot_xy = [tuple(r) for r in robot]
    for pid, t, x, y in ppl:
        mon.people.setdefault(int(pid), []).append((t, x, y))
    mon.t_start, mon.t_last, mon.t_goal = 0.0, robot[-1, 0], 5.2
    mon.min_dist = 0.4
    res = mon.result(EpisodeSpec(scenario="head_on", time_limit_s=60.0), (0.0, 0.0))
    assert res.goal_reached and res.collisions == 1 and not res.success
    assert res.contacts_robot_caused == 1 and not res.success_no_fault
    assert res.contacts == new[0]["contacts"]

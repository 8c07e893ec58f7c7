"""The walking-envelope instruments: the stability verdict, terrain in lockstep, the report's tables.

The verdict is checked on synthetic results (it must be able to fail, for each of its reasons).
Terrain: the models build, a robot standing at a terrain's start or on a lowered floor is not
reported fallen, and falls on terrain geoms are still detected. Two slow tests run one push
while walking and one terrain walk and assert what the verdict says.
"""

from __future__ import annotations

import dataclasses
import math

import mujoco
import numpy as np
import pytest

import robot_model as rm
from robot_model import terrain as rm_terrain
from robot_model.contacts import ContactReader
from services.wbc import metrics, walk_report
from services.wbc import scenarios as sc
from tests.conftest import hold_stand_pd
from tests.wbc.helpers import assert_not_fallen

TERRAINS = (rm_terrain.slope(5.0), rm_terrain.slope(-5.0), rm_terrain.step(0.03), rm_terrain.step(-0.03))


# ---------------------------------------------------------------------------- synthetic results


def synthetic_walk(v_mps: float = 0.5, duration_s: float = 6.0, push_at_s: float = 1.0) -> sc.ScenarioResult:
    """A clean straight walk along +x at ``v_mps``, logged at 100 Hz, pushed once at ``push_at_s``."""
    t = np.arange(0.0, duration_s, 0.01)
    n = len(t)
    com = np.zeros((n, 3))
    com[:, 0] = v_mps * t
    com[:, 1] = 0.03 * np.sin(math.pi * t / 0.4)  # the lateral sway of a 0.4 s step
    com[:, 2] = 0.9
    com_vel = np.gradient(com, t, axis=0)
    return sc.ScenarioResult(
        name="synthetic",
        fallen=False,
        fall_reason="",
        fall_time_s=math.nan,
        t=t,
        com=com,
        com_vel=com_vel,
        pelvis_yaw=np.zeros(n),
        heading_des=np.zeros(n),
        saturation=np.full(n, 0.03),
        mode=np.ones(n),
        stance_slip_mps=np.full(n, 0.004),
        commanded=[(0.5 + 0.4 * i, v_mps, 0.0) for i in range(int(duration_s / 0.4) - 1)],
        pushes=(sc.Push(push_at_s, (200.0, 0.0, 0.0)),),
    )


def last_second(result: sc.ScenarioResult) -> slice:
    return slice(int(np.searchsorted(result.t, result.t[-1] - 1.0)), None)


def test_verdict_stable_on_a_clean_walk():
    verdict = metrics.stability_verdict(synthetic_walk())
    assert verdict.stable, verdict.reasons
    assert verdict.reasons == ()
    assert verdict.figures["speed_mps"] == pytest.approx(0.5, abs=0.01)
    assert verdict.figures["after_last_push_s"] > 3.0


def test_verdict_fails_on_a_saturation_storm_in_the_final_second_only():
    result = synthetic_walk()
    result.saturation[:200] = 0.8  # a storm right after the push is recovery, not instability
    assert metrics.stability_verdict(result).stable
    result.saturation[last_second(result)] = 0.4
    verdict = metrics.stability_verdict(result)
    assert not verdict.stable
    assert any("saturation" in r for r in verdict.reasons), verdict.reasons


def test_verdict_fails_on_a_sliding_stance_foot():
    result = synthetic_walk()
    result.stance_slip_mps[last_second(result)] = 0.2
    verdict = metrics.stability_verdict(result)
    assert not verdict.stable and any("sliding" in r for r in verdict.reasons), verdict.reasons


def test_verdict_fails_when_the_speed_is_off_the_command():
    result = synthetic_walk(v_mps=0.5)
    assert not metrics.stability_verdict(result, v_cmd_mps=0.8).stable
    result.commanded = [(c[0], 0.8, c[2]) for c in result.commanded]  # default: the last command
    verdict = metrics.stability_verdict(result)
    assert not verdict.stable and any("speed" in r for r in verdict.reasons), verdict.reasons


def test_verdict_fails_on_sideways_drift_and_on_heading():
    drift = synthetic_walk()
    drift.com[:, 1] += 0.3 * drift.t  # 0.3 m/s sideways
    verdict = metrics.stability_verdict(drift)
    assert not verdict.stable and any("lateral" in r for r in verdict.reasons), verdict.reasons
    # walking straight along a heading 20 deg off the command
    turned = synthetic_walk()
    yaw = math.radians(20.0)
    rot = np.array(((math.cos(yaw), -math.sin(yaw)), (math.sin(yaw), math.cos(yaw))))
    turned.com[:, :2] = turned.com[:, :2] @ rot.T
    turned.pelvis_yaw[:] = yaw
    verdict = metrics.stability_verdict(turned)
    assert not verdict.stable and any("heading" in r for r in verdict.reasons), verdict.reasons
    assert len(verdict.reasons) == 1, verdict.reasons  # speed along the heading and drift are fine
    # the same walk is stable when the commands asked for that heading
    turned.commanded[3] = (turned.commanded[3][0], 0.5, yaw)
    assert metrics.stability_verdict(turned).stable


def test_verdict_fails_when_judged_too_soon_after_the_push():
    verdict = metrics.stability_verdict(synthetic_walk(duration_s=6.0, push_at_s=3.5))
    assert not verdict.stable and any("after the last push" in r for r in verdict.reasons), verdict.reasons


def test_verdict_fails_on_a_fall_with_the_fall_as_its_reason():
    result = synthetic_walk()
    result = dataclasses.replace(result, fallen=True, fall_reason="pelvis height 0.5 m < 0.6 m", fall_time_s=5.9)
    verdict = metrics.stability_verdict(result)
    assert not verdict.stable
    assert verdict.reasons == ("fell at t = 5.90 s: pelvis height 0.5 m < 0.6 m",)


def test_hold_figures_and_top_sustained_speed():
    scen = sc.speed_envelope(0.6, dv_per_step=0.05, hold_steps=20)
    cmds = [scen.schedule(i) for i in range(60)]
    v = [c[0] for c in cmds if c is not None]
    assert max(np.diff(v)) <= 0.05 + 1e-9 and min(np.diff(v)) >= -0.05 - 1e-9
    assert sum(1 for x in v if x == 0.6) == 21  # reached on the last ramp step, then held 20 steps
    assert v[-1] == 0.0 and cmds[-1] is None  # ramped down, then nothing: the robot stops
    result = synthetic_walk(v_mps=0.6, duration_s=30.0)
    result.commanded = [(0.5 + 0.4 * i, x, 0.0) for i, x in enumerate(v)]
    result.mode[-100:] = 0
    hold = metrics.hold_figures(result)
    assert hold.held and hold.stood_at_end and hold.speed_mps == pytest.approx(0.6, abs=0.01)
    fell = dataclasses.replace(result, fallen=True, fall_time_s=5.0, fall_reason="x")
    assert not metrics.hold_figures(fell).held
    assert metrics.top_sustained_speed([metrics.hold_figures(fell), hold]) == pytest.approx(hold.speed_mps)


def test_markdown_counts_survival_per_force_and_direction():
    table, names = {}, []
    for direction, passes in (("forward", [True] * 4 + [False]), ("left", [True, False, False, True, True])):
        for seed, ok in enumerate(passes):
            name = f"walkpush_{direction}_{seed}"
            names.append(name)
            spec = {"kind": "walkpush", "v": 0.3, "direction": direction, "force": 200.0}
            summary = {"family": "pushes_walking", "spec": spec, "pass": ok, "fallen": not ok and seed == 4}
            table[name] = {"passivity W=0.40": dict(summary, reasons=[] if ok else ["why"])}
    md = walk_report.markdown_summary(table, names)
    assert "| 200 N | 0.3 m/s | 4/5, 1 fell | - | 4/5, 1 fell | 3/5 | - | 3/5 |" in md, md


# ---------------------------------------------------------------------------- terrain models


@pytest.mark.parametrize("terrain", TERRAINS, ids=lambda t: t.name)
def test_terrain_model_builds_with_ground_geoms_like_the_floor(terrain: rm_terrain.Terrain):
    model, data = rm_terrain.load_mujoco(terrain)
    reader = ContactReader(model)
    floor = reader.floor_id
    extra = sorted(reader.ground_ids - {floor})
    assert extra, "no terrain geoms"
    for g in extra:
        assert model.geom(g).name.startswith(rm.GROUND_GEOM_PREFIX)
        assert model.geom_contype[g] == model.geom_contype[floor]
        assert model.geom_conaffinity[g] == model.geom_conaffinity[floor]
    assert model.geom_pos[floor, 2] == pytest.approx(terrain.floor_z_m)
    # the robot starts on the flat approach, where it always stands
    assert np.allclose(data.qpos, rm.stand_qpos())
    assert not reader.fall_status(data).fallen
    # the geoms' top surfaces are the profile (rays from above, in the strip the robot walks)
    for x in (-1.0, 0.0, 0.5, terrain.start_x_m + 0.3, 3.0, 7.0, 12.0):
        z = reader.ground_height_below(data, np.array((x, 0.4, 3.0)))
        assert z == pytest.approx(terrain.height_at(x), abs=1e-6), x


def test_flat_model_has_only_the_floor_as_ground():
    model, data = rm.load_mujoco()
    reader = ContactReader(model)
    assert reader.ground_ids == {reader.floor_id}
    assert not reader.fall_status(data).fallen


@pytest.mark.parametrize("terrain", TERRAINS, ids=lambda t: t.name)
def test_stands_at_the_terrain_start_without_false_fall_reports(terrain: rm_terrain.Terrain):
    """Standing on the flat approach, also where the floor was lowered under a platform."""
    scen = sc.Scenario(f"stand_{terrain.name}", 2.0, lambda i: None, terrain=terrain)
    result = sc.run_scenario(scen)
    assert_not_fallen(result)
    assert metrics.drift_m(result) < 0.01


def test_pelvis_height_counts_from_the_ground_below_it():
    """At the bottom of the downhill the pelvis is 0.3 m above z = 0, 1 m above the ground: not fallen."""
    terrain = rm_terrain.slope(-5.0)
    model, data = rm_terrain.load_mujoco(terrain)
    reader = ContactReader(model)
    data.qpos[0] = 12.0
    data.qpos[2] += terrain.floor_z_m
    mujoco.mj_forward(model, data)
    assert data.xpos[reader.pelvis_id][2] < 0.6
    assert not reader.fall_status(data).fallen
    data.qpos[2] -= 0.45  # sunk: pelvis 0.55 m above the ground
    mujoco.mj_forward(model, data)
    status = reader.fall_status(data)
    assert status.fallen and "pelvis height" in status.reason


def test_feet_carry_the_weight_on_a_terrain_geom():
    """On the plateau above the uphill the feet stand on a terrain geom, not the floor."""
    terrain = rm_terrain.slope(5.0)
    model, data = rm_terrain.load_mujoco(terrain)
    reader = ContactReader(model)
    data.qpos[0] = 12.0
    data.qpos[2] += terrain.height_at(12.0)
    mujoco.mj_forward(model, data)
    hold_stand_pd(model, data)
    forces = reader.foot_forces(data)
    assert np.isclose(forces.sum(), 9.81 * model.body_subtreemass[1], rtol=0.05)
    assert not reader.fall_status(data).fallen


def test_non_foot_geom_on_a_terrain_geom_is_a_fall():
    """A knee-high block under the standing robot: the shins touch it while the pelvis is high enough."""
    block = rm_terrain.Terrain("block", (rm_terrain.Segment(-0.3, 0.3, 0.3, 0.3),))
    model, data = rm_terrain.load_mujoco(block)
    reader = ContactReader(model)
    status = reader.fall_status(data)
    assert status.fallen
    assert f"'{rm.GROUND_GEOM_PREFIX}block_0'" in status.reason, status.reason


def test_unpowered_robot_falls_on_the_step_down_platform():
    model, data = rm_terrain.load_mujoco(rm_terrain.step(-0.03))
    reader = ContactReader(model)
    data.ctrl[:] = 0.0
    status = None
    for _ in range(int(3.0 / model.opt.timestep)):
        mujoco.mj_step(model, data)
        status = reader.fall_status(data)
        if status.fallen:
            break
    assert status is not None and status.fallen and status.reason


# ---------------------------------------------------------------------------- slow: lockstep walks


@pytest.mark.slow
def test_push_while_walking_200_n_forward_at_0p3_mps():
    scen = sc.walking_push(0.3, "forward", force_n=200.0, seed=0)
    result = sc.run_scenario(scen)
    verdict = metrics.stability_verdict(result, v_cmd_mps=0.3, heading_rad=0.0)
    assert verdict.figures["after_last_push_s"] >= 3.0
    assert verdict.stable, verdict.reasons


@pytest.mark.slow
def test_walks_up_a_3_cm_step_at_0p5_mps():
    terrain = rm_terrain.step(0.03)
    result = sc.run_scenario(sc.terrain_walk(terrain, 0.5, n_steps=30))
    verdict = metrics.stability_verdict(result, v_cmd_mps=0.5, heading_rad=0.0)
    assert verdict.stable, verdict.reasons
    speed, progress = metrics.speed_from_x(result, terrain.start_x_m)
    assert progress > 3.0  # well onto the raised ground
    assert speed == pytest.approx(0.5, abs=0.1)

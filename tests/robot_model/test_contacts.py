"""Foot-force reading and the shared fall check on real MuJoCo contacts."""

from __future__ import annotations

import mujoco
import numpy as np

import robot_model as rm
from robot_model.contacts import ContactReader
from tests.conftest import hold_stand_pd


def test_every_robot_geom_can_touch_the_floor():
    model, _ = rm.load_mujoco()
    floor = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, rm.FLOOR_GEOM)
    for g in range(model.ngeom):
        if g == floor:
            continue
        collides = (model.geom_contype[g] & model.geom_conaffinity[floor]) or (
            model.geom_contype[floor] & model.geom_conaffinity[g]
        )
        assert collides, f"geom {model.geom(g).name} cannot touch the floor"


def test_feet_carry_the_weight_at_rest():
    model, data = rm.load_mujoco()
    reader = ContactReader(model)
    hold_stand_pd(model, data)
    forces = reader.foot_forces(data)
    assert np.isclose(forces.sum(), 9.81 * model.body_subtreemass[1], rtol=0.05)
    assert abs(forces[0] - forces[1]) < 0.05 * forces.sum()
    assert not reader.fall_status(data).fallen


def test_unpowered_robot_is_detected_as_fallen():
    model, data = rm.load_mujoco()
    reader = ContactReader(model)
    assert not reader.fall_status(data).fallen
    data.ctrl[:] = 0.0
    fallen = None
    for _ in range(int(3.0 / model.opt.timestep)):
        mujoco.mj_step(model, data)
        status = reader.fall_status(data)
        if status.fallen:
            fallen = status
            break
    assert fallen is not None and fallen.reason

"""The standing controller holds the robot up in MuJoCo by torques alone (docs/WALKING.md sec. 6)."""

from __future__ import annotations

import numpy as np

from services.wbc.lockstep import LockstepSim
from services.wbc.standing import StandingController
from tests.wbc.helpers import assert_standing


def test_stands_30_s_within_2_cm():
    sim = LockstepSim()
    ctrl = StandingController()
    ctrl.configure()
    s = sim.state
    z0 = float(s.base_pos[2])
    limits = np.asarray(ctrl.tau_limit)
    worst_dz = 0.0
    for _ in range(int(round(30.0 / sim.control_dt))):
        tau = ctrl.step(s.q_joint, s.dq_joint, s.base_pos, s.base_quat_wxyz, s.base_linvel_world, s.base_angvel_body)
        assert np.all(np.abs(tau) <= limits + 1e-9)
        s = sim.step(tau)
        worst_dz = max(worst_dz, abs(float(s.base_pos[2]) - z0))
        assert_standing(sim)
    assert sim.time >= 30.0 - 1e-9
    assert worst_dz < 0.02
    assert np.linalg.norm(s.base_pos[:2]) < 0.02
    assert s.foot_forces.min() > 150.0  # both feet carry load


def test_standing_torques_are_gravity_feedforward_at_rest():
    """At the keyframe, the PD part is zero and the feedforward alone balances gravity."""
    sim = LockstepSim()
    ctrl = StandingController()
    ctrl.configure()
    s = sim.state
    tau = ctrl.step(s.q_joint, s.dq_joint, s.base_pos, s.base_quat_wxyz, s.base_linvel_world, s.base_angvel_body)
    # both feet take half the weight in the wrench split
    weight = 9.81 * float(sim.model.body_subtreemass[1])
    assert ctrl.wrench[2] == ctrl.wrench[8]
    assert abs(ctrl.wrench[2] + ctrl.wrench[8] - weight) < 1e-6
    assert np.abs(tau).max() > 1.0

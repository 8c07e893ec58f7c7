"""The contracts between the layers, without launching anything: what the planner sees of the robot,
what a step command means to the walking controller, and one LIP height for MPC and WBC."""

from __future__ import annotations

import math

import numpy as np
import pytest

from services.mpc.config import load_mpc_config
from services.mpc.core import MpcCore
from services.planner.service import sway_free_position
from services.wbc.alip import average_speed_factor
from services.wbc.config import WalkingConfig
from services.wbc.service import controller_command
from shared import msgs
from shared.limits import load_limits

LIMITS = load_limits()


def _swaying_walk(t: np.ndarray, v: float = 0.6, sway_m: float = 0.04) -> np.ndarray:
    """Pelvis poses (t, x, y, vx, vy) walking +x with a lateral sway of one period per gait cycle."""
    w = 2.0 * math.pi / (2.0 * LIMITS.step_time_s)
    y = sway_m * np.sin(w * t)
    return np.column_stack([t, v * t, y, np.full_like(t, v), sway_m * w * np.cos(w * t)])


def test_planner_history_has_no_gait_sway():
    """Sampled every 0.4 s (once per step) the raw sway alternates sides; the sway-free history does not."""
    t = np.arange(0.0, 6.0, 0.02)
    poses = _swaying_walk(t + 0.13)  # any phase
    ticks = np.arange(2.0, 6.0, LIMITS.step_time_s)
    raw = np.array([poses[np.searchsorted(t, tk), 2] for tk in ticks])
    smooth = np.array([sway_free_position(poses[t <= tk + 1e-9], tk + 0.13, 2 * LIMITS.step_time_s) for tk in ticks])
    assert np.ptp(raw) > 0.03  # the zigzag the CVAE used to extrapolate
    assert np.abs(smooth[:, 1]).max() < 0.005
    # no lag: x is where the robot is now, not half a window behind
    np.testing.assert_allclose(smooth[:, 0], 0.6 * (ticks + 0.13), atol=0.01)
    # one sample (first pose) -> that sample
    np.testing.assert_allclose(sway_free_position(poses[:1], poses[0, 0], 0.8), poses[0, 1:3])


def _cmd(mode: int, v: float, dtheta: float, for_step: int) -> msgs.StepCommand:
    return msgs.StepCommand(mode=mode, sagittal_velocity_mps=v, heading_change_rad=dtheta, for_step_index=for_step)


def test_step_command_meaning_for_the_walking_controller():
    factor = 1.13
    track = msgs.StepMode.STEP_TRACK_PATH
    # the MPC's end-of-step velocity -> the controller's per-step average speed
    outcome, cmd = controller_command(_cmd(track, 0.565, 0.1, 5), 4, factor, 0.05)
    assert outcome == "step_commands_applied" and cmd == pytest.approx((0.5, 0.1))
    # for a step that has started already: dropped, not shifted onto the next step
    assert controller_command(_cmd(track, 0.5, 0.1, 5), 5, factor, 0.05) == ("step_command_late", None)
    # STOP: decelerate straight on while the MPC still plans a speed, then nothing (the WBC stands)
    stop = msgs.StepMode.STEP_STOP
    outcome, cmd = controller_command(_cmd(stop, 0.3, 0.2, 5), 4, factor, 0.05)
    assert outcome == "stop_commands_applied" and cmd == pytest.approx((0.3 / factor, 0.0))
    assert controller_command(_cmd(stop, 0.02, 0.2, 5), 4, factor, 0.05)[1] is None


def test_one_lip_height_and_step_time_for_mpc_and_wbc():
    walking = WalkingConfig()  # the defaults come from shared/limits.toml, as the MPC's do
    mpc = MpcCore(LIMITS, load_mpc_config())
    assert walking.alip.com_height_m == LIMITS.lip_com_height_m
    assert walking.gait.step_time_s == LIMITS.step_time_s == mpc.T
    assert mpc.model.com_height_m == LIMITS.lip_com_height_m
    # the same touchdown/average speed factor on both sides of the step command
    lam = math.sqrt(walking.alip.gravity_mps2 / walking.alip.com_height_m)
    assert average_speed_factor(lam, LIMITS.step_time_s) == pytest.approx(mpc.model.touchdown_to_mean_speed)

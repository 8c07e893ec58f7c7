"""Gait phase, stance switching and torque blending (docs/WALKING.md sec. 4 "Gait" and sec. 5 pitfall 2).

A step lasts nominally T; s = (t - t_step_start) / T_step (T_step = T except the first step).
The swing foot becomes the stance foot when s >= min_switch_phase and it has landed, or
unconditionally at s >= 1. Landed: its floor normal force exceeds ``touchdown_force_n``
(``touchdown.mode = "force"``), or, without force sensing, it has stalled while its reference still
descends (``"kinematic"``, docs/WALKING.md sec. 7). The phase guard keeps a scuff early in swing
from ending the step.
"""

from __future__ import annotations

from enum import IntEnum
from typing import TYPE_CHECKING

import numpy as np

from services.wbc.config import GaitConfig

if TYPE_CHECKING:
    from services.wbc.dynamics import RobotDynamics
    from services.wbc.swing import SwingTrajectory

LEFT, RIGHT = 0, 1


class GaitMode(IntEnum):
    STAND = 0  # double support, both feet loaded
    WALK = 1  # single support, alternating


class GaitScheduler:
    def __init__(self, config: GaitConfig) -> None:
        self.config = config
        self.mode = GaitMode.STAND
        self.stance = RIGHT
        self.step_start_t = 0.0
        self.step_duration_s = config.step_time_s
        self.phase = 0.0
        self.phase_rate = 1.0 / config.step_time_s  # ds/dt (1/s); changed by retime_step()
        self._anchor_t = 0.0
        self._anchor_phase = 0.0
        self.step_count = 0
        self.last_switch_t = -1e9
        self.stall_ticks = 0  # kinematic touchdown: consecutive ticks the swing sole has stalled

    @property
    def swing(self) -> int:
        return 1 - self.stance

    def start_walking(self, t: float, first_stance: int) -> None:
        """Start from double support with a shortened first step (GaitConfig.first_step_fraction).

        Standing with the CoM between the feet is, laterally, the mid-stance state of a periodic
        gait (zero lateral speed, CoM W/(2 cosh(lT/2)) from the stance foot), so the first step
        only needs the second half of a step: it then lands on the periodic orbit instead of
        falling to one side and offsetting the whole gait.
        """
        self.mode = GaitMode.WALK
        self.stance = first_stance
        self._new_step(t, self.config.first_step_fraction * self.config.step_time_s)
        self.last_switch_t = t

    def stop(self, t: float) -> None:
        self.mode = GaitMode.STAND
        self.phase = 0.0
        self.last_switch_t = t

    def _new_step(self, t: float, duration_s: float) -> None:
        self.step_start_t = t
        self.step_duration_s = duration_s
        self.phase = 0.0
        self.phase_rate = 1.0 / duration_s
        self._anchor_t = t
        self._anchor_phase = 0.0

    def update_phase(self, t: float) -> float:
        if self.mode == GaitMode.WALK:
            self.phase = self._anchor_phase + self.phase_rate * (t - self._anchor_t)
        return self.phase

    @property
    def remaining_s(self) -> float:
        return max(0.0, (1.0 - self.phase) / self.phase_rate)

    def retime_step(self, t: float, remaining_s: float) -> bool:
        """Re-time the current step: from now on the phase runs so that s = 1 in ``remaining_s``.

        The phase stays continuous (only its rate changes), so the swing reference does not jump.
        Returns False when nothing changed (not walking, or the same end time).
        """
        if self.mode != GaitMode.WALK or abs(remaining_s - self.remaining_s) < 1e-6:
            return False
        self._anchor_phase = self.update_phase(t)
        self._anchor_t = t
        self.phase_rate = (1.0 - self._anchor_phase) / max(remaining_s, 1e-3)
        self.step_duration_s = (t - self.step_start_t) + remaining_s
        return True

    def touchdown(
        self,
        foot_forces: np.ndarray | None,
        dyn: RobotDynamics | None = None,
        swing_ref: SwingTrajectory | None = None,
    ) -> bool:
        """True when the current step should end (call after update_phase and RobotDynamics.update).

        GaitConfig.touchdown.mode ``"force"``: the swing sole's normal force (``foot_forces``)
        exceeds touchdown_force_n. ``"kinematic"`` (no force sensing; ``dyn`` and ``swing_ref``
        needed): the swing sole has stalled (docs/WALKING.md sec. 7): its vertical velocity is
        above its reference's by more than stall_velocity_mps, i.e. it stopped while the reference
        still descends, for confirm_ticks ticks, less than max_height_m above the stance sole. A
        sole meeting a step up stops early; on flat ground and onto a step down the reference
        reaches its end first and the step ends at s >= 1, as it does when no force rises.
        """
        if self.mode != GaitMode.WALK:
            return False
        cfg = self.config
        if self.phase >= 1.0:
            return True
        if self.phase < cfg.min_switch_phase:
            self.stall_ticks = 0
            return False
        td = cfg.touchdown
        if td.mode != "kinematic":
            return foot_forces[self.swing] > cfg.touchdown_force_n
        if dyn is None or swing_ref is None:
            raise ValueError("kinematic touchdown needs the robot dynamics and the swing reference")
        sw = self.swing
        height = dyn.foot_pos[sw, 2] - dyn.foot_pos[self.stance, 2]
        # this tick's sole velocity against the reference's at the previous tick (evaluated after this)
        lag = dyn.foot_velocity_world(sw)[2] - swing_ref.vel[2]
        if height < td.max_height_m and lag > td.stall_velocity_mps:
            self.stall_ticks += 1
        else:
            self.stall_ticks = 0
        return self.stall_ticks >= td.confirm_ticks

    def switch(self, t: float) -> None:
        """The swing foot has landed: it becomes the stance foot and a new step starts."""
        self.stance = self.swing
        self._new_step(t, self.config.step_time_s)
        self.step_count += 1
        self.last_switch_t = t

    def blend_weight(self, t: float) -> float:
        """Weight of the new QP torque after a switch: ramps 0 -> 1 over torque_blend_s."""
        duration = self.config.torque_blend_s
        if duration <= 0.0:
            return 1.0
        return min(1.0, max(0.0, (t - self.last_switch_t) / duration))

"""What the whole body should do this tick, before any feedback: the contract between the walking
logic (controller.py: gait, ALIP, swing) and a whole-body law (wbc_qp.QpLaw, passivity.PassivityWBC).

The controller fills one ``TaskTargets`` per tick with desired positions, velocities and
accelerations only; each law applies its own feedback (the QP: PD to task accelerations; the
passivity law: Slotine-Li reference velocities and damping), so both run from the same plan.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from services.wbc.swing import SwingTrajectory


@dataclass
class TaskTargets:
    walking: bool = False  # single support (stance, swing) or double support (standing)
    stance: int = 0
    swing: int = 1
    #: pelvis: roll = pitch = 0, this yaw (rad, world), at rest
    pelvis_yaw_rad: float = 0.0
    com_height_m: float = 0.9
    #: standing: the CoM's horizontal target (world, m), at rest
    com_xy_m: np.ndarray = field(default_factory=lambda: np.zeros(2))
    #: walking: the LIP's horizontal CoM acceleration (g/H)(c - p_stance) (world, m/s^2)
    com_lip_acc: np.ndarray = field(default_factory=lambda: np.zeros(2))
    #: walking: the ankle's velocity feedback (g/H) kv (v_des - v) along the heading (world, m/s^2);
    #: the passivity law adds it to the LIP (the QP keeps its plain LIP task inside its CoP box)
    ankle_acc: np.ndarray = field(default_factory=lambda: np.zeros(2))
    #: walking: the swing foot's reference (pos/vel/acc world; yaw, yaw_rate, yaw_acc); evaluated
    swing_ref: SwingTrajectory | None = None
    #: joint posture (rad, JOINT_NAMES order): the QP's posture task, the passivity law's arm outputs
    q_nominal: np.ndarray = field(default_factory=lambda: np.zeros(0))

"""The controller's side of the actuator limits: never ask a joint for torque its motor cannot give
at the speed it turns, and brake a joint that runs past its rated speed.

The whole-body laws clip torques to the stall limits only (rm.TORQUE_LIMITS_NM). A real motor's
torque falls with speed (back-EMF): the sim models that (robot_model/hardware.py), and this guard
applies the same datasheet envelope (``ActuatorModel``, one place for it) to the command, so the
torque the controller believes it applies is the torque the joint gets. Above
``braking_from_fraction`` of the no-load speed it adds a braking torque proportional to the excess:
the laws have no joint-speed bound of their own, and in a fast swing or a fall the hip and knee
run past their rated speeds (1.05-1.2x at 1.4 m/s before this guard; robot_model/STATUS.md).
"""

from __future__ import annotations

import numpy as np

import robot_model as rm
from robot_model.hardware import ActuatorModel
from services.wbc.config import JointLimitConfig


class JointSpeedGuard:
    """``apply(tau, dq)`` in place, preallocated; counts the ticks on which it changed anything."""

    def __init__(self, config: JointLimitConfig) -> None:
        self.config = config
        w0 = np.asarray(rm.VELOCITY_LIMITS_RADPS, dtype=float)
        self._envelope = ActuatorModel(config.motor_corner_fraction) if config.torque_speed else None
        self._brake_from = config.braking_from_fraction * w0
        self._neg_brake_from = -self._brake_from
        self._gain = config.braking_gain_nms_per_radps
        self._tau_max = np.asarray(rm.TORQUE_LIMITS_NM, dtype=float)
        self._neg_tau_max = -self._tau_max
        self._over = np.zeros(w0.size)
        self._under = np.zeros(w0.size)
        # one exact test first (3 ufunc calls): every joint's speed against the lower of its two
        # thresholds, the corner speed and the braking speed; below them neither part can act,
        # which is most ticks of a walk (every numpy call costs 2-4 us on this machine kind)
        low = config.braking_from_fraction
        if self._envelope is not None:
            low = min(low, config.motor_corner_fraction)
        self._inv_low = 1.0 / (low * w0) if low > 0.0 else None
        self._ratio = np.zeros(w0.size)
        self._brake_ratio = config.braking_from_fraction / low if low > 0.0 else 0.0
        self.envelope_ticks = 0  # ticks on which the torque-speed envelope cut the command
        self.braking_ticks = 0  # ticks on which a joint ran past braking_from_fraction x its rated speed

    def apply(self, tau: np.ndarray, dq: np.ndarray) -> None:
        if not self.config.enabled:
            return
        fastest = np.inf
        if self._inv_low is not None:
            r = self._ratio
            np.multiply(dq, self._inv_low, out=r)
            np.abs(r, out=r)
            fastest = float(r.max())
            if fastest <= 1.0:
                return
        if fastest > self._brake_ratio:
            self._brake(tau, dq)
        if self._envelope is not None and self._envelope.limit(tau, dq):
            self.envelope_ticks += 1

    def _brake(self, tau: np.ndarray, dq: np.ndarray) -> None:
        over, under = self._over, self._under
        # excess speed above +limit (over > 0) and below -limit (under < 0); zero elsewhere
        np.subtract(dq, self._brake_from, out=over)
        np.subtract(dq, self._neg_brake_from, out=under)
        if over.max() > 0.0 or under.min() < 0.0:
            np.maximum(over, 0.0, out=over)
            np.minimum(under, 0.0, out=under)
            over += under
            over *= self._gain
            tau -= over
            np.minimum(tau, self._tau_max, out=tau)
            np.maximum(tau, self._neg_tau_max, out=tau)
            self.braking_ticks += 1

"""Swing-foot reference (docs/WALKING.md sec. 4).

Horizontal: cosine blend from the liftoff position to the (per-tick updated) ALIP target,
finishing at s = 0.9 with zero velocity. Vertical: a cosine bump of ``clearance`` on top of a
cosine blend from the liftoff height to ``end_height`` (2 mm below the ground so the foot is
still pressing down when s reaches 1 and the touchdown rule fires, sec. 6 "short irregular steps").
Both have zero velocity at the ends. Yaw: cosine blend from the liftoff yaw to the target yaw.
"""

from __future__ import annotations

import math

import numpy as np

from services.wbc.config import SwingConfig


def _cosine_blend(s: float, s_end: float) -> tuple[float, float, float]:
    """b(s) = (1 - cos(pi s / s_end)) / 2 clipped at s_end, and its 1st/2nd derivatives wrt s."""
    if s >= s_end:
        return 1.0, 0.0, 0.0
    if s <= 0.0:
        return 0.0, 0.0, 0.0
    w = math.pi / s_end
    return 0.5 * (1.0 - math.cos(w * s)), 0.5 * w * math.sin(w * s), 0.5 * w * w * math.cos(w * s)


class SwingTrajectory:
    def __init__(self, config: SwingConfig) -> None:
        self.config = config
        self.start = np.zeros(3)
        self.start_yaw = 0.0
        self.pos = np.zeros(3)
        self.vel = np.zeros(3)
        self.acc = np.zeros(3)
        self.yaw = 0.0
        self.yaw_rate = 0.0
        self.yaw_acc = 0.0

    def reset(self, liftoff_pos: np.ndarray, liftoff_yaw: float) -> None:
        """Call at liftoff (sec. 5 pitfall 2: reset the swing start position at liftoff)."""
        self.start[:] = liftoff_pos
        self.start_yaw = liftoff_yaw

    def evaluate(self, s: float, target_xy: np.ndarray, ground_z: float, target_yaw: float, phase_rate: float) -> None:
        """Fill pos/vel/acc (world, m, m/s, m/s^2) and yaw refs for phase ``s`` in [0, 1].

        ``phase_rate`` = ds/dt (1/T for a nominal step; piecewise constant, see GaitScheduler).
        """
        cfg = self.config
        inv_t = phase_rate
        b, db, ddb = _cosine_blend(s, cfg.xy_blend_end_phase)
        for i in range(2):
            delta = target_xy[i] - self.start[i]
            self.pos[i] = self.start[i] + b * delta
            self.vel[i] = db * delta * inv_t
            self.acc[i] = ddb * delta * inv_t * inv_t
        # vertical: blend start -> end height over the whole step + bump (1 - cos 2 pi s)/2 * clearance
        bz, dbz, ddbz = _cosine_blend(s, 1.0)
        z_end = ground_z + cfg.end_height_m
        dz = z_end - self.start[2]
        sc = min(max(s, 0.0), 1.0)
        w = 2.0 * math.pi
        bump = 0.5 * cfg.clearance_m * (1.0 - math.cos(w * sc))
        dbump = 0.5 * cfg.clearance_m * w * math.sin(w * sc) if s < 1.0 else 0.0
        ddbump = 0.5 * cfg.clearance_m * w * w * math.cos(w * sc) if s < 1.0 else 0.0
        self.pos[2] = self.start[2] + bz * dz + bump
        self.vel[2] = (dbz * dz + dbump) * inv_t
        self.acc[2] = (ddbz * dz + ddbump) * inv_t * inv_t
        dyaw = math.remainder(target_yaw - self.start_yaw, 2.0 * math.pi)
        self.yaw = self.start_yaw + b * dyaw
        self.yaw_rate = db * dyaw * inv_t
        self.yaw_acc = ddb * dyaw * inv_t * inv_t

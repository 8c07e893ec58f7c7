"""Heading-LIP step-to-step model of the biped (paper eqs. (3)-(4)).

One step lasts ``T`` (0.4 s). During a step the CoM moves along the line of
the step heading as a sagittal linear inverted pendulum about the stance foot:

    c_ddot = omega^2 c,   omega = sqrt(g / H),

where ``c`` is the CoM position relative to the stance foot along the heading.
The lateral sway is left to the walking controller (ALIP, fixed step width),
as in the paper.

Discrete model, indexed by touchdown ``k``. State ``s_k = (x, y, theta, v)``:
world CoM position, heading of the step that just ended, sagittal CoM velocity
at touchdown. Input ``u_k = (p, dtheta)`` applied at touchdown ``k``: the new
stance foot is yawed by ``dtheta`` and placed ``p`` metres ahead of the CoM
along the new heading (so the CoM starts the step at ``c = -p``). Then

    theta_{k+1} = theta_k + dtheta_k                                paper eq. (4)
    c_end       = -p_k cosh(wT) + v_k sinh(wT) / w                 paper eq. (3)
    v_{k+1}     = -p_k w sinh(wT) + v_k cosh(wT)                   paper eq. (3)
    d_k         = c_end + p_k   (CoM travel during step k)
    x_{k+1}     = x_k + d_k cos(theta_{k+1})                       paper eq. (4)
    y_{k+1}     = y_k + d_k sin(theta_{k+1})

The sagittal velocity is carried across a heading change unchanged (the
heading frame turns with the robot), as in the paper. The authors' SZN-MPC
code multiplies the foot term of the velocity update by an extra cos(theta);
that factor is not in the paper's equations and is not used here.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

GRAVITY_MPS2 = 9.81


@dataclasses.dataclass(frozen=True)
class LipModel:
    """Closed-form coefficients of the sagittal LIP for one step."""

    com_height_m: float
    step_time_s: float
    gravity_mps2: float = GRAVITY_MPS2

    @property
    def omega(self) -> float:
        """Pendulum frequency omega = sqrt(g / H) (1/s)."""
        return math.sqrt(self.gravity_mps2 / self.com_height_m)

    @property
    def cosh_wt(self) -> float:
        return math.cosh(self.omega * self.step_time_s)

    @property
    def sinh_wt(self) -> float:
        return math.sinh(self.omega * self.step_time_s)

    # ---- within one step (continuous closed form) --------------------------

    def propagate(self, c_m: float, v_mps: float, dt_s: float) -> tuple[float, float]:
        """CoM offset from the stance foot and velocity after ``dt_s`` of stance."""
        w = self.omega
        ch, sh = math.cosh(w * dt_s), math.sinh(w * dt_s)
        return ch * c_m + sh / w * v_mps, w * sh * c_m + ch * v_mps

    # ---- step to step (paper eq. (3)) --------------------------------------

    def step_sagittal(self, v_mps: float, foot_x_m: float) -> tuple[float, float, float]:
        """One step from touchdown: (CoM travel d, end velocity, end offset c_end)."""
        c_end = -foot_x_m * self.cosh_wt + v_mps * self.sinh_wt / self.omega
        v_end = -foot_x_m * self.omega * self.sinh_wt + v_mps * self.cosh_wt
        return c_end + foot_x_m, v_end, c_end

    def step(self, state: np.ndarray, foot_x_m: float, dtheta_rad: float) -> np.ndarray:
        """Paper eqs. (3)-(4): state (x, y, theta, v) at touchdown -> next touchdown."""
        x, y, theta, v = (float(s) for s in state)
        travel, v_end, _ = self.step_sagittal(v, foot_x_m)
        theta_next = theta + dtheta_rad
        return np.array([x + travel * math.cos(theta_next), y + travel * math.sin(theta_next), theta_next, v_end])

    def rollout(self, state0: np.ndarray, foot_x_m: np.ndarray, dtheta_rad: np.ndarray) -> np.ndarray:
        """States at touchdowns 0..N (shape (N+1, 4)) for an input sequence (vectorised)."""
        n = len(foot_x_m)
        out = np.empty((n + 1, 4))
        out[0] = state0
        v = np.empty(n + 1)
        v[0] = state0[3]
        a, b = self.cosh_wt, self.omega * self.sinh_wt
        for k in range(n):  # scalar recursion: n is 8, cheaper than building powers
            v[k + 1] = a * v[k] - b * foot_x_m[k]
        travel = (1.0 - a) * foot_x_m + (self.sinh_wt / self.omega) * v[:-1]
        theta = state0[2] + np.cumsum(dtheta_rad)
        out[1:, 0] = state0[0] + np.cumsum(travel * np.cos(theta))
        out[1:, 1] = state0[1] + np.cumsum(travel * np.sin(theta))
        out[1:, 2] = theta
        out[1:, 3] = v[1:]
        return out

    def com_offsets(self, v_touchdown: np.ndarray, foot_x_m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """CoM offset from the stance foot at the start (-p) and end of each step."""
        c_end = -foot_x_m * self.cosh_wt + v_touchdown * self.sinh_wt / self.omega
        return -foot_x_m, c_end

    # ---- gait helpers -------------------------------------------------------

    def periodic_foot_x(self, v_mps: float) -> float:
        """Foot placement of the periodic gait whose touchdown velocity is ``v``.

        Symmetric step: the CoM goes from -p to +p about the stance foot, so
        v = p w coth(wT/2).
        """
        return v_mps * math.tanh(0.5 * self.omega * self.step_time_s) / self.omega

    @property
    def touchdown_to_mean_speed(self) -> float:
        """Touchdown velocity / mean speed of the periodic gait, (wT/2) coth(wT/2).

        The CoM is slowest above the foot, so a path's mean speed corresponds
        to a touchdown velocity about 1.13x larger (docs/WALKING.md section 1).
        """
        half = 0.5 * self.omega * self.step_time_s
        return half / math.tanh(half)

    def position_in_step(self, c0_m: float, v0_mps: float, dt_s: np.ndarray) -> np.ndarray:
        """CoM travel along the step heading after ``dt_s`` (array) from the step start."""
        w = self.omega
        return (np.cosh(w * dt_s) - 1.0) * c0_m + np.sinh(w * dt_s) / w * v0_mps

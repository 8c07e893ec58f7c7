"""ALIP one-step-ahead foot placement (Gong & Grizzle, arXiv 2008.10763; docs/WALKING.md sec. 1).

State about the stance contact point, in the stance-heading frame (x forward, y left):
x_c, y_c = CoM relative to the stance sole; L = whole-body angular momentum about that point.
Each tick the state is propagated to the end of the current step, then the next stance foot is
placed so that L reaches L_des at the end of the *next* step. L is assumed to carry through the
impact unchanged.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from services.wbc.config import AlipConfig


def average_speed_factor(lam: float, step_time_s: float) -> float:
    """(lT/2) coth(lT/2): end-of-step speed / average speed over a step (1.134 at H=0.95, T=0.4)."""
    half = 0.5 * lam * step_time_s
    return half / math.tanh(half)


@dataclass
class AlipPrediction:
    """Outputs of one placement computation, all in the stance-heading frame (m, kg m^2/s)."""

    step_x: float = 0.0  # swing-foot target relative to the stance sole
    step_y: float = 0.0
    raw_step_x: float = 0.0  # before the clamps (a step beyond the reach shows here)
    raw_step_y: float = 0.0  # before the clamps (a crossover shows here)
    xc_end: float = 0.0  # predicted state at the end of the current step
    yc_end: float = 0.0
    ly_end: float = 0.0
    lx_end: float = 0.0
    ly_des: float = 0.0
    lx_des: float = 0.0


class AlipPlanner:
    def __init__(self, config: AlipConfig, mass_kg: float, step_time_s: float, step_width_m: float) -> None:
        self.config = config
        self.mass = mass_kg
        self.step_time = step_time_s
        self.step_width = step_width_m
        self.height = config.com_height_m
        self.lam = math.sqrt(config.gravity_mps2 / self.height)
        lt = self.lam * step_time_s
        self.cosh_t = math.cosh(lt)
        self.sinh_t = math.sinh(lt)
        self.mhl = mass_kg * self.height * self.lam
        self.speed_factor = average_speed_factor(self.lam, step_time_s) if config.average_speed_scaling else 1.0
        # lateral L of a periodic gait of width W: (1/2) m H W l tanh(lT/2)  (sec. 1)
        self.lx_width = 0.5 * mass_kg * self.height * step_width_m * self.lam * math.tanh(0.5 * lt)
        self.out = AlipPrediction()

    def desired_momentum(self, vx_avg_mps: float, vy_avg_mps: float, stance_is_left: bool) -> tuple[float, float]:
        """L_des at the end of the next step from the desired (average) velocity, sec. 1 mapping."""
        mh = self.mass * self.height
        ly_des = mh * vx_avg_mps * self.speed_factor
        # minus when the current stance is left: the next stance is right, whose step ends moving left->right
        lx_des = -mh * vy_avg_mps * self.speed_factor + (-self.lx_width if stance_is_left else self.lx_width)
        return ly_des, lx_des

    def plan(
        self,
        xc: float,
        yc: float,
        lx: float,
        ly: float,
        remaining_time_s: float,
        vx_avg_mps: float,
        vy_avg_mps: float,
        stance_is_left: bool,
    ) -> AlipPrediction:
        """Swing-foot target relative to the stance sole (heading frame), with the sec. 1 clamps."""
        lam, mhl = self.lam, self.mhl
        tr = max(0.0, remaining_time_s)
        ch, sh = math.cosh(lam * tr), math.sinh(lam * tr)
        out = self.out
        # propagate to the end of the current step (sec. 1)
        out.xc_end = ch * xc + sh * ly / mhl
        out.ly_end = mhl * sh * xc + ch * ly
        out.yc_end = ch * yc - sh * lx / mhl
        out.lx_end = -mhl * sh * yc + ch * lx
        out.ly_des, out.lx_des = self.desired_momentum(vx_avg_mps, vy_avg_mps, stance_is_left)
        # CoM relative to the new stance foot at the start of the next step that reaches L_des
        xc_plus = (out.ly_des - self.cosh_t * out.ly_end) / (mhl * self.sinh_t)
        yc_plus = -(out.lx_des - self.cosh_t * out.lx_end) / (mhl * self.sinh_t)
        cfg = self.config
        step_x = out.xc_end - xc_plus
        step_y = out.yc_end - yc_plus
        out.raw_step_x = step_x
        out.raw_step_y = step_y
        out.step_x = min(max(step_x, -cfg.max_step_x_m), cfg.max_step_x_m)  # scalar min/max: np.clip is ~5 us
        # the swing foot must stay on its own side (no leg crossing): left swing -> +y
        out.step_y = self._clamp_y(step_y, stance_is_left)
        return out

    # ------------------------------------------------------------------ step-time adaptation
    def _clamp_y(self, step_y: float, stance_is_left: bool) -> float:
        cfg = self.config
        if stance_is_left:
            return min(max(step_y, -cfg.max_step_y_m), -cfg.min_step_y_m)
        return min(max(step_y, cfg.min_step_y_m), cfg.max_step_y_m)

    def two_step_error(
        self,
        xc: float,
        yc: float,
        lx: float,
        ly: float,
        remaining_s: float,
        stance_is_left: bool,
        ly_des: float,
    ) -> float:
        """Squared L errors over the next two steps if the current step lasts ``remaining_s`` more.

        Propagates the ALIP through the end of this step, the clamped placement of the swing foot,
        the next step (nominal T), the clamped placement after it and one more step, and compares
        the end-of-step L with L_des each time (sagittal and lateral). Without clamps both errors
        are zero; with a clamp active (a push towards the stance side needs a leg crossing, or a
        step beyond the reach) the step time that minimises them is the one to use.
        """
        lam, mhl, ch_t, sh_t = self.lam, self.mhl, self.cosh_t, self.sinh_t
        max_x = self.config.max_step_x_m
        ch, sh = math.cosh(lam * remaining_s), math.sinh(lam * remaining_s)
        x, Ly = ch * xc + sh * ly / mhl, mhl * sh * xc + ch * ly
        y, Lx = ch * yc - sh * lx / mhl, -mhl * sh * yc + ch * lx
        err = 0.0
        left = stance_is_left
        for weight in (0.5, 1.0):
            lx_des = -self.lx_width if left else self.lx_width
            x_plus = (ly_des - ch_t * Ly) / (mhl * sh_t)
            y_plus = -(lx_des - ch_t * Lx) / (mhl * sh_t)
            x -= min(max(x - x_plus, -max_x), max_x)  # CoM relative to the new stance foot
            y -= self._clamp_y(y - y_plus, left)
            x, Ly = ch_t * x + sh_t * Ly / mhl, mhl * sh_t * x + ch_t * Ly
            y, Lx = ch_t * y - sh_t * Lx / mhl, -mhl * sh_t * y + ch_t * Lx
            err += weight * ((Lx - lx_des) ** 2 + (Ly - ly_des) ** 2)
            left = not left
        return err


class StepSpeedIntegrator:
    """Per-step integral on the sagittal speed error (docs/WALKING.md sec. 1: gain 0.3, clamp +/-0.3 m/s)."""

    def __init__(self, gain: float, clamp_mps: float, enabled: bool = True) -> None:
        self.gain = gain
        self.clamp = clamp_mps
        self.enabled = enabled
        self.correction_mps = 0.0

    def reset(self) -> None:
        self.correction_mps = 0.0

    def update(self, commanded_mps: float, measured_mps: float) -> float:
        """Call once per completed step with that step's commanded and achieved average speed."""
        if self.enabled:
            self.correction_mps += self.gain * (commanded_mps - measured_mps)
            self.correction_mps = min(max(self.correction_mps, -self.clamp), self.clamp)
        return self.correction_mps

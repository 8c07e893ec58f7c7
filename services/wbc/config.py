"""Walking-controller configuration (one dataclass tree; defaults = the values the suite passes with).

Gains and weights follow WALKING.md sec. 6 ("Walking controller that worked") unless noted.
"""

from __future__ import annotations

from dataclasses import dataclass, field


@dataclass(frozen=True)
class GaitConfig:
    step_time_s: float = 0.4  # paper / WALKING.md sec. 1
    #: commanded lateral step width W (m). The paper uses 0.4 m; see STATUS.md for the comparison.
    step_width_m: float = 0.40
    #: touchdown rule (WALKING.md sec. 5/6): switch when s >= min_switch_phase and swing Fz > threshold, or at s >= 1
    min_switch_phase: float = 0.5
    touchdown_force_n: float = 40.0
    #: torque blend after each contact switch (WALKING.md sec. 5 pitfall 2: 20-50 ms); 0 = instant
    torque_blend_s: float = 0.02
    #: no command for this long -> stop walking and stand on both feet (task: ~2 s)
    stand_timeout_s: float = 2.0
    #: step-time adaptation (controller._adapt_step_time): only while an ALIP lateral clamp is active,
    #: pick the remaining step time among candidates +/- step_time_offsets_s that minimises the
    #: two-step L error (alip.two_step_error); step duration kept in [min, max]
    step_time_offsets_s: tuple[float, ...] = (-0.15, -0.1, -0.05, 0.0, 0.05, 0.1, 0.15)
    min_step_time_s: float = 0.25
    max_step_time_s: float = 0.6
    step_time_change_weight: float = 1e4  # cost per s^2 of change, against (kg m^2/s)^2 of L error
    adapt_phase_window: tuple[float, float] = (0.15, 0.8)
    clamp_active_margin_m: float = 0.01
    max_swing_speed_mps: float = 1.5  # a re-timed step must leave the swing foot time to arrive
    #: duration of the first step out of a stand, as a fraction of T (gait.py start_walking)
    first_step_fraction: float = 0.5


@dataclass(frozen=True)
class AlipConfig:
    com_height_m: float = 0.90  # H, the CoM height the QP holds (stand keyframe: 0.913 m)
    gravity_mps2: float = 9.81
    #: WALKING.md sec. 1: commanding an average speed needs Ly_des scaled by (lT/2)coth(lT/2) = 1.134
    average_speed_scaling: bool = True
    max_step_x_m: float = 0.6  # WALKING.md sec. 5 pitfall 5
    min_step_y_m: float = 0.10
    #: WALKING.md sec. 1 quotes 0.60 m (Cassie); our hip-roll range (1.0 rad) reaches 0.8 m and the
    #: 150 N lateral push at the end of a step needs it (with 0.60 m the next step cannot catch the CoM)
    max_step_y_m: float = 0.80
    freeze_before_touchdown_s: float = 0.05  # placement frozen in the last 0.05 s (sec. 6)
    max_heading_change_rad: float = 0.2618  # 15 deg per step (sec. 5 pitfall 4)


@dataclass(frozen=True)
class SpeedLoopConfig:
    """Per-step integrator on the sagittal speed error (WALKING.md sec. 6: needed to reach the command)."""

    gain: float = 0.3
    clamp_mps: float = 0.3
    enabled: bool = True


@dataclass(frozen=True)
class SwingConfig:
    clearance_m: float = 0.08
    end_height_m: float = -0.002  # aim 2 mm below the ground so steps last the full T (sec. 6)
    xy_blend_end_phase: float = 0.9  # horizontal blend finishes at s = 0.9 (sec. 6)


@dataclass(frozen=True)
class TaskGains:
    kp: float
    kd: float
    weight: float


@dataclass(frozen=True)
class QpConfig:
    pelvis_orientation: TaskGains = TaskGains(50.0, 15.0, 10.0)
    com_height: TaskGains = TaskGains(100.0, 20.0, 100.0)
    com_horizontal_weight: float = 100.0  # LIP feedforward only while walking (sec. 6)
    #: CoM xy PD used in double support (standing)
    com_stand: TaskGains = TaskGains(30.0, 12.0, 100.0)
    swing_position: TaskGains = TaskGains(625.0, 50.0, 100.0)
    swing_orientation: TaskGains = TaskGains(2500.0, 100.0, 100.0)
    posture: TaskGains = TaskGains(25.0, 10.0, 0.01)
    torque_regularization: float = 1e-4
    force_regularization: float = 1e-5
    #: Double support: how the net tangential force splits between the feet is free. The torque
    #: regularisation alone picks leg-aligned "A-frame" forces that push the soles apart (17 N each
    #: at a 0.4 m stance); the friction holds them, but the stance is then one slip away from
    #: widening, and a wider stance pushes harder (in MuJoCo, whose friction creeps below the
    #: limit: 0.41 -> 0.72 m in a minute of standing, then a fall on the next start). This weight on
    #: the feet's internal force, ||f_L,xy - f_R,xy||^2 and (m_z,L - m_z,R)^2, keeps it near zero and
    #: leaves the net force (the CoM task's) free.
    internal_force_weight: float = 1e-1
    qdd_regularization: float = 1e-6
    friction_coefficient: float = 0.6
    cop_half_length_m: float = 0.02  # CoP box +/- 2 cm x +/- 1 cm (sec. 6)
    cop_half_width_m: float = 0.01
    cop_half_length_stand_m: float = 0.08  # standing uses most of the sole
    cop_half_width_stand_m: float = 0.03
    yaw_moment_ratio: float = 0.02  # |Mz| <= 0.02 Fz
    min_normal_force_n: float = 10.0
    contact_velocity_damping: float = 20.0  # J qdd + Jdot qd = -20 J v
    eps_abs: float = 1e-6
    max_iter: int = 60
    #: PIQP's Ruiz equilibration on every update costs ~50 us and ~3 iterations on this problem,
    #: which is well scaled already; 0 disables it (bench_wbc: PIQP 140 -> 87 us median)
    preconditioner_iter: int = 0


@dataclass(frozen=True)
class WalkingConfig:
    control_dt_s: float = 0.001
    gait: GaitConfig = field(default_factory=GaitConfig)
    alip: AlipConfig = field(default_factory=AlipConfig)
    speed_loop: SpeedLoopConfig = field(default_factory=SpeedLoopConfig)
    swing: SwingConfig = field(default_factory=SwingConfig)
    qp: QpConfig = field(default_factory=QpConfig)

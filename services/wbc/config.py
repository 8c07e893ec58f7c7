"""WBC configuration, the one home of every dataclass ``services/wbc/config.toml`` loads into.

``WbcConfig`` = service settings + the walking controller (``WalkingConfig``: one dataclass tree;
defaults = the values the walking suite passes with) + the low-level link. Gains and weights:
docs/WALKING.md sec. 1-4 (the section is named where a value is set). The step time and the
pendulum height default to shared/limits.toml, which the MPC and the planner read too.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, field
from pathlib import Path

from services.wbc.rt_guard import RtGuardConfig
from shared.config import ANY, FRACTION, NON_NEGATIVE, POSITIVE, Range
from shared.limits import LocomotionLimits, load_limits
from shared.lowlevel import LinkConfig

DEFAULT_CONFIG = Path(__file__).with_name("config.toml")


@functools.cache
def _limits() -> LocomotionLimits:
    return load_limits()


#: a height relative to the ground the swing foot aims at (negative: below it); +/- 5 cm brackets
#: every sensible aim (the QP lags ~5 mm, the passivity law ~1 mm)
_END_HEIGHT = Range(ge=-0.05, le=0.05)


TOUCHDOWN_MODES = ("force", "kinematic")


@dataclass(frozen=True)
class TouchdownConfig:
    """How the gait decides the swing foot has landed (gait.py ``touchdown``; docs/WALKING.md sec. 7).

    ``"force"``: the swing sole's normal force exceeds GaitConfig.touchdown_force_n. ``"kinematic"``:
    no force sensing; the swing sole stalls, i.e. descends slower than its reference by more than
    ``stall_velocity_mps`` for ``confirm_ticks`` ticks in a row while less than ``max_height_m``
    above the stance sole. Either way the step ends at s >= 1, and never before min_switch_phase.
    """

    RANGES = {"stall_velocity_mps": POSITIVE, "max_height_m": POSITIVE, "confirm_ticks": Range(ge=1)}
    mode: str = "kinematic"
    #: in free swing the sole lags its vertical reference by up to 0.2 m/s (QP law; 0.24 with the
    #: sim's sensor noise; passivity 0.06); a sole that meets the ground while the reference still
    #: descends at 0.3-0.6 m/s stops within 1-2 ms
    stall_velocity_mps: float = 0.25
    #: above the stance sole: the apex of the swing (0.08 m) never counts; a step up to this does
    max_height_m: float = 0.06
    confirm_ticks: int = 2


@dataclass(frozen=True)
class GaitConfig:
    RANGES = {
        "step_time_s": POSITIVE,
        "step_width_m": POSITIVE,
        "min_switch_phase": FRACTION,
        "touchdown_force_n": NON_NEGATIVE,
        "torque_blend_s": NON_NEGATIVE,  # 0 = instant
        "stand_timeout_s": POSITIVE,
        # signed changes of the remaining step time; a candidate that leaves [min_step_time_s,
        # max_step_time_s] or the swing foot too little time is skipped, so any value is safe
        "step_time_offsets_s": ANY,
        "min_step_time_s": POSITIVE,
        "max_step_time_s": POSITIVE,
        "step_time_change_weight": NON_NEGATIVE,
        "adapt_phase_window": FRACTION,
        "clamp_active_margin_m": NON_NEGATIVE,
        "max_swing_speed_mps": POSITIVE,  # divided by
        "first_step_fraction": Range(gt=0, le=1),  # the first step lasts this x T: 0 divides by zero
    }
    #: one step T: shared/limits.toml step_time_s, the MPC's step and the planner's waypoint spacing
    step_time_s: float = field(default_factory=lambda: _limits().step_time_s)
    #: commanded lateral step width W (m). The paper uses 0.4 m; see STATUS.md for the comparison.
    step_width_m: float = 0.40
    #: touchdown rule (docs/WALKING.md sec. 4): switch when s >= min_switch_phase and swing Fz > threshold, or at s >= 1
    min_switch_phase: float = 0.5
    touchdown_force_n: float = 40.0
    #: force or kinematic touchdown detection (TouchdownConfig)
    touchdown: TouchdownConfig = field(default_factory=TouchdownConfig)
    #: torque blend after each contact switch (docs/WALKING.md sec. 5 pitfall 2: 20-50 ms); 0 = instant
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
    #: a re-timed step must leave the swing foot time to arrive (mean speed over the rest of the
    #: swing). 1.5 m/s until session 8 forbade every shorter step after a 200 N forward push at
    #: 0.8 m/s (0.9 m to go), and the robot ran away; the swing itself peaks at ~5 m/s at 1.4 m/s.
    max_swing_speed_mps: float = 3.0
    #: re-time also when the sagittal placement clamp (AlipConfig.max_step_x_m) binds: a hard
    #: forward push at 0.8 m/s asks for a step beyond the reach, and stepping sooner brakes sooner
    adapt_on_sagittal_clamp: bool = True
    #: duration of the first step out of a stand, as a fraction of T (gait.py start_walking)
    first_step_fraction: float = 0.5


@dataclass(frozen=True)
class AlipConfig:
    RANGES = {
        "com_height_m": POSITIVE,
        "gravity_mps2": POSITIVE,
        "max_step_x_m": NON_NEGATIVE,
        "min_step_y_m": NON_NEGATIVE,
        "max_step_y_m": POSITIVE,
        "freeze_before_touchdown_s": NON_NEGATIVE,
        "max_heading_change_rad": NON_NEGATIVE,
        "turn_full_below_mps": NON_NEGATIVE,
        "turn_max_speed_mps": POSITIVE,
        "turn_ratio_at_max_speed": Range(gt=0, le=1),
        "max_speed_change_mps": POSITIVE,
        "fast_speed_change_mps": POSITIVE,
        "fast_from_mps": NON_NEGATIVE,
        "max_speed_drop_mps": POSITIVE,
        "height_change_mps": POSITIVE,
    }
    #: H, the CoM height the laws hold (stand keyframe: 0.913 m): shared/limits.toml
    #: lip_com_height_m, the MPC's LIP height, so the step planner predicts these dynamics
    com_height_m: float = field(default_factory=lambda: _limits().lip_com_height_m)
    gravity_mps2: float = 9.81
    #: docs/WALKING.md sec. 1: commanding an average speed needs Ly_des scaled by (lT/2)coth(lT/2) = 1.134
    average_speed_scaling: bool = True
    max_step_x_m: float = 0.6  # docs/WALKING.md sec. 5 pitfall 5
    min_step_y_m: float = 0.10
    #: docs/WALKING.md sec. 1 quotes 0.60 m (Cassie); our hip-roll range (1.0 rad) reaches 0.8 m and the
    #: 150 N lateral push at the end of a step needs it (with 0.60 m the next step cannot catch the CoM)
    max_step_y_m: float = 0.80
    freeze_before_touchdown_s: float = 0.05  # placement frozen in the last 0.05 s (sec. 1)
    max_heading_change_rad: float = 0.2618  # 15 deg per step (sec. 5 pitfall 4)
    #: turn envelope: the full heading change per step up to this commanded speed, then linearly
    #: less, down to ``turn_ratio_at_max_speed`` of it at ``turn_max_speed_mps``. Every live fall of
    #: the passivity law (5 of 29 demos) came after the MPC asked for alternating 12-15 deg steps at
    #: 0.75-0.8 m/s; people slow down to turn, and so does this controller's command intake.
    #: Defaults from shared/limits.toml, where the MPC reads them too (service.model_turn_envelope).
    turn_full_below_mps: float = field(default_factory=lambda: _limits().turn_full_below_mps)
    turn_max_speed_mps: float = field(default_factory=lambda: _limits().turn_max_speed_mps)
    turn_ratio_at_max_speed: float = field(default_factory=lambda: _limits().turn_ratio_at_max_speed)
    #: Step-to-step change of the commanded speed magnitude. The live MPC has asked for
    #: 0.29 -> 0.76 -> 0.29 m/s on consecutive steps while turning 15 deg each way; the soak's
    #: falls came out of such sequences. Speeding up: at most ``max_speed_change_mps`` per step up
    #: to ``fast_from_mps``, ``fast_speed_change_mps`` above it (at 1.4 m/s the sagittal margin is
    #: thin: a 0.05 m/s-per-step ramp holds 1.4 m/s, 0.1 per step from a stand overshoots to
    #: 1.9 m/s and trips; robot_model/STATUS.md "Speed envelope"). Slowing down: at most
    #: ``max_speed_drop_mps`` per step, so braking stays quick. A missing command still means "in
    #: place" at once: that is the safe reaction, and it holds from 1.4 m/s.
    max_speed_change_mps: float = 0.2
    fast_speed_change_mps: float = 0.05
    fast_from_mps: float = 1.0
    max_speed_drop_mps: float = 0.4
    #: the CoM height target moves to com_height_m at this rate from wherever the CoM starts
    height_change_mps: float = 0.1


@dataclass(frozen=True)
class SpeedLoopConfig:
    """Per-step integrator on the sagittal speed error (docs/WALKING.md sec. 1: needed to reach the command)."""

    RANGES = {"gain": NON_NEGATIVE, "clamp_mps": NON_NEGATIVE}

    gain: float = 0.3
    clamp_mps: float = 0.3
    enabled: bool = True


@dataclass(frozen=True)
class SwingConfig:
    RANGES = {
        "clearance_m": NON_NEGATIVE,
        "end_height_m": _END_HEIGHT,
        "xy_blend_end_phase": Range(gt=0, le=1),
        "ground_estimate_phase": FRACTION,
        "slope_filter": Range(gt=0, le=1),
        "slope_deadband_rad": NON_NEGATIVE,
        "max_ground_step_m": NON_NEGATIVE,
    }
    clearance_m: float = 0.08
    end_height_m: float = -0.002  # aim 2 mm below the ground so steps last the full T (sec. 4)
    xy_blend_end_phase: float = 0.9  # horizontal blend finishes at s = 0.9 (sec. 4)
    #: Terrain-relative swing: the swing foot aims at the ground height the slope under the stance
    #: sole predicts at the target (controller._latch_ground_slope), read at this phase of each
    #: step (the sole has settled), averaged with this weight per step, ignored below the deadband
    #: (1.5 deg: a sole rocking on flat ground), and at most max_ground_step_m above or below the
    #: stance sole. Steps (not slopes) are not predicted: the touchdown rule meets them.
    ground_estimate_phase: float = 0.3
    slope_filter: float = 0.5
    slope_deadband_rad: float = 0.026
    max_ground_step_m: float = 0.08


@dataclass(frozen=True)
class TaskGains:
    RANGES = {"kp": NON_NEGATIVE, "kd": NON_NEGATIVE, "weight": NON_NEGATIVE}
    kp: float
    kd: float
    weight: float


@dataclass(frozen=True)
class QpConfig:
    RANGES = {
        "com_horizontal_weight": NON_NEGATIVE,
        "torque_regularization": NON_NEGATIVE,
        "force_regularization": NON_NEGATIVE,
        "internal_force_weight": NON_NEGATIVE,
        "qdd_regularization": NON_NEGATIVE,
        "friction_coefficient": POSITIVE,
        "cop_half_length_m": NON_NEGATIVE,
        "cop_half_width_m": NON_NEGATIVE,
        "cop_half_length_stand_m": NON_NEGATIVE,
        "cop_half_width_stand_m": NON_NEGATIVE,
        "yaw_moment_ratio": NON_NEGATIVE,
        "min_normal_force_n": NON_NEGATIVE,
        "contact_velocity_damping": NON_NEGATIVE,
        "eps_abs": POSITIVE,
        "max_iter": Range(ge=1),
        "preconditioner_iter": Range(ge=0),  # 0 = off
    }
    pelvis_orientation: TaskGains = TaskGains(50.0, 15.0, 10.0)
    com_height: TaskGains = TaskGains(100.0, 20.0, 100.0)
    com_horizontal_weight: float = 100.0  # LIP feedforward only while walking (sec. 3)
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
    cop_half_length_m: float = 0.02  # CoP box +/- 2 cm x +/- 1 cm (sec. 3)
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
class OutputGains:
    """Slotine-Li gains of one controlled output (passivity.py): reference velocity
    yd_r = yd_d - lam * e, damping force -kd * m * s with m the output's inertia at the stand pose.
    Closed loop (ideal): e'' + (lam + kd) e' + lam kd e = 0, i.e. the QP's PD kp = lam kd, kd = lam + kd."""

    RANGES = {"lam": NON_NEGATIVE, "kd": NON_NEGATIVE}
    lam: float  # 1/s
    kd: float  # 1/s (damping per unit of the output's inertia)


@dataclass(frozen=True)
class PassivityConfig:
    """The passivity-based whole-body law (passivity.py, docs/PASSIVITY.md). Gains match the QP's PD
    gains through kp = lam kd, kd_pd = lam + kd (QpConfig in comments)."""

    RANGES = {
        "ankle_velocity_gain": NON_NEGATIVE,  # 0 = a passive ankle
        "cop_half_length_m": NON_NEGATIVE,
        "cop_half_width_m": NON_NEGATIVE,
        "yaw_moment_ratio": NON_NEGATIVE,
        "friction_coefficient": POSITIVE,
        "pelvis_soft_weight": POSITIVE,  # inverted (passivity.py)
        "contact_velocity_damping": NON_NEGATIVE,
        "swing_end_height_m": _END_HEIGHT,
        "qp_fallback_saturated_joints": Range(ge=0),  # 0 = off
        "moment_weight": POSITIVE,  # inverted (passivity.py)
    }

    pelvis_orientation: OutputGains = OutputGains(5.0, 10.0)  # QP 50 / 15
    com_height: OutputGains = OutputGains(10.0, 10.0)  # QP 100 / 20
    com_stand: OutputGains = OutputGains(3.55, 8.45)  # QP 30 / 12 (standing CoM xy)
    swing_position: OutputGains = OutputGains(25.0, 25.0)  # QP 625 / 50
    swing_orientation: OutputGains = OutputGains(50.0, 50.0)  # QP 2500 / 100
    arm_posture: OutputGains = OutputGains(5.0, 5.0)  # QP 25 / 10
    #: ankle actuation (docs/PASSIVITY.md): the CoM's horizontal acceleration while walking is the LIP's
    #: plus (g/H) kv (v_des - v) along the heading (kv in s); the stance ankle torques that needs are
    #: held inside the CoP box below
    #: 0.2 s and +/-8 cm: with 0 (a passive ankle, pure ALIP) or +/-2 cm, 150 N sagittal pushes fell
    #: (the recovery step came up short and early, and the next one crossed the legs)
    ankle_velocity_gain: float = 0.2
    cop_half_length_m: float = 0.08  # the sole is 0.235 m long: +/-8 cm about its centre
    cop_half_width_m: float = 0.02
    yaw_moment_ratio: float = 0.02  # |Mz| <= ratio * Fz on the stance sole
    friction_coefficient: float = 0.6  # |f_x|, |f_y| <= mu f_z on the stance sole (the QP's)
    #: cost of the pelvis's acceleration change against the CoM's when a contact limit is met
    pelvis_soft_weight: float = 100.0
    #: contact rows: J qdd_r + Jdot v = -k J v (drift-free constraint, like the QP's)
    contact_velocity_damping: float = 20.0
    #: swing end height (SwingConfig.end_height_m) under this law. The QP lags ~5 mm above its swing
    #: reference at touchdown, so it aims 2 mm below the ground to land at s = 1; this law tracks
    #: within ~1 mm, and aiming 2 mm below landed at s = 0.96: early touchdowns widened the lateral
    #: orbit from +/-0.20 to +/-0.25 m at W = 0.4. Aiming at the ground lands at s = 1.00.
    swing_end_height_m: float = 0.0
    #: a tick on which this many joints other than the ankles hit their torque limit is solved again
    #: by the QP (which trades the tasks against the limits inside its solve; the closed form can only
    #: clip). 0 = off. Live demos fell after a step on which up to 13 of 20 joints saturated. The
    #: ankles are left out: their clipped torque is the sole's CoP limit at work; counting them re-solved
    #: 28 % of live ticks (a QP each) in a 2-minute soak, mostly on ankle-only saturation.
    qp_fallback_saturated_joints: int = 3
    #: double support: the wrench split minimises sum f^2 + moment_weight * m^2 (standing.py's rule)
    moment_weight: float = 10.0


@dataclass(frozen=True)
class EstimatorConfig:
    """Base state from IMU + encoders + leg kinematics (estimator.py, docs/WALKING.md sec. 7):
    what the controller reads instead of the simulator's ground truth when ``enabled``."""

    RANGES = {
        "imu_delay_s": NON_NEGATIVE,
        "orientation_gain": Range(gt=0, le=1),  # 0 would never look at the IMU's orientation
        "accel_noise_mps2": POSITIVE,
        "kinematic_noise_mps": POSITIVE,
        "settle_noise_scale": Range(ge=1),
        "settle_velocity_mps": POSITIVE,
        "settle_ticks": Range(ge=1),
        "settle_smoothing": Range(gt=0, le=1),
        "settle_max_s": POSITIVE,
        "outlier_velocity_mps": POSITIVE,
        "handover_s": NON_NEGATIVE,
        "position_gain": FRACTION,
        "reinit_after_s": POSITIVE,
        "max_bad_imu_ticks": Range(ge=0),
        "ground_z_m": ANY,
        "ground_snap_m": NON_NEGATIVE,  # 0 = off
        "start_settle_s": NON_NEGATIVE,
    }
    enabled: bool = True
    #: the IMU sample describes the state this long ago (the sim's sensors: one 1 ms physics step);
    #: the orientation is carried forward over it with the gyro
    imu_delay_s: float = 0.001
    #: per tick, how far the gyro-propagated orientation moves towards the IMU's (1 = the IMU's as is)
    orientation_gain: float = 0.02
    #: Kalman filter on the base velocity, one per world axis: accelerometer error (per 1 ms sample)
    #: and leg-kinematics velocity error (per tick, a settled stance sole)
    accel_noise_mps2: float = 0.3
    kinematic_noise_mps: float = 0.1
    #: a sole that just landed bounces and slides for ~30 ms: its velocity counts this much less
    #: (variance x) until it is settled, i.e. its smoothed disagreement with the prediction stays
    #: below settle_velocity_mps for settle_ticks ticks; only settled soles anchor the position
    settle_noise_scale: float = 100.0
    settle_velocity_mps: float = 0.05
    settle_ticks: int = 5
    settle_smoothing: float = 0.3
    #: ... or at the latest this long after landing (the disagreement may be the filter's own error)
    settle_max_s: float = 0.06
    #: a settled sole whose velocity disagrees by more than this is slipping or in the air: ignored
    outlier_velocity_mps: float = 0.5
    #: the old stance sole keeps anchoring this long after a switch (it is still loaded ~10 ms)
    handover_s: float = 0.01
    #: per tick, how far the velocity-integrated position moves towards leg odometry (1 = odometry only)
    position_gain: float = 0.05
    #: no leg measurement accepted for this long: restart the velocity from the kinematics (counted)
    reinit_after_s: float = 0.2
    #: consecutive bad IMU samples (non-finite, not a unit quaternion) before ``healthy`` is False
    max_bad_imu_ticks: int = 20
    #: sole height at start (the robot starts standing on the ground at this height)
    ground_z_m: float = 0.0
    #: a sole that settles within this height of the last foothold's level is put on that level.
    #: Leg odometry alone lowers the estimate ~0.25 mm a step on the sim's soft contact (a sole
    #: sinks deeper just after landing than it does when it lifts), 4 cm in a 1-minute walk, and the
    #: controller holds the CoM height in world z; a larger difference is a step and the new level
    ground_snap_m: float = 0.005
    #: standing after a (re)start, the soles' latched positions follow the base this long, while
    #: the orientation (orientation_gain: a 50 ms time constant) averages the IMU's noise out
    start_settle_s: float = 0.3


CONTROLLERS = ("passivity", "qp")


@dataclass(frozen=True)
class JointLimitConfig:
    """The controller's actuator limits beyond the stall torque (joint_limits.py)."""

    RANGES = {
        "motor_corner_fraction": Range(ge=0.0, lt=1.0),
        "braking_from_fraction": POSITIVE,
        "braking_gain_nms_per_radps": NON_NEGATIVE,
    }
    enabled: bool = True
    #: clip commands to the motors' torque-speed envelope (the datasheet curve the sim's hardware
    #: model applies: full torque to the corner speed, then linear to zero at the no-load speed)
    torque_speed: bool = True
    motor_corner_fraction: float = 0.5
    #: brake a joint turning faster than this fraction of its no-load speed, with this gain
    braking_from_fraction: float = 0.9
    braking_gain_nms_per_radps: float = 30.0


@dataclass(frozen=True)
class WalkingConfig:
    RANGES = {"control_dt_s": POSITIVE}
    #: the whole-body law: "passivity" (closed form, passivity.py) or "qp" (TSID-style QP, wbc_qp.py).
    #: Both pass the walking suite; the passivity law costs 0.42x the QP's CPU per tick, and with the
    #: QP the whole stack overloads this machine kind: the recorder fell behind and the soak and
    #: recorder-kill tests failed. In live demos the QP did not fall (0 of 14); the passivity law fell
    #: in 3 of 19 in session 4 and, with the turn envelope and the body-joint fallback rule, in 1 of 26
    #: in session 5 (robot_model/STATUS.md).
    controller: str = "passivity"
    control_dt_s: float = 0.001
    gait: GaitConfig = field(default_factory=GaitConfig)
    alip: AlipConfig = field(default_factory=AlipConfig)
    speed_loop: SpeedLoopConfig = field(default_factory=SpeedLoopConfig)
    swing: SwingConfig = field(default_factory=SwingConfig)
    qp: QpConfig = field(default_factory=QpConfig)
    passivity: PassivityConfig = field(default_factory=PassivityConfig)
    #: base state estimation from IMU and leg kinematics instead of ground truth (estimator.py)
    estimator: EstimatorConfig = field(default_factory=EstimatorConfig)
    joint_limits: JointLimitConfig = field(default_factory=JointLimitConfig)

    def validate(self) -> None:
        if self.controller not in CONTROLLERS:
            raise ValueError(f"walking.controller: expected one of {', '.join(CONTROLLERS)}, got {self.controller!r}")
        mode = self.gait.touchdown.mode
        if mode not in TOUCHDOWN_MODES:
            raise ValueError(f"walking.gait.touchdown.mode: expected one of {', '.join(TOUCHDOWN_MODES)}, got {mode!r}")
        a = self.alip
        if not a.turn_full_below_mps < a.turn_max_speed_mps:
            raise ValueError(
                f"walking.alip.turn_full_below_mps: must be < walking.alip.turn_max_speed_mps "
                f"({a.turn_max_speed_mps}), got {a.turn_full_below_mps}"
            )


@dataclass(frozen=True)
class WbcServiceSettings:
    RANGES = {
        "gait_status_rate_hz": POSITIVE,  # a rate of 0 divided by zero at start-up
        "step_command_timeout_s": POSITIVE,
        "budget_us": POSITIVE,
        "stop_forward_min_mps": NON_NEGATIVE,
        "max_state_age_s": NON_NEGATIVE,  # 0 = off
        "rt_stand_after_s": NON_NEGATIVE,
    }
    #: and at every touchdown. 25 Hz: the MPC re-plans at 10 Hz and at touchdowns; every message
    #: costs its four subscribers ~0.15 ms of CPU each on this machine kind
    gait_status_rate_hz: float = 25.0
    step_command_timeout_s: float = 1.0
    budget_us: float = 600.0  # per-tick compute budget counted as a miss when exceeded
    stop_forward_min_mps: float = 0.05  # STOP commands are forwarded while the MPC plans faster than this
    # Real time only (--realtime): a state older than this when its callback starts is skipped
    # (counted): after a stall (this VM's host deschedules a vCPU for 25-180 ms) Zenoh delivers the
    # backlog in order, and computing ~0.5 ms of control for each stale state, each answer too late
    # for its tick, stretched a 50 ms outage by another 25 ms of late commands. 0 = off (needed
    # when sim and WBC do not share CLOCK_MONOTONIC, i.e. run on different hosts).
    max_state_age_s: float = 0.002
    #: real time only: hold step commands back (the robot stops and stands) while too many states
    #: arrive stale (services/wbc/rt_guard.py)
    rt_guard: RtGuardConfig = RtGuardConfig()
    #: ... and stand this long after the guard trips (two steps in place, instead of the 2 s
    #: command timeout: single support is what a 20-50 ms torque outage knocks over)
    rt_stand_after_s: float = 0.7


@dataclass(frozen=True)
class WbcConfig:
    service: WbcServiceSettings = WbcServiceSettings()
    walking: WalkingConfig = WalkingConfig()
    #: state/robot in and cmd/joint out over the low-level link (shared/lowlevel.py) instead of Zenoh
    link: LinkConfig = LinkConfig()

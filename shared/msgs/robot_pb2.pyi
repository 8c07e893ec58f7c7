from shared.msgs import header_pb2 as _header_pb2
from google.protobuf.internal import containers as _containers
from google.protobuf.internal import enum_type_wrapper as _enum_type_wrapper
from google.protobuf import descriptor as _descriptor
from google.protobuf import message as _message
from collections.abc import Iterable as _Iterable, Mapping as _Mapping
from typing import ClassVar as _ClassVar, Optional as _Optional, Union as _Union

DESCRIPTOR: _descriptor.FileDescriptor

class Foot(int, metaclass=_enum_type_wrapper.EnumTypeWrapper):
    __slots__ = ()
    FOOT_NONE: _ClassVar[Foot]
    FOOT_LEFT: _ClassVar[Foot]
    FOOT_RIGHT: _ClassVar[Foot]
    FOOT_BOTH: _ClassVar[Foot]

class GaitMode(int, metaclass=_enum_type_wrapper.EnumTypeWrapper):
    __slots__ = ()
    GAIT_IDLE: _ClassVar[GaitMode]
    GAIT_STAND: _ClassVar[GaitMode]
    GAIT_WALK_IN_PLACE: _ClassVar[GaitMode]
    GAIT_WALK: _ClassVar[GaitMode]
    GAIT_STOPPING: _ClassVar[GaitMode]
    GAIT_NO_STATE: _ClassVar[GaitMode]
FOOT_NONE: Foot
FOOT_LEFT: Foot
FOOT_RIGHT: Foot
FOOT_BOTH: Foot
GAIT_IDLE: GaitMode
GAIT_STAND: GaitMode
GAIT_WALK_IN_PLACE: GaitMode
GAIT_WALK: GaitMode
GAIT_STOPPING: GaitMode
GAIT_NO_STATE: GaitMode

class RobotState(_message.Message):
    __slots__ = ("header", "joint_position_rad", "joint_velocity_radps", "joint_torque_nm", "imu_quat_wxyz", "imu_gyro_radps", "imu_angular_accel_radps2", "imu_linear_accel_mps2", "gt_base_position_m", "gt_base_quat_wxyz", "gt_base_linvel_world_mps", "gt_base_angvel_body_radps", "left_foot_force_n", "right_foot_force_n", "tick", "missed_commands", "damping_active")
    HEADER_FIELD_NUMBER: _ClassVar[int]
    JOINT_POSITION_RAD_FIELD_NUMBER: _ClassVar[int]
    JOINT_VELOCITY_RADPS_FIELD_NUMBER: _ClassVar[int]
    JOINT_TORQUE_NM_FIELD_NUMBER: _ClassVar[int]
    IMU_QUAT_WXYZ_FIELD_NUMBER: _ClassVar[int]
    IMU_GYRO_RADPS_FIELD_NUMBER: _ClassVar[int]
    IMU_ANGULAR_ACCEL_RADPS2_FIELD_NUMBER: _ClassVar[int]
    IMU_LINEAR_ACCEL_MPS2_FIELD_NUMBER: _ClassVar[int]
    GT_BASE_POSITION_M_FIELD_NUMBER: _ClassVar[int]
    GT_BASE_QUAT_WXYZ_FIELD_NUMBER: _ClassVar[int]
    GT_BASE_LINVEL_WORLD_MPS_FIELD_NUMBER: _ClassVar[int]
    GT_BASE_ANGVEL_BODY_RADPS_FIELD_NUMBER: _ClassVar[int]
    LEFT_FOOT_FORCE_N_FIELD_NUMBER: _ClassVar[int]
    RIGHT_FOOT_FORCE_N_FIELD_NUMBER: _ClassVar[int]
    TICK_FIELD_NUMBER: _ClassVar[int]
    MISSED_COMMANDS_FIELD_NUMBER: _ClassVar[int]
    DAMPING_ACTIVE_FIELD_NUMBER: _ClassVar[int]
    header: _header_pb2.Header
    joint_position_rad: _containers.RepeatedScalarFieldContainer[float]
    joint_velocity_radps: _containers.RepeatedScalarFieldContainer[float]
    joint_torque_nm: _containers.RepeatedScalarFieldContainer[float]
    imu_quat_wxyz: _containers.RepeatedScalarFieldContainer[float]
    imu_gyro_radps: _containers.RepeatedScalarFieldContainer[float]
    imu_angular_accel_radps2: _containers.RepeatedScalarFieldContainer[float]
    imu_linear_accel_mps2: _containers.RepeatedScalarFieldContainer[float]
    gt_base_position_m: _containers.RepeatedScalarFieldContainer[float]
    gt_base_quat_wxyz: _containers.RepeatedScalarFieldContainer[float]
    gt_base_linvel_world_mps: _containers.RepeatedScalarFieldContainer[float]
    gt_base_angvel_body_radps: _containers.RepeatedScalarFieldContainer[float]
    left_foot_force_n: _containers.RepeatedScalarFieldContainer[float]
    right_foot_force_n: _containers.RepeatedScalarFieldContainer[float]
    tick: int
    missed_commands: int
    damping_active: bool
    def __init__(self, header: _Optional[_Union[_header_pb2.Header, _Mapping]] = ..., joint_position_rad: _Optional[_Iterable[float]] = ..., joint_velocity_radps: _Optional[_Iterable[float]] = ..., joint_torque_nm: _Optional[_Iterable[float]] = ..., imu_quat_wxyz: _Optional[_Iterable[float]] = ..., imu_gyro_radps: _Optional[_Iterable[float]] = ..., imu_angular_accel_radps2: _Optional[_Iterable[float]] = ..., imu_linear_accel_mps2: _Optional[_Iterable[float]] = ..., gt_base_position_m: _Optional[_Iterable[float]] = ..., gt_base_quat_wxyz: _Optional[_Iterable[float]] = ..., gt_base_linvel_world_mps: _Optional[_Iterable[float]] = ..., gt_base_angvel_body_radps: _Optional[_Iterable[float]] = ..., left_foot_force_n: _Optional[_Iterable[float]] = ..., right_foot_force_n: _Optional[_Iterable[float]] = ..., tick: _Optional[int] = ..., missed_commands: _Optional[int] = ..., damping_active: _Optional[bool] = ...) -> None: ...

class JointCommand(_message.Message):
    __slots__ = ("header", "torque_nm", "for_tick", "gait_seq")
    HEADER_FIELD_NUMBER: _ClassVar[int]
    TORQUE_NM_FIELD_NUMBER: _ClassVar[int]
    FOR_TICK_FIELD_NUMBER: _ClassVar[int]
    GAIT_SEQ_FIELD_NUMBER: _ClassVar[int]
    header: _header_pb2.Header
    torque_nm: _containers.RepeatedScalarFieldContainer[float]
    for_tick: int
    gait_seq: int
    def __init__(self, header: _Optional[_Union[_header_pb2.Header, _Mapping]] = ..., torque_nm: _Optional[_Iterable[float]] = ..., for_tick: _Optional[int] = ..., gait_seq: _Optional[int] = ...) -> None: ...

class BasePose(_message.Message):
    __slots__ = ("header", "x_m", "y_m", "z_m", "yaw_rad", "vx_mps", "vy_mps", "yaw_rate_radps", "ground_truth")
    HEADER_FIELD_NUMBER: _ClassVar[int]
    X_M_FIELD_NUMBER: _ClassVar[int]
    Y_M_FIELD_NUMBER: _ClassVar[int]
    Z_M_FIELD_NUMBER: _ClassVar[int]
    YAW_RAD_FIELD_NUMBER: _ClassVar[int]
    VX_MPS_FIELD_NUMBER: _ClassVar[int]
    VY_MPS_FIELD_NUMBER: _ClassVar[int]
    YAW_RATE_RADPS_FIELD_NUMBER: _ClassVar[int]
    GROUND_TRUTH_FIELD_NUMBER: _ClassVar[int]
    header: _header_pb2.Header
    x_m: float
    y_m: float
    z_m: float
    yaw_rad: float
    vx_mps: float
    vy_mps: float
    yaw_rate_radps: float
    ground_truth: bool
    def __init__(self, header: _Optional[_Union[_header_pb2.Header, _Mapping]] = ..., x_m: _Optional[float] = ..., y_m: _Optional[float] = ..., z_m: _Optional[float] = ..., yaw_rad: _Optional[float] = ..., vx_mps: _Optional[float] = ..., vy_mps: _Optional[float] = ..., yaw_rate_radps: _Optional[float] = ..., ground_truth: _Optional[bool] = ...) -> None: ...

class GaitStatus(_message.Message):
    __slots__ = ("header", "mode", "stance_foot", "phase", "step_index", "stance_foot_position_m", "swing_foot_target_m", "com_position_m", "com_velocity_mps", "heading_rad", "commanded_velocity_mps", "commanded_heading_change_rad", "torque_saturation", "compute_time_us")
    HEADER_FIELD_NUMBER: _ClassVar[int]
    MODE_FIELD_NUMBER: _ClassVar[int]
    STANCE_FOOT_FIELD_NUMBER: _ClassVar[int]
    PHASE_FIELD_NUMBER: _ClassVar[int]
    STEP_INDEX_FIELD_NUMBER: _ClassVar[int]
    STANCE_FOOT_POSITION_M_FIELD_NUMBER: _ClassVar[int]
    SWING_FOOT_TARGET_M_FIELD_NUMBER: _ClassVar[int]
    COM_POSITION_M_FIELD_NUMBER: _ClassVar[int]
    COM_VELOCITY_MPS_FIELD_NUMBER: _ClassVar[int]
    HEADING_RAD_FIELD_NUMBER: _ClassVar[int]
    COMMANDED_VELOCITY_MPS_FIELD_NUMBER: _ClassVar[int]
    COMMANDED_HEADING_CHANGE_RAD_FIELD_NUMBER: _ClassVar[int]
    TORQUE_SATURATION_FIELD_NUMBER: _ClassVar[int]
    COMPUTE_TIME_US_FIELD_NUMBER: _ClassVar[int]
    header: _header_pb2.Header
    mode: GaitMode
    stance_foot: Foot
    phase: float
    step_index: int
    stance_foot_position_m: _containers.RepeatedScalarFieldContainer[float]
    swing_foot_target_m: _containers.RepeatedScalarFieldContainer[float]
    com_position_m: _containers.RepeatedScalarFieldContainer[float]
    com_velocity_mps: _containers.RepeatedScalarFieldContainer[float]
    heading_rad: float
    commanded_velocity_mps: float
    commanded_heading_change_rad: float
    torque_saturation: float
    compute_time_us: float
    def __init__(self, header: _Optional[_Union[_header_pb2.Header, _Mapping]] = ..., mode: _Optional[_Union[GaitMode, str]] = ..., stance_foot: _Optional[_Union[Foot, str]] = ..., phase: _Optional[float] = ..., step_index: _Optional[int] = ..., stance_foot_position_m: _Optional[_Iterable[float]] = ..., swing_foot_target_m: _Optional[_Iterable[float]] = ..., com_position_m: _Optional[_Iterable[float]] = ..., com_velocity_mps: _Optional[_Iterable[float]] = ..., heading_rad: _Optional[float] = ..., commanded_velocity_mps: _Optional[float] = ..., commanded_heading_change_rad: _Optional[float] = ..., torque_saturation: _Optional[float] = ..., compute_time_us: _Optional[float] = ...) -> None: ...

"""Typed messages of the stack (protobuf) and a registry by full type name.

Every message of ours has ``Header header = 1``. Foxglove's well-known schemas
(SceneUpdate, FrameTransforms, ...) are registered too so the recorder and the
replay can resolve any schema seen on the bus.
"""

from __future__ import annotations

from foxglove_schemas_protobuf.FrameTransforms_pb2 import FrameTransforms
from foxglove_schemas_protobuf.SceneUpdate_pb2 import SceneUpdate
from google.protobuf.message import Message

from shared.msgs.crowd_pb2 import CrowdState
from shared.msgs.header_pb2 import Header
from shared.msgs.lockstep_pb2 import LockstepDone, LockstepJoin, LockstepMark, LockstepTick
from shared.msgs.plan_pb2 import Goal, Path, PathSample, StepCommand, StepMode
from shared.msgs.robot_pb2 import BasePose, Foot, GaitMode, GaitStatus, JointCommand, RobotState
from shared.msgs.system_pb2 import (
    Batch,
    Clock,
    Counter,
    Diagnostics,
    Event,
    EventType,
    Heartbeat,
    Latency,
    LinkOffer,
    LoopStats,
)

MESSAGE_TYPES: dict[str, type[Message]] = {
    cls.DESCRIPTOR.full_name: cls
    for cls in (
        RobotState,
        JointCommand,
        BasePose,
        GaitStatus,
        CrowdState,
        Goal,
        Path,
        StepCommand,
        Diagnostics,
        Event,
        Heartbeat,
        Clock,
        LinkOffer,
        Batch,
        LockstepTick,
        LockstepDone,
        LockstepJoin,
        SceneUpdate,
        FrameTransforms,
    )
}


def message_type(full_name: str) -> type[Message]:
    """Class for a schema name such as ``digitnav.RobotState``; KeyError if unknown."""
    return MESSAGE_TYPES[full_name]


def crowd_is_consistent(c: CrowdState) -> bool:
    """Every per-pedestrian field has one entry per pedestrian (``radius_m`` may be empty: the
    default radius). The one shape rule every CrowdState consumer applies."""
    n = len(c.id)
    return (
        len(c.x_m) == n and len(c.y_m) == n and len(c.vx_mps) == n and len(c.vy_mps) == n and len(c.radius_m) in (0, n)
    )


def has_header(cls: type[Message]) -> bool:
    field = cls.DESCRIPTOR.fields_by_number.get(1)
    return field is not None and field.message_type is not None and field.message_type.full_name == "digitnav.Header"


__all__ = [
    "MESSAGE_TYPES",
    "BasePose",
    "Batch",
    "Clock",
    "Counter",
    "crowd_is_consistent",
    "CrowdState",
    "Diagnostics",
    "Event",
    "EventType",
    "Foot",
    "FrameTransforms",
    "GaitMode",
    "GaitStatus",
    "Goal",
    "Header",
    "Heartbeat",
    "JointCommand",
    "Latency",
    "LinkOffer",
    "LockstepDone",
    "LockstepJoin",
    "LockstepMark",
    "LockstepTick",
    "LoopStats",
    "Path",
    "PathSample",
    "RobotState",
    "SceneUpdate",
    "StepCommand",
    "StepMode",
    "has_header",
    "message_type",
]

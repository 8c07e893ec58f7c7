"""Size bounds of every repeated field and string of our messages, enforced on receive.

Protobuf itself bounds nothing: a StepCommand with 10**6 horizon points decodes happily, then
costs every consumer time and memory. Each entry is ``field: (min, max)`` elements (characters
for strings, bytes for ``bytes``). An exact length is a shape invariant: a JointCommand has one
torque per joint, whatever else it claims. The transport's Intake drops a message outside its
bounds as ``oversize`` (or ``bad_shape`` below a minimum) before any service sees it. A test
(tests/shared/test_msgs.py) checks that every repeated field and string of every digitnav type
has an entry here, so a new field cannot go unbounded.
"""

from __future__ import annotations

import operator
from collections.abc import Callable
from operator import attrgetter

from google.protobuf.descriptor import Descriptor, FieldDescriptor
from google.protobuf.message import Message

NUM_JOINTS = 20  # robot_model.NUM_JOINTS (tests/shared/test_msgs.py checks they agree)
MAX_PEOPLE = 1024  # pedestrians in one crowd message (ETH/UCY's busiest frame has < 100)
MAX_HORIZON = 64  # planner waypoints / MPC horizon points (8 and 9 in use)
MAX_SAMPLES = 256  # planner candidate paths in one Path (20-23 in use: samples, mode, arrival)
MAX_PORTS = 32  # inputs or outputs of one service (lockstep marks)
NAME = (0, 64)  # service names, sources, schema-like identifiers
TEXT = (0, 1024)  # human-readable text
JOINTS = (NUM_JOINTS, NUM_JOINTS)
VEC3 = (3, 3)
QUAT = (4, 4)
OPT_VEC3 = (0, 3)  # filled by some publishers only

BOUNDS: dict[str, dict[str, tuple[int, int]]] = {
    "digitnav.Header": {"source": NAME},
    "digitnav.RobotState": {
        "joint_position_rad": JOINTS,
        "joint_velocity_radps": JOINTS,
        "joint_torque_nm": (0, NUM_JOINTS),
        "imu_quat_wxyz": (0, 4),
        "imu_gyro_radps": OPT_VEC3,
        "imu_angular_accel_radps2": OPT_VEC3,
        "imu_linear_accel_mps2": OPT_VEC3,
        "gt_base_position_m": VEC3,
        "gt_base_quat_wxyz": QUAT,
        "gt_base_linvel_world_mps": VEC3,
        "gt_base_angvel_body_radps": VEC3,
        "left_foot_force_n": VEC3,
        "right_foot_force_n": VEC3,
    },
    "digitnav.JointCommand": {"torque_nm": JOINTS},
    "digitnav.GaitStatus": {
        "stance_foot_position_m": OPT_VEC3,
        "swing_foot_target_m": OPT_VEC3,
        "com_position_m": OPT_VEC3,
        "com_velocity_mps": OPT_VEC3,
    },
    "digitnav.CrowdState": {
        "id": (0, MAX_PEOPLE),
        "x_m": (0, MAX_PEOPLE),
        "y_m": (0, MAX_PEOPLE),
        "vx_mps": (0, MAX_PEOPLE),
        "vy_mps": (0, MAX_PEOPLE),
        "radius_m": (0, MAX_PEOPLE),
        "scenario": NAME,
    },
    "digitnav.PathSample": {"x_m": (0, MAX_HORIZON), "y_m": (0, MAX_HORIZON)},
    "digitnav.Path": {
        "x_m": (0, MAX_HORIZON),
        "y_m": (0, MAX_HORIZON),
        "samples": (0, MAX_SAMPLES),
        "model": (0, 256),
    },
    "digitnav.StepCommand": {
        "horizon_x_m": (0, MAX_HORIZON),
        "horizon_y_m": (0, MAX_HORIZON),
        "horizon_heading_rad": (0, MAX_HORIZON),
        "horizon_velocity_mps": (0, MAX_HORIZON),
    },
    "digitnav.Counter": {"name": (0, 256)},
    "digitnav.Latency": {"name": NAME},
    "digitnav.Diagnostics": {"service": NAME, "state": NAME, "counters": (0, 4096), "latencies": (0, 64)},
    "digitnav.Event": {"text": TEXT},
    "digitnav.Heartbeat": {"service": NAME},
    "digitnav.LinkOffer": {"address": NAME},
    "digitnav.Batch": {"items": (0, 1000), "stamp_ns": (0, 1000)},
    "digitnav.LockstepMark": {"topic": NAME, "source": NAME},
    "digitnav.LockstepTick": {"inputs": (0, MAX_PORTS)},
    "digitnav.LockstepDone": {"outputs": (0, MAX_PORTS), "error": TEXT},
    "digitnav.LockstepJoin": {
        "participant": NAME,
        "trigger": NAME,
        "inputs": (0, MAX_PORTS),
        "outputs": (0, MAX_PORTS),
    },
}


def minimal_message(cls: type[Message]) -> Message:
    """The smallest message of ``cls`` within its bounds: zeros at every minimum length (a
    RobotState gets its 20 joints, vectors and quaternion, all 0). Tests and tools start here."""
    msg = cls()
    for name, (lo, _hi) in BOUNDS.get(cls.DESCRIPTOR.full_name, {}).items():
        if lo:
            getattr(msg, name).extend([0.0] * lo)
    return msg


def _is_sized(f: FieldDescriptor) -> bool:
    repeated = f.is_repeated if hasattr(f, "is_repeated") else f.label == FieldDescriptor.LABEL_REPEATED
    return repeated or f.type in (FieldDescriptor.TYPE_STRING, FieldDescriptor.TYPE_BYTES)


def unbounded_fields(descriptor: Descriptor) -> list[str]:
    """Sized fields (repeated, string, bytes) of a type, nested types included, without a bound."""
    out: list[str] = []
    bounds = BOUNDS.get(descriptor.full_name, {})
    for f in descriptor.fields:
        if _is_sized(f) and f.name not in bounds:
            out.append(f"{descriptor.full_name}.{f.name}")
        if f.type == FieldDescriptor.TYPE_MESSAGE and f.message_type.full_name.startswith("digitnav."):
            out.extend(unbounded_fields(f.message_type))
    return sorted(set(out))


def _bounded_paths(descriptor: Descriptor, prefix: str = "") -> tuple[list[tuple[str, int, int]], list]:
    """(dotted field, min, max) for this type and its singular nested types, flattened; and
    (field, checker) for repeated nested types (checked per element)."""
    flat: list[tuple[str, int, int]] = []
    per_item: list = []
    bounds = BOUNDS.get(descriptor.full_name, {})
    for f in descriptor.fields:
        name = prefix + f.name
        if f.name in bounds:
            flat.append((name, *bounds[f.name]))
        if f.type == FieldDescriptor.TYPE_MESSAGE and f.message_type.full_name in BOUNDS:
            repeated = f.is_repeated if hasattr(f, "is_repeated") else f.label == FieldDescriptor.LABEL_REPEATED
            if repeated:
                per_item.append((attrgetter(name), bounds_checker(f.message_type)))
            else:
                sub_flat, sub_items = _bounded_paths(f.message_type, name + ".")
                flat.extend(sub_flat)
                per_item.extend(sub_items)
    return flat, per_item


def bounds_checker(descriptor: Descriptor) -> Callable[[Message], str]:
    """A check returning "" for a message within its bounds, else the first violated field
    (``field<min`` / ``field>max``), nested messages included.

    Runs on every received message (1 kHz on the control pair): all lengths are fetched with one
    ``attrgetter`` and compared in C (``map``/``any``); only a violation takes the slow path that
    names the field."""
    flat, per_item = _bounded_paths(descriptor)
    if not flat and not per_item:
        return lambda _msg: ""
    names = [n for n, _, _ in flat]
    get = attrgetter(*names) if len(names) > 1 else (lambda m, g=attrgetter(names[0]): (g(m),)) if names else None
    los = tuple(lo for _, lo, _ in flat)
    his = tuple(hi for _, _, hi in flat)
    gt, lt = operator.gt, operator.lt

    def check(msg: Message) -> str:
        if get is not None:
            lens = list(map(len, get(msg)))
            if any(map(gt, lens, his)) or any(map(lt, lens, los)):
                for name, n, lo, hi in zip(names, lens, los, his, strict=True):
                    if n > hi:
                        return f"{name.rsplit('.', 1)[-1]}>{hi}"
                    if n < lo:
                        return f"{name.rsplit('.', 1)[-1]}<{lo}"
        for get_items, sub in per_item:
            for m in get_items(msg):
                bad = sub(m)
                if bad:
                    return bad
        return ""

    return check

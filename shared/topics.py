"""Every topic of the stack: key (below the robot namespace), type and QoS.

One place, so a publisher and its subscribers can never disagree on a type.
Keys are relative: ``Bus`` prefixes the namespace (``digit/`` by default).

QoS choice (see QoS in shared/transport.py):
- CONTROL (robot state, joint command): highest priority, express (no
  batching), congestion DROP: a late control message is worthless and must
  never block the 1 kHz loop; a drop shows up as a sequence gap.
- PLAN (path, step command, goal): high priority, express, BLOCK: rare and
  must arrive.
- TELEMETRY (crowd, gait, pose, diagnostics, viz): default priority, batched,
  BLOCK so the recorder sees everything.
- EVENTS: low-latency but non-critical, BLOCK.
- HEALTH (heartbeats): high priority, express, DROP: never blocks on a stopped peer.
"""

from __future__ import annotations

import dataclasses

from google.protobuf.message import Message

from shared import msgs
from shared.transport_qos import QoS


@dataclasses.dataclass(frozen=True)
class Topic:
    key: str
    msg_type: type[Message]
    qos: QoS

    @property
    def schema(self) -> str:
        return self.msg_type.DESCRIPTOR.full_name


ROBOT_STATE = Topic("state/robot", msgs.RobotState, QoS.CONTROL)
JOINT_COMMAND = Topic("cmd/joint", msgs.JointCommand, QoS.CONTROL)
BASE_POSE = Topic("state/pose", msgs.BasePose, QoS.TELEMETRY)
CROWD = Topic("crowd/state", msgs.CrowdState, QoS.TELEMETRY)
GAIT = Topic("gait/status", msgs.GaitStatus, QoS.TELEMETRY)
GOAL = Topic("plan/goal", msgs.Goal, QoS.PLAN)
PATH = Topic("plan/path", msgs.Path, QoS.PLAN)
STEP_COMMAND = Topic("plan/step", msgs.StepCommand, QoS.PLAN)
CLOCK = Topic("clock", msgs.Clock, QoS.TELEMETRY)
SCENE = Topic("viz/scene", msgs.SceneUpdate, QoS.TELEMETRY)  # sim: crowd, robot, goal
PLAN_SCENE = Topic("viz/plan", msgs.SceneUpdate, QoS.TELEMETRY)  # viz: path, samples, horizon, footsteps
TRANSFORMS = Topic("viz/tf", msgs.FrameTransforms, QoS.TELEMETRY)


def diagnostics(service: str) -> Topic:
    return Topic(f"diag/{service}", msgs.Diagnostics, QoS.TELEMETRY)


def events(service: str) -> Topic:
    return Topic(f"events/{service}", msgs.Event, QoS.EVENTS)


def heartbeat(service: str) -> Topic:
    return Topic(f"health/{service}", msgs.Heartbeat, QoS.HEALTH)


def link_offer(service: str) -> Topic:
    """Where ``service``'s end of the low-level link receives (shared/lowlevel.py)."""
    return Topic(f"link/{service}", msgs.LinkOffer, QoS.PLAN)


LOCKSTEP_PREFIX = "lockstep/"


def lockstep_tick(service: str) -> Topic:
    """Sim -> participant: decide for this tick on these inputs (shared/lockstep.py)."""
    return Topic(f"{LOCKSTEP_PREFIX}tick/{service}", msgs.LockstepTick, QoS.PLAN)


def lockstep_done(service: str) -> Topic:
    """Participant -> sim: the decision for a tick is out, and what it published."""
    return Topic(f"{LOCKSTEP_PREFIX}done/{service}", msgs.LockstepDone, QoS.PLAN)


def lockstep_join(service: str) -> Topic:
    """Participant -> sim, until its first tick: its schedule and ports."""
    return Topic(f"{LOCKSTEP_PREFIX}join/{service}", msgs.LockstepJoin, QoS.PLAN)


BATCH_PREFIX = "batch/"


def batch_of(topic: Topic) -> Topic:
    """The recorder's copy of a topic carried by the low-level link: its messages in batches.
    BLOCK: the recorder must get every batch (they are put from a sender thread, never the loop)."""
    return Topic(f"{BATCH_PREFIX}{topic.key}", msgs.Batch, QoS.TELEMETRY)


def batched_topic(relative_key: str) -> Topic | None:
    """The fixed topic whose batches travel on ``relative_key`` (``batch/state/robot``), else None."""
    if not relative_key.startswith(BATCH_PREFIX):
        return None
    return _BY_KEY.get(relative_key[len(BATCH_PREFIX) :])


# the module's fixed topics by key (the constants above; per-service families are functions)
_BY_KEY = {t.key: t for t in list(globals().values()) if isinstance(t, Topic)}
_PER_SERVICE = {"diag": diagnostics, "events": events, "health": heartbeat, "link": link_offer}
_LOCKSTEP = {"tick": lockstep_tick, "done": lockstep_done, "join": lockstep_join}


def registered(relative_key: str) -> Topic | None:
    """The fixed topic (a constant of this module) with this relative key, None if there is none."""
    return _BY_KEY.get(relative_key)


def topic_of(relative_key: str) -> Topic | None:
    """The Topic of a relative key (``state/robot``, ``diag/sim``, ...), None if unknown."""
    t = _BY_KEY.get(relative_key)
    if t is not None:
        return t
    inner = batched_topic(relative_key)
    if inner is not None:
        return batch_of(inner)
    head, _, svc = relative_key.partition("/")
    if head == "lockstep":
        head, _, svc = svc.partition("/")
        make = _LOCKSTEP.get(head)
        return make(svc) if make is not None and svc and "/" not in svc else None
    make = _PER_SERVICE.get(head)
    return make(svc) if make is not None and svc and "/" not in svc else None


def liveliness_key(service: str) -> str:
    """Relative key of a service's liveliness token."""
    return f"alive/{service}"

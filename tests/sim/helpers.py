"""Helpers for the sim tests: a deterministic responder and a service running in a thread."""

from __future__ import annotations

import contextlib
import threading
from collections.abc import Iterator

import numpy as np

import robot_model as rm
from services.sim.config import SimConfig
from services.sim.service import SimService
from shared import msgs, topics
from shared.config import from_dict
from shared.lockstep import Schedule, join_message
from shared.transport import Bus
from tests.conftest import wait_for as _wait_for

STAND_Q = np.asarray(rm.STAND_JOINT_Q)
KP, KD = 1000.0, 20.0  # stiff joint PD: holds the stand without a balance controller


def stand_pd(q: np.ndarray, dq: np.ndarray) -> np.ndarray:
    return KP * (STAND_Q - q) - KD * dq


#: The ideal sim (robot_model/hardware.py all off): these tests check exact torques and states.
HARDWARE_OFF = {
    "friction": {"enabled": False},
    "torque_speed": {"enabled": False},
    "latency_ms": 0.0,
    "noise": {"enabled": False},
}


def sim_config(**tables) -> SimConfig:
    """SimConfig from nested dicts, validated like a TOML file; hardware model off unless given;
    in lockstep the controller is the only participant unless given."""
    tables.setdefault("hardware", HARDWARE_OFF)
    if tables.get("mode") == "lockstep":
        tables["lockstep"] = {"participants": ["wbc"], **tables.get("lockstep", {})}
    return from_dict(tables, SimConfig, "test")


def state_content(msg: msgs.RobotState) -> bytes:
    """The deterministic part of a state message: everything but the header."""
    copy = msgs.RobotState()
    copy.CopyFrom(msg)
    copy.ClearField("header")
    return copy.SerializeToString()


class LockstepJoin:
    """Joins the sim's lockstep as its every-tick controller ("wbc", the bus's name) until the
    first state arrives, as the WBC service does (shared/lockstep.py)."""

    def __init__(self, bus: Bus) -> None:
        self.first_state = threading.Event()
        join = join_message(
            bus.name, Schedule(1, 0, 1), topics.ROBOT_STATE.key, [topics.ROBOT_STATE.key], [topics.JOINT_COMMAND.key]
        )
        pub = bus.publisher(topics.lockstep_join(bus.name))
        bus.subscribe(topics.ROBOT_STATE, lambda _m: self.first_state.set())

        def repeat() -> None:
            while not self.first_state.wait(0.1):
                try:
                    pub.publish(join)
                except Exception:  # the bus closed: the test is over
                    return

        threading.Thread(target=repeat, daemon=True).start()


class PdResponder:
    """Answers every RobotState at once with the stand PD torques (for_tick = state tick); joins
    lockstep as the WBC."""

    def __init__(self, bus: Bus, keep_content: bool = True) -> None:
        self.join = LockstepJoin(bus)
        self.bus = bus
        self.pub = bus.publisher(topics.JOINT_COMMAND)
        self.cmd = msgs.JointCommand()
        self.contents: dict[int, bytes] = {}
        self.states: list[msgs.RobotState] = []
        self.keep_content = keep_content
        self.enabled = True
        bus.subscribe(topics.ROBOT_STATE, self._on_state)

    def _on_state(self, state: msgs.RobotState) -> None:
        if self.keep_content and state.tick not in self.contents:
            self.contents[state.tick] = state_content(state)
        self.states.append(state)
        if not self.enabled:
            return
        tau = stand_pd(np.asarray(state.joint_position_rad), np.asarray(state.joint_velocity_radps))
        self.cmd.torque_nm[:] = tau.tolist()
        self.cmd.for_tick = state.tick
        self.pub.publish(self.cmd, cause=state.header)


@contextlib.contextmanager
def running_service(bus: Bus, config: SimConfig) -> Iterator[SimService]:
    """SimService.run() in a thread; stopped and joined on exit."""
    svc = SimService(bus, config)
    thread = threading.Thread(target=svc.run, kwargs={"install_signals": False}, daemon=True)
    thread.start()
    try:
        yield svc
    finally:
        svc.stop()
        thread.join(timeout=10.0)
        assert not thread.is_alive(), "sim service thread did not stop"


def wait_for(predicate, timeout_s: float, poll_s: float = 0.01) -> bool:
    """``tests.conftest.wait_for`` with the timeout required (the sim tests' signature)."""
    return _wait_for(predicate, timeout_s, poll_s)

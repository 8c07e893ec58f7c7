"""Deterministic lockstep: the sim is the clock and the scheduler of every service that shapes an
episode, so the same episode gives the same log whatever the load (docs/ARCHITECTURE.md "Lockstep").

The model is Drake's discrete updates at declared periods and CARLA's synchronous mode:

- Each participant declares a ``Schedule`` in its ``Ports``: due every ``period_ticks`` ticks at
  ``phase_ticks`` (the planner, the goal, viz), or on each message of its trigger topic
  (``period_ticks = 0``: the MPC on each gait status), and a ``latency_ticks``: what it decides
  at tick k takes effect at tick k + latency. The default latencies are the services' measured
  real-time answer times, so lockstep models the deployed delays instead of zero delay.
- When a participant is due at tick k the sim sends it a ``LockstepTick`` naming, for each of its
  inputs, the one message in force at k (publisher and sequence number: a ``LockstepMark``). The
  participant waits until it holds exactly those messages, decides, publishes, and answers with a
  ``LockstepDone`` naming what it published. Those messages are in force from k + latency on.
- The sim publishes the state of tick j only when every answer that takes effect at or before j
  is in, and after telling the every-tick participant (the WBC) of any input that changes at j.

Nothing on this path waits on the wall clock: a wait ends when the awaited message arrives. The
only timeout is the one that turns a participant that never answers into an error naming it.
Which message is in force is decided from sequence numbers, never from arrival order, so a
message that arrives early (the next plan, while this tick is being decided) changes nothing.

This module holds the pure bookkeeping (``Ledger``, ``Coordinator``: tested without a bus) and a
participant's end on the bus (``Participant``: history of each input by sequence number, joining,
answering).
"""

from __future__ import annotations

import collections
import dataclasses
import heapq
import threading
import time
from collections.abc import Callable, Iterable, Mapping, Sequence
from typing import Any

from google.protobuf.message import Message

from shared import msgs, topics
from shared.topics import Topic

#: the services that shape an episode, so take part in the stack's lockstep: the sim's default
#: participants, the episodes' and the secure mode's access rules (the recorder and the router
#: only carry messages)
PARTICIPANTS: tuple[str, ...] = ("wbc", "mpc", "planner", "goal", "viz")
#: how long a participant repeats its join before the sim has it (wall clock: start-up only)
JOIN_PERIOD_S = 0.2
#: messages kept per input and publisher: enough for every message that can arrive ahead of the
#: one in force (latency / period of the fastest publisher, a few at most here)
HISTORY_DEPTH = 64
#: marks kept per topic by the coordinator (in force now, plus those not yet in force)
LEDGER_DEPTH = 64


class LockstepError(RuntimeError):
    """A participant did not answer, or answered out of turn: the episode cannot go on."""


@dataclasses.dataclass(frozen=True)
class Schedule:
    """How a service takes part in lockstep (class data in its ``Ports``).

    ``period_ticks``: due at every tick where tick % period == phase % period; 0: due on each
    message of the service's ``Ports.trigger``. ``latency_ticks``: its outputs for tick k take
    effect at k + latency (at least 1: an answer cannot act on the tick it answers).
    """

    period_ticks: int = 0
    phase_ticks: int = 0
    latency_ticks: int = 1

    def __post_init__(self) -> None:
        if self.period_ticks < 0 or self.phase_ticks < 0 or self.latency_ticks < 1:
            raise ValueError(f"Schedule: period, phase >= 0 and latency >= 1 ticks, got {self}")

    def due(self, tick: int) -> bool:
        p = self.period_ticks
        return p > 0 and tick % p == self.phase_ticks % p


@dataclasses.dataclass(frozen=True)
class Member:
    """A participant as the coordinator knows it (from its join)."""

    name: str
    schedule: Schedule
    trigger: str = ""  # relative key, for period 0
    inputs: tuple[str, ...] = ()
    outputs: tuple[str, ...] = ()

    @property
    def every_tick(self) -> bool:
        """Due at every tick (the WBC): it answers each state, and gets a tick message only when
        one of its other inputs changes."""
        return self.schedule.period_ticks == 1

    @classmethod
    def from_join(cls, j: msgs.LockstepJoin) -> Member:
        return cls(
            name=j.participant,
            schedule=Schedule(j.period_ticks, j.phase_ticks, max(1, j.latency_ticks)),
            trigger=j.trigger,
            inputs=tuple(j.inputs),
            outputs=tuple(j.outputs),
        )


def join_message(
    name: str, schedule: Schedule, trigger: str, inputs: Iterable[str], outputs: Iterable[str]
) -> msgs.LockstepJoin:
    return msgs.LockstepJoin(
        participant=name,
        period_ticks=schedule.period_ticks,
        phase_ticks=schedule.phase_ticks,
        latency_ticks=schedule.latency_ticks,
        trigger=trigger,
        inputs=list(inputs),
        outputs=list(outputs),
    )


Mark = tuple[str, int]  # (source, seq)


class Ledger:
    """Which message of each topic is in force at a tick: marks with the tick they take effect."""

    def __init__(self, depth: int = LEDGER_DEPTH) -> None:
        self._marks: dict[str, collections.deque[tuple[int, str, int]]] = {}
        self._depth = depth

    def record(self, topic: str, source: str, seq: int, effect_tick: int) -> None:
        q = self._marks.get(topic)
        if q is None:
            q = self._marks[topic] = collections.deque(maxlen=self._depth)
        if q and effect_tick < q[-1][0]:
            # one publisher per topic decides in tick order, so effects come in order; a second
            # publisher racing it would make "in force" depend on who was faster
            raise LockstepError(f"{topic}: {source} seq {seq} takes effect at {effect_tick}, before {q[-1]}")
        q.append((effect_tick, source, seq))

    def in_force(self, topic: str, tick: int) -> Mark | None:
        q = self._marks.get(topic)
        if not q:
            return None
        for effect, source, seq in reversed(q):
            if effect <= tick:
                return source, seq
        return None


class Coordinator:
    """The sim's schedule of participants: who is due, which inputs are in force, whose answers
    the next tick waits for. Pure bookkeeping; the sim wraps it in a lock and does the waiting."""

    def __init__(self, members: Mapping[str, Member]) -> None:
        self.members = dict(members)
        self.ledger = Ledger()
        #: answers awaited per participant: (tick decided, tick it takes effect), oldest first
        self.pending: dict[str, collections.deque[tuple[int, int]]] = {n: collections.deque() for n in self.members}
        #: what an every-tick participant was last told is in force, per input
        self._told: dict[str, dict[str, Mark | None]] = {n: {} for n, m in self.members.items() if m.every_tick}
        #: per every-tick participant, the effect ticks of marks recorded on its inputs that it has
        #: not been told of yet (a heap): its 1 kHz check is one comparison while nothing changes
        self._changes: dict[str, list[int]] = {n: [] for n in self._told}
        self._watchers: dict[str, list[str]] = collections.defaultdict(list)
        for n in self._told:
            m = self.members[n]
            for t in m.inputs:
                if t != m.trigger:
                    self._watchers[t].append(n)
        self._periodic = [m for m in self.members.values() if m.schedule.period_ticks > 1]
        self._by_trigger: dict[str, list[Member]] = collections.defaultdict(list)
        for m in self.members.values():
            if m.schedule.period_ticks == 0 and m.trigger:
                self._by_trigger[m.trigger].append(m)
        self.ticks_sent = 0

    def published(self, topic: str, source: str, seq: int, effect_tick: int) -> None:
        self.ledger.record(topic, source, seq, effect_tick)
        for name in self._watchers.get(topic, ()):
            heapq.heappush(self._changes[name], effect_tick)

    def due_at(self, tick: int) -> list[Member]:
        """Periodic participants due at ``tick`` (every-tick and triggered ones are not here)."""
        return [m for m in self._periodic if m.schedule.due(tick)]

    def triggered_by(self, topic: str) -> list[Member]:
        return self._by_trigger.get(topic, [])

    def marks(self, member: Member, tick: int) -> list[tuple[str, Mark]]:
        """The message in force at ``tick`` for each input of ``member`` that has one."""
        out = []
        for topic in member.inputs:
            if topic in member.outputs:
                continue  # its own output coming back (the goal service adopts newer goals): not an input here
            mark = self.ledger.in_force(topic, tick)
            if mark is not None:
                out.append((topic, mark))
        return out

    def expect(self, member: Member, tick: int) -> None:
        """``member`` was sent tick ``tick``: its answer takes effect at tick + latency."""
        self.pending[member.name].append((tick, tick + member.schedule.latency_ticks))
        self.ticks_sent += 1

    def changed_inputs(self, member: Member, tick: int) -> list[tuple[str, Mark]] | None:
        """For an every-tick participant: its marks at ``tick`` if any changed since it was last
        told (then it is told now), else None. Its trigger (the state) is not among them."""
        pending = self._changes[member.name]
        if not pending or pending[0] > tick:
            return None  # nothing recorded on its inputs takes effect by now: nothing changed
        while pending and pending[0] <= tick:
            heapq.heappop(pending)
        told = self._told[member.name]
        now = {t: self.ledger.in_force(t, tick) for t in member.inputs if t != member.trigger}
        if all(told.get(t) == mark for t, mark in now.items()):
            return None
        told.update(now)
        return [(t, mark) for t, mark in now.items() if mark is not None]

    def done(self, name: str, tick: int, outputs: Iterable[tuple[str, str, int]]) -> None:
        """``name``'s answer for ``tick``: its outputs take effect at tick + latency."""
        q = self.pending.get(name)
        if not q or q[0][0] != tick:
            expected = q[0][0] if q else None
            raise LockstepError(f"{name} answered tick {tick}, expected {expected}")
        _, effect = q.popleft()
        for topic, source, seq in outputs:
            self.published(topic, source, seq, effect)

    def blocked(self, tick: int) -> bool:
        """Whether an answer must be in before the state of ``tick`` goes out (``blocking`` names
        them); the sim asks this every tick."""
        return any(q and q[0][1] <= tick for q in self.pending.values())

    def blocking(self, tick: int) -> list[tuple[str, int]]:
        """Answers that must be in before the state of ``tick`` goes out: (participant, tick)."""
        return [(n, q[0][0]) for n, q in self.pending.items() if q and q[0][1] <= tick]

    def outstanding(self) -> list[tuple[str, int]]:
        return [(n, q[0][0]) for n, q in self.pending.items() if q]


def tick_message(tick: int, marks: Sequence[tuple[str, Mark]]) -> msgs.LockstepTick:
    m = msgs.LockstepTick(tick=tick)
    for topic, (source, seq) in marks:
        m.inputs.add(topic=topic, source=source, seq=seq)
    return m


# -- a participant's end ------------------------------------------------------------------------
class History:
    """An input's recent messages by (publisher, sequence number), for the participant's waits.
    Called as the input's receive callback (after its ``validate`` hook accepted the message)."""

    __slots__ = ("_msgs", "_order", "_cond", "_validate", "msg", "count")

    def __init__(self, cond: threading.Condition, validate: Callable[[Any], bool] | None = None) -> None:
        self._msgs: dict[Mark, Message] = {}
        self._order: collections.deque[Mark] = collections.deque()
        self._cond = cond
        self._validate = validate
        self.msg: Message | None = None  # the newest, for code that reads a Latest
        self.count = 0

    def __call__(self, msg: Message) -> bool:
        if self._validate is not None and not self._validate(msg):
            return False
        key = (msg.header.source, msg.header.seq)
        with self._cond:
            if key not in self._msgs:
                self._msgs[key] = msg
                self._order.append(key)
                if len(self._order) > HISTORY_DEPTH:
                    del self._msgs[self._order.popleft()]
            self.msg = msg
            self.count += 1
            self._cond.notify_all()
        return True

    def get(self, mark: Mark) -> Message | None:
        return self._msgs.get(mark)


class Participant:
    """A service's lockstep end: joins the sim, queues its ticks, resolves marks to messages and
    answers. ``Service`` drives it (``Service.run`` in lockstep mode)."""

    def __init__(self, bus: Any, name: str, join: msgs.LockstepJoin, wait_s: float) -> None:
        self.bus = bus
        self.name = name
        self.cond = threading.Condition()
        self.histories: dict[str, History] = {}
        self._ticks: collections.deque[msgs.LockstepTick] = collections.deque()
        self._join = join
        self._joined = threading.Event()
        self.wait_s = wait_s
        self._done_pub = bus.publisher(topics.lockstep_done(name))
        self._join_pub = bus.publisher(topics.lockstep_join(name))
        self.ticks = 0
        bus.subscribe(topics.lockstep_tick(name), self._on_tick)

    def history(self, topic: Topic, validate: Callable[[Any], bool] | None = None) -> History:
        h = History(self.cond, validate)
        self.histories[topic.key] = h
        return h

    def _on_tick(self, t: msgs.LockstepTick) -> bool:
        with self.cond:
            self._ticks.append(t)
            self._joined.set()
            self.cond.notify_all()
        return True

    def join_until_ticked(self, ready: Callable[[], bool], stopping: Callable[[], bool]) -> None:
        """Publish the join until the first tick arrives (``ready``: e.g. the link is connected)."""
        while not self._joined.is_set() and not stopping():
            if ready():
                self._join_pub.publish(self._join)
            self._joined.wait(JOIN_PERIOD_S)

    def next_tick(self, stopping: Callable[[], bool]) -> msgs.LockstepTick | None:
        with self.cond:
            while not self._ticks:
                if stopping():
                    return None
                self.cond.wait(0.5)  # only to notice a stop; a tick wakes it at once
            return self._ticks.popleft()

    def wake(self) -> None:
        with self.cond:
            self.cond.notify_all()

    def resolve(self, tick: msgs.LockstepTick, stopping: Callable[[], bool]) -> dict[str, Message]:
        """The marked message of each input, waiting for any not here yet. LockstepError names the
        one that did not come within ``wait_s``."""
        out: dict[str, Message] = {}
        deadline = time.monotonic() + self.wait_s
        with self.cond:
            for m in tick.inputs:
                h = self.histories.get(m.topic)
                if h is None:
                    raise LockstepError(f"{self.name}: tick {tick.tick} names {m.topic}, not an input")
                key = (m.source, m.seq)
                while (msg := h.get(key)) is None:
                    left = deadline - time.monotonic()
                    if left <= 0 or stopping():
                        raise LockstepError(
                            f"{self.name}: {m.topic} {m.source} seq {m.seq} for tick {tick.tick} never arrived"
                        )
                    self.cond.wait(left)
                out[m.topic] = msg
        return out

    def answer(self, tick: int, outputs: Sequence[tuple[str, str, int]], error: str = "") -> None:
        d = msgs.LockstepDone(tick=tick, error=error)
        for topic, source, seq in outputs:
            d.outputs.add(topic=topic, source=source, seq=seq)
        self._done_pub.publish(d)
        self.ticks += 1

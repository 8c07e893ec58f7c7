"""Service lifecycle shared by every process of the stack (ros2_control / Drake-like).

A service declares its ports as class data (``ports``), wires them in ``configure()``
(``self.input(...)`` / ``self.output(...)``) and makes its decisions in one pure
``update(inputs, t_s) -> outputs``: the latest accepted message per input in, the messages to
publish out, no transport involved, so tests drive it without Zenoh (``Service(None, ...)``).
The base class gathers the inputs and publishes the outputs: on a fixed-rate loop every tick
(``rate_hz``), or for an input-driven service whenever a subscriber callback calls ``wake()``.
It also provides a liveliness token, a 50 Hz heartbeat (shared/health.py; paused while a
fixed-rate loop makes no progress), a 1 Hz diagnostics message (loop statistics, drop counters,
RSS), events, signal handling (SIGINT/SIGTERM -> clean stop), gc freezing and optional
SCHED_FIFO.

``run_service`` is the common CLI: ``--config``, ``--set key=value``,
``--namespace``, ``--zenoh-config``, ``--router``, ``--realtime``.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import signal
import sys
import threading
import time
import tomllib
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any, NamedTuple, TypeVar

import psutil
from google.protobuf.message import Message

from shared import msgs, topics
from shared.config import ConfigError, load_dataclass
from shared.counters import Counters, clamp_u64
from shared.health import HEARTBEAT_PERIOD_OTHER_S, HEARTBEAT_PERIOD_S
from shared.lockstep import LockstepError, Participant, Schedule, join_message
from shared.loop import (
    CycleStats,
    FixedRateLoop,
    LatencyWindow,
    gc_pauses,
    promote_current_thread,
    promote_other_threads,
    quiet_gc,
    try_realtime,
)
from shared.topics import Topic
from shared.transport import Bus, Latest, TransportError

C = TypeVar("C")
REJECTING_MIN = 10  # messages received without one accepted, per diagnostics period
REALTIME_WORKER_PRIORITY = 45  # below a fixed-rate loop's 50, above everything else
#: topic families every service has, or that belong to a transport rather than to one service
_GENERIC_FAMILIES = ("diag/", "events/", "health/", "link/", topics.BATCH_PREFIX, topics.LOCKSTEP_PREFIX)


@dataclasses.dataclass(frozen=True)
class Ports:
    """What a service reads and writes, as class-level data (Drake's declared ports).

    ``inputs``/``outputs``: the topics it subscribes to and publishes (its own diagnostics,
    events and heartbeat are implied). ``trigger``: the input whose messages drive an
    input-driven service. ``rate``: what paces it, in words, for the README's process table.
    ``lockstep``: how it takes part in deterministic lockstep (shared/lockstep.py); None: it does
    not shape the episode (the recorder), or it is the clock (the sim).
    ``Service.run`` checks after ``configure()`` that what was wired is exactly what is declared
    (``PortsError`` otherwise), and tests/test_repository.py checks the README's table against
    every declaration.
    """

    inputs: tuple[Topic, ...] = ()
    outputs: tuple[Topic, ...] = ()
    trigger: Topic | None = None
    rate: str = ""
    lockstep: Schedule | None = None

    def input_keys(self) -> set[str]:
        return {t.key for t in self.inputs}

    def output_keys(self) -> set[str]:
        return {t.key for t in self.outputs}


#: a pure update's inputs: the latest accepted message of each declared input; a topic is absent
#: while nothing has arrived, or when what arrived is older than the input's ``max_age_s``
Inputs = Mapping[Topic, Message]


class Output(NamedTuple):
    """One message a pure update asks to publish, with the headers it answers (latency chain)."""

    topic: Topic
    msg: Message
    cause: msgs.Header | None = None
    plan: msgs.Header | None = None
    sim_time_s: float | None = None


NO_OUTPUT: tuple[Output, ...] = ()


class PortsError(RuntimeError):
    """A service wired other topics than its ``ports`` declare (a programming error)."""


def _specific(keys: set[str]) -> set[str]:
    return {k for k in keys if not k.startswith(_GENERIC_FAMILIES)}


def check_ports(service: Service) -> None:
    """Compare a configured service's subscriptions and publishers with its declaration."""
    ports = service.ports
    if ports is None:
        return
    ns = len(service.bus.namespace) + 1
    wired_in = _specific({k[ns:] for k in service.bus.subscribed})
    wired_out = _specific({p.key[ns:] for p in service.bus.publishers})
    problems = []
    for what, declared, wired in (("input", ports.input_keys(), wired_in), ("output", ports.output_keys(), wired_out)):
        if declared - wired:
            problems.append(f"declared {what}s not wired: {sorted(declared - wired)}")
        if wired - declared:
            problems.append(f"{what}s wired but not declared: {sorted(wired - declared)}")
    if ports.trigger is not None and ports.trigger not in ports.inputs:
        problems.append(f"trigger {ports.trigger.key} is not an input")
    if problems:
        raise PortsError(f"{service.name}: " + "; ".join(problems))


class Service:
    """Base class. Subclasses set ``name`` and ``ports`` and override ``configure``/``update``."""

    name = "service"
    #: what it subscribes to and publishes (None: dynamic, e.g. the recorder's ``**``)
    ports: Ports | None = None
    #: stop subscriptions before the final diagnostics, so their counts are final
    close_inputs_on_stop = True

    def __init__(
        self,
        bus: Bus | None,
        rate_hz: float | None,
        *,
        budget_s: float | None = None,
        realtime: bool = False,
        nominal_period_s: float | None = None,
    ):
        """``rate_hz``: a fixed-rate loop calls ``step``; None: input-driven (``serve``).
        ``nominal_period_s``: the period the loop statistics compare against, for an
        input-driven service (the rate its trigger arrives at); default 1/rate_hz, else 1 s."""
        self.bus = bus  # None: a service driven by tests through update(), without Zenoh
        self.rate_hz = rate_hz
        nominal = nominal_period_s or (1.0 / rate_hz if rate_hz else 1.0)
        self.stats = CycleStats(nominal, budget_s=budget_s)
        self._wake = threading.Event()
        self.counters = bus.counters if bus is not None else Counters()
        self._inputs: dict[Topic, tuple[Latest, float]] = {}
        self._outputs: dict[Topic, Any] = {}
        self.realtime_requested = realtime
        self.realtime_granted = False
        self.state = "configuring"
        self._stop = threading.Event()
        self._loop: FixedRateLoop | None = None
        if bus is not None:
            self._diag_pub = bus.publisher(topics.diagnostics(self.name))
            # a real-time loop's events must not wait on a congested subscriber (DeferredSender)
            self._event_pub = bus.publisher(topics.events(self.name), deferred=realtime)
            self._heartbeat_pub = bus.publisher(topics.heartbeat(self.name))
        #: events emitted without a bus (tests read them here): (kind, text, value)
        self.events_emitted: list[tuple[int, str, float]] = []
        self._process = psutil.Process()
        self.gc_pauses = gc_pauses()
        self.latencies: list[LatencyWindow] = []  # end-to-end latencies this service measures
        self._intake_marks: dict[str, tuple[int, int]] = {}  # received, accepted at the last diagnostics
        self._rejecting = False
        self.diag_period_s = 1.0
        #: this service's end of deterministic lockstep (``use_lockstep``); None: real time
        self.lockstep: Participant | None = None

    # -- lockstep -----------------------------------------------------------
    def use_lockstep(self, latency_ticks: int | None = None, wait_s: float = 60.0) -> Participant:
        """Take part in deterministic lockstep (shared/lockstep.py): decide only on the sim's ticks,
        on exactly the inputs it names. ``latency_ticks`` overrides the declared latency;
        ``wait_s``: how long a tick may wait for an input before it is an error. Call before
        ``run``."""
        sched = self.ports.lockstep if self.ports is not None else None
        if sched is None:
            raise ValueError(f"{self.name} declares no lockstep schedule (Ports.lockstep)")
        if latency_ticks is not None:
            sched = dataclasses.replace(sched, latency_ticks=latency_ticks)
        trig = self.ports.trigger.key if self.ports.trigger is not None else ""
        join = join_message(self.name, sched, trig, sorted(self.ports.input_keys()), sorted(self.ports.output_keys()))
        self.lockstep = Participant(self.bus, self.name, join, wait_s)
        return self.lockstep

    def lockstep_ready(self) -> bool:
        """Whether this participant can take its first tick (the WBC: once its link is up)."""
        return True

    def lockstep_decide(self, tick: msgs.LockstepTick, inputs: dict[str, Message]) -> Sequence[Output]:
        """One lockstep decision on the marked inputs: ``update`` at the trigger's simulation time
        (the tick's when the service has no trigger or the tick names none)."""
        by_topic = {t: inputs[t.key] for t in self._inputs if t.key in inputs}
        t_s = self.trigger_time_s(by_topic)
        return self.update(by_topic, tick.header.sim_time_s if t_s is None else t_s)

    def _serve_lockstep(self) -> None:
        ls = self.lockstep
        join = threading.Thread(
            target=ls.join_until_ticked, args=(self.lockstep_ready, lambda: self.stopping), daemon=True
        )
        join.start()
        while not self.stopping:
            tick = ls.next_tick(lambda: self.stopping)
            if tick is None:
                return
            t0 = time.monotonic_ns()
            try:
                outs = self.lockstep_decide(tick, ls.resolve(tick, lambda: self.stopping))
            except LockstepError as exc:
                if self.stopping:
                    return
                self.counters.inc("lockstep_errors")
                self.emit_event(msgs.EventType.EVENT_FAULT, f"lockstep: {exc}", sim_time_s=tick.header.sim_time_s)
                ls.answer(tick.tick, (), error=str(exc))
                continue
            self.publish(outs)
            # a message without our header (a Foxglove scene) is nobody's lockstep input
            marks = [(o.topic.key, o.msg.header.source, o.msg.header.seq) for o in outs if msgs.has_header(type(o.msg))]
            ls.answer(tick.tick, marks)
            self.stats.record(t0, time.monotonic_ns())

    # -- hooks ------------------------------------------------------------
    def configure(self) -> None:
        """Wire the declared ports (``input``/``output``) and allocate buffers. No work here."""

    def update(self, inputs: Inputs, t_s: float) -> Sequence[Output]:
        """The service's decisions, pure: latest inputs in, messages to publish out.

        ``t_s``: the loop's time (fixed-rate) or the trigger message's simulation time
        (input-driven). No transport, no clock reads for decisions: tests call it directly."""
        return NO_OUTPUT

    def step(self, tick: int, t_s: float) -> None:
        """One fixed-rate cycle (only for services with ``rate_hz``): gather, update, publish."""
        self.publish(self.update(self.gather(), t_s))

    def on_shutdown(self) -> None:
        """Release resources (called once, after the loop stopped)."""

    def serve(self) -> None:
        """Main-thread work of an input-driven service (no ``rate_hz``): one ``cycle()`` after
        each ``wake()`` (a subscriber callback's request), until stopped. Services that compute
        in their callbacks (the WBC) never call ``wake()``."""
        while not self._stop.is_set():
            if self._wake.wait(0.1) and not self._stop.is_set():
                self._wake.clear()
                self.cycle()

    def wake(self) -> None:
        """Ask the main thread for one ``cycle()`` (from a subscriber callback; never blocks)."""
        self._wake.set()

    def trigger_time_s(self, inputs: Inputs) -> float | None:
        """The simulation time an input-driven cycle runs at: its trigger's (None: no trigger yet)."""
        trig = self.ports.trigger if self.ports is not None else None
        msg = inputs.get(trig) if trig is not None else None
        return msg.header.sim_time_s if msg is not None else None

    def cycle(self) -> Sequence[Output]:
        """One input-driven decision: gather, ``update``, publish. A cycle that publishes is
        timed into the loop statistics (a cycle with nothing to do is not a cycle)."""
        inputs = self.gather()
        t_s = self.trigger_time_s(inputs)
        if t_s is None:
            return NO_OUTPUT
        t0 = time.monotonic_ns()
        missed = self.stats.gap_missed(t0)
        outs = self.update(inputs, t_s)
        if outs:
            self.publish(outs)
            self.stats.record(t0, time.monotonic_ns(), missed=missed)
        return outs

    # -- ports ------------------------------------------------------------
    def input(
        self,
        topic: Topic,
        *,
        validate: Callable[[Any], bool] | None = None,
        max_age_s: float = math.inf,
        via: Any = None,
    ) -> Latest:
        """Subscribe a declared input into a latest-value slot that ``gather`` reads. ``validate``
        runs on the receive thread (False: dropped and counted); ``via``: another transport
        (the low-level link) instead of the bus."""
        slot = Latest(validate) if self.lockstep is None else self.lockstep.history(topic, validate)
        (via or self.bus).subscribe(topic, slot)
        self._inputs[topic] = (slot, max_age_s)
        return slot

    def output(self, topic: Topic, *, via: Any = None, **kwargs: Any) -> Any:
        """Declare a publisher for an output that ``publish`` uses (``kwargs``: e.g. deferred)."""
        pub = (via or self.bus).publisher(topic, **kwargs)
        self._outputs[topic] = pub
        return pub

    def gather(self) -> dict[Topic, Message]:
        """The inputs for ``update``: each slot's message unless none arrived or it is too old."""
        now = time.monotonic_ns()
        out: dict[Topic, Message] = {}
        for topic, (slot, max_age_s) in self._inputs.items():
            msg = slot.fresh(max_age_s, now)
            if msg is not None:
                out[topic] = msg
        return out

    def publish(self, outputs: Sequence[Output]) -> None:
        for o in outputs:
            self._outputs[o.topic].publish(o.msg, cause=o.cause, plan=o.plan, sim_time_s=o.sim_time_s)

    def extra_counters(self) -> dict[str, int]:
        """Service-specific counters added to diagnostics."""
        return {}

    # -- helpers ----------------------------------------------------------
    def emit_event(self, kind: int, text: str, value: float = 0.0, subject_id: int = 0, sim_time_s: float = 0.0):
        if self.bus is None:
            self.events_emitted.append((kind, text, value))
            return
        ev = msgs.Event(type=kind, text=text, value=value, subject_id=subject_id)
        self._event_pub.publish(ev, sim_time_s=sim_time_s)

    def stop(self) -> None:
        self._stop.set()
        self._wake.set()  # an input-driven main thread sees the stop at once
        if self.lockstep is not None:
            self.lockstep.wake()
        if self._loop is not None:
            self._loop.stop()

    @property
    def stopping(self) -> bool:
        return self._stop.is_set()

    def rejected_inputs(self) -> list[str]:
        """Inputs that, since the last call, received at least ``REJECTING_MIN`` messages and
        accepted none: the service is running but acting on nothing (all forged, stale,
        mislabelled ...). Diagnostics then say ``inputs_rejected`` instead of a healthy state."""
        out = []
        for intake in self.bus.intakes if self.bus is not None else ():
            prev = self._intake_marks.get(intake.key, (0, 0))
            now = (intake.received, intake.accepted)
            self._intake_marks[intake.key] = now
            if now[0] - prev[0] >= REJECTING_MIN and now[1] == prev[1]:
                out.append(intake.key[len(self.bus.namespace) + 1 :])
        return out

    def diagnostics(self) -> msgs.Diagnostics:
        rejected = self.rejected_inputs()
        if rejected and not self._rejecting:
            self.counters.inc("inputs_rejected")
            self.emit_event(msgs.EventType.EVENT_FAULT, f"every input rejected on {', '.join(rejected)}")
        self._rejecting = bool(rejected)
        state = "inputs_rejected" if rejected and self.state == "active" else self.state
        d = msgs.Diagnostics(service=self.name, state=state, pid=self._process.pid)
        d.loop.CopyFrom(self.stats.snapshot())
        d.realtime_scheduling = self.realtime_granted
        d.rss_mb = self._process.memory_info().rss / 2**20
        merged = self.counters.as_dict()
        merged.update(self.extra_counters())
        merged.update(self.gc_pauses.counters())
        prefix = len(self.bus.namespace) + 1
        for pub in self.bus.publishers:
            # messages put so far per key: the soak test compares them with what was recorded
            merged[f"sent:{pub.key[prefix:]}"] = merged.get(f"sent:{pub.key[prefix:]}", 0) + pub.sent
            if pub.deferred_dropped:
                name = f"deferred_dropped:{pub.key[prefix:]}"
                merged[name] = merged.get(name, 0) + pub.deferred_dropped
        for k, v in sorted(merged.items()):
            d.counters.add(name=k, value=clamp_u64(int(v)))
        for lat in self.latencies:
            d.latencies.append(lat.snapshot())
        return d

    def _diag_loop(self) -> None:
        while not self._stop.wait(self.diag_period_s):
            try:
                self._diag_pub.publish(self.diagnostics())
            except Exception:  # noqa: BLE001 - diagnostics must never take the service down
                self.counters.inc("diag_error")

    def _progressing(self, now_ns: int) -> bool:
        """A fixed-rate loop that has not started a cycle for 3 periods (at least 50 ms) is
        stuck: its heartbeat pauses so the supervisor reports it. Input-driven services may
        legitimately idle (no input), so only their process is vouched for."""
        if not self.rate_hz or self.stats.cycles == 0 or self.lockstep is not None:
            return True  # lockstep: idle until the sim's next tick is not a stall
        limit_ns = max(3e9 / self.rate_hz, 5e7)
        return now_ns - self.stats.last_start_ns <= limit_ns

    def _heartbeat_loop(self) -> None:
        if self.realtime_granted:
            promote_current_thread(REALTIME_WORKER_PRIORITY)
        period_s = HEARTBEAT_PERIOD_S if self.realtime_requested else HEARTBEAT_PERIOD_OTHER_S
        hb = msgs.Heartbeat(service=self.name, period_s=period_s)
        period_ns = int(period_s * 1e9)
        next_ns = time.monotonic_ns()
        while True:
            next_ns += period_ns
            delay = (next_ns - time.monotonic_ns()) * 1e-9
            if delay < 0:  # woke late (preempted): re-anchor instead of bursting
                next_ns = time.monotonic_ns()
                delay = 0.0
            if self._stop.wait(delay):
                return
            if not self._progressing(time.monotonic_ns()):
                self.counters.inc("heartbeat_withheld")
                continue
            hb.loop_cycles = self.stats.cycles
            try:
                self._heartbeat_pub.publish(hb)
            except Exception:  # noqa: BLE001 - supervision output must never take the service down
                self.counters.inc("heartbeat_error")

    # -- lifecycle ----------------------------------------------------------
    def run(self, max_ticks: int | None = None, install_signals: bool = True) -> None:
        if install_signals and threading.current_thread() is threading.main_thread():
            for sig in (signal.SIGINT, signal.SIGTERM):
                signal.signal(sig, lambda *_: self.stop())
        self.configure()
        check_ports(self)
        quiet_gc()
        if self.realtime_requested:
            self.realtime_granted = try_realtime()
            if self.realtime_granted and not self.rate_hz:
                # Input-driven services compute on Zenoh's receive threads: those need the priority
                # (and a GIL holder preempted at normal priority would stall everything else).
                promote_other_threads(REALTIME_WORKER_PRIORITY)
            if not self.realtime_granted:
                print(f"[{self.name}] SCHED_FIFO not permitted; running with normal scheduling", file=sys.stderr)
        self.bus.declare_alive()
        self.state = "active"
        diag = threading.Thread(target=self._diag_loop, name=f"{self.name}-diag", daemon=True)
        diag.start()
        beat = threading.Thread(target=self._heartbeat_loop, name=f"{self.name}-heartbeat", daemon=True)
        beat.start()
        try:
            if self.lockstep is not None:
                self._serve_lockstep()
            elif self.rate_hz:
                self._loop = FixedRateLoop(self.rate_hz, self.step, stats=self.stats)
                if self._stop.is_set():
                    self._loop.stop()
                self._loop.run(max_ticks=max_ticks)
            else:
                self.serve()
        finally:
            self.state = "stopping"
            self._stop.set()
            beat.join(timeout=1.0)  # its last heartbeat is in the final sent counts
            if self.close_inputs_on_stop:
                self.bus.close_subscribers()  # no callback may publish after the final counts
            self.bus.sender.flush(0.5)  # deferred puts are in the final sent counts
            try:
                self._diag_pub.publish(self.diagnostics())
            except Exception:  # noqa: BLE001
                pass
            self.on_shutdown()


def _parse_override(text: str) -> tuple[list[str], Any]:
    key, sep, raw = text.partition("=")
    if not sep or not key:
        raise ConfigError(f"--set {text!r}: expected KEY=VALUE")
    try:
        value = tomllib.loads(f"v = {raw}")["v"]
    except tomllib.TOMLDecodeError:
        value = raw  # bare strings need no quotes on the command line
    return key.split("."), value


def overrides_from(pairs: list[str]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for text in pairs:
        path, value = _parse_override(text)
        node = out
        for part in path[:-1]:
            node = node.setdefault(part, {})
        node[path[-1]] = value
    return out


def base_argparser(description: str, default_config: Path | None) -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(description=description)
    ap.add_argument("--config", type=Path, default=default_config, help=f"TOML config (default {default_config})")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="override a config key")
    ap.add_argument("--namespace", default=None, help="robot namespace (default $DIGITNAV_NAMESPACE or 'digit')")
    ap.add_argument("--zenoh-config", default=None, help="Zenoh JSON5 config file")
    ap.add_argument("--router", default=None, help="Zenoh endpoint to connect to, e.g. tcp/127.0.0.1:7447")
    ap.add_argument("--realtime", action="store_true", help="request SCHED_FIFO for the loop thread")
    ap.add_argument(
        "--lockstep",
        action="store_true",
        help="take part in the sim's deterministic lockstep: decide only on its ticks (shared/lockstep.py)",
    )
    ap.add_argument(
        "--lockstep-latency",
        type=int,
        default=None,
        metavar="TICKS",
        help="with --lockstep: ticks from a decision to its effect (default: the service's declared latency)",
    )
    return ap


def run_service(
    name: str,
    description: str,
    config_cls: type[C] | None,
    default_config: Path | None,
    factory: Callable[[Bus, C | None, argparse.Namespace], Service],
    argv: list[str] | None = None,
    extra_args: Callable[[argparse.ArgumentParser], None] | None = None,
) -> int:
    """Common ``__main__`` of a service: parse, load config, open the bus, run."""
    ap = base_argparser(description, default_config)
    if extra_args:
        extra_args(ap)
    args = ap.parse_args(argv)
    try:
        cfg = (
            load_dataclass(args.config, config_cls, overrides_from(args.set))
            if config_cls is not None and args.config is not None
            else None
        )
    except ConfigError as exc:
        print(f"ConfigError: {exc}", file=sys.stderr)
        return 2
    try:
        bus = Bus(name, namespace=args.namespace, config=args.zenoh_config, router=args.router)
    except TransportError as exc:
        print(f"TransportError: {exc}", file=sys.stderr)
        return 2
    try:
        service = factory(bus, cfg, args)
        if args.lockstep:
            service.use_lockstep(args.lockstep_latency)
        service.run()
    except (ConfigError, ValueError) as exc:
        print(f"{type(exc).__name__}: {exc}", file=sys.stderr)
        return 2
    finally:
        time.sleep(0.05)
        bus.close()
    return 0

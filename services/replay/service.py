"""Replay service: an MCAP's messages back onto Zenoh with the recorded timing.

    publishes   every selected recorded key (remapped), raw bytes + the recorded Zenoh encoding
                <clock key> msgs.Clock at clock_hz (fixed rate: the Service loop), default <ns>/clock
                <ns>/diag/replay (1 Hz), liveliness <ns>/alive/replay
    subscribes  nothing

Playback runs on its own thread (schedule from log_time / rate); the
service's fixed-rate loop publishes the clock, so the clock keeps ticking
evenly while a burst of messages goes out. Publishers keep each topic's
priority and express flag from shared/topics.py but always use congestion
BLOCK: a replay never drops a message on its own side.
"""

from __future__ import annotations

import contextlib
import threading
import time

import zenoh

from services.replay.player import Player, PlayOptions
from shared import msgs, topics
from shared.mcap_io import McapFile, McapReadError, zenoh_encoding_of
from shared.service import Service
from shared.transport import Bus
from shared.transport_qos import QoS

# How long a replay waits for its subscribers to match before playing (ARCHITECTURE: discovery
# over the router and gossip takes tens of ms here, more under load).
WAIT_FOR_SUBSCRIBERS_S = 1.0


def qos_for(relative_key: str) -> QoS:
    """The QoS of a registered topic (by key below the namespace), TELEMETRY for anything else."""
    topic = topics.registered(relative_key)
    if topic is not None:
        return topic.qos
    if relative_key.startswith("events/"):
        return QoS.EVENTS
    return QoS.TELEMETRY


class ReplayService(Service):
    name = "replay"

    def __init__(self, bus: Bus, mcap: McapFile, opts: PlayOptions, *, clock_key: str, verbose: bool = True) -> None:
        super().__init__(bus, opts.clock_hz or None)
        self.mcap = mcap
        self.opts = opts
        self.verbose = verbose
        self.clock_key = clock_key
        self.player = Player(mcap, opts, self._publish)
        self._pubs: dict[tuple[str, str], zenoh.Publisher] = {}
        self._thread: threading.Thread | None = None
        self._clock_msg = msgs.Clock()
        self._clock_pub = None
        self.error = ""
        self._t0 = 0.0

    def configure(self) -> None:
        if self.opts.clock_hz:
            self._clock_pub = self.bus.publisher(topics.CLOCK, key=self.clock_key)
        self._declare_and_wait()
        self._thread = threading.Thread(target=self._play, name="replay-player", daemon=True)
        self._t0 = time.monotonic()
        self._thread.start()

    def _declare_and_wait(self) -> None:
        """Declare every publisher up front and give subscribers up to ``WAIT_FOR_SUBSCRIBERS_S``
        to match, so the first recorded messages are not put before anyone listens (a publisher
        declared at its first put lost that message when discovery was slower, e.g. under load)."""
        summary = self.mcap.summary
        if summary is None:
            return
        selected = set(self.player.topics)
        for ch in summary.channels.values():
            if ch.topic in selected:
                schema = summary.schemas.get(ch.schema_id)
                self._publisher(self.player.remap(ch.topic), zenoh_encoding_of(ch, schema))
        deadline = time.monotonic() + WAIT_FOR_SUBSCRIBERS_S
        while time.monotonic() < deadline and not all(p.matching_status.matching for p in self._pubs.values()):
            time.sleep(0.01)

    def _publisher(self, key: str, encoding: str) -> zenoh.Publisher:
        pub = self._pubs.get((key, encoding))
        if pub is None:
            ns = key.split("/", 1)
            qos = qos_for(ns[1] if len(ns) == 2 else key)
            pub = self.bus.session.declare_publisher(
                key,
                encoding=zenoh.Encoding(encoding),
                priority=qos.priority,
                express=qos.express,
                congestion_control=zenoh.CongestionControl.BLOCK,
            )
            self._pubs[(key, encoding)] = pub
        return pub

    def _publish(self, key: str, encoding: str, data: bytes) -> None:
        self._publisher(key, encoding).put(data)

    def _play(self) -> None:
        try:
            self.player.play()
        except McapReadError as exc:
            self.error = str(exc)
        except Exception as exc:  # noqa: BLE001 - reported as one line by the CLI
            self.error = f"{type(exc).__name__}: {exc}"
        finally:
            self.stop()

    def step(self, tick: int, t_s: float) -> None:
        if self._clock_pub is None or not self.player.clock.running:
            return
        now = time.monotonic_ns()
        sim = self.player.clock.sim_time_s(now)
        self._clock_msg.sim_time_s = sim
        self._clock_msg.rate = self.opts.rate
        self._clock_pub.publish(self._clock_msg, sim_time_s=sim)

    def extra_counters(self) -> dict[str, int]:
        return self.player.counters.as_dict()

    def on_shutdown(self) -> None:
        self.player.stop()
        if self._thread is not None:
            self._thread.join(timeout=5.0)
        time.sleep(0.1)  # let batched (non-express) samples leave before the session closes
        for pub in self._pubs.values():
            with contextlib.suppress(Exception):
                pub.undeclare()
        self.mcap.close()
        c = self.player.counters
        if self.verbose:
            print(
                f"[replay] published {c['published']} messages ({c['bytes']} B) from {self.mcap.path} "
                f"in {time.monotonic() - self._t0:.2f} s, {c['loops']} pass(es), max lateness {c['late_max_us']} us",
                flush=True,
            )
        if self.error:
            raise McapReadError(self.error)  # run_service prints it as one line, exit 2

"""Recorder service: every key under ``<ns>/<key_expr>`` into MCAP, in its own process.

    subscribes  <ns>/**  (raw samples: payload bytes + encoding, never decoded), except the
                key prefixes in ``exclude`` (heartbeats by default; counted as ``excluded``)
    publishes   <ns>/diag/recorder (1 Hz, Service base), liveliness <ns>/alive/recorder
    rate        event driven; the writer thread force-closes the open chunk every flush_period_s

Hot path (Zenoh's receive thread): one tuple (key, bytes, encoding, recv_ns)
onto a ``SimpleQueue`` (C implementation, no Python-level lock). Everything
else (channel lookup, header stamp, MCAP framing, compression, file I/O)
happens on the writer thread, which drains the queue in batches. A
compressed chunk close stalls 2-6 ms: the queue absorbs it.

The loop statistics in diagnostics are those of the flush cycle: period =
time between forced chunk closes (nominal flush_period_s), runtime = time
one close took; a missed deadline is a flush more than 1.5 periods late.
"""

from __future__ import annotations

import contextlib
import queue
import sys
import threading
import time
from pathlib import Path
from typing import Any

import zenoh

from services.recorder.config import RecorderConfig
from services.recorder.writer import LogWriter
from shared import msgs
from shared.service import Service
from shared.transport import Bus

_STOP = None  # sentinel on the queue: the writer finishes the file and exits
BATCH_MAX = 4096  # messages drained per wake-up before the flush timer is checked again
DRAIN_PERIOD_S = 0.005  # the writer wakes this often to drain the queue (bounded by the flush timer)
# The writer is pure Python and holds the GIL while it frames a batch; a receive thread that needs the
# GIL for one sample waits up to the switch interval (5 ms by default) for it. At ~2.5 kHz of samples
# that throttled reception during every batch, the sockets backed up and the sim's 1 kHz state link
# dropped (20 % of states lost from the log under a CPU hog). 0.2 ms keeps the receive side ahead.
RX_SWITCH_INTERVAL_S = 0.0002
#: the writer more than this far behind the receive side (the oldest queued message's age) is
#: "behind": an event says so and the diagnostics state turns degraded, until it is back under half
BEHIND_S = 0.25


class RecorderService(Service):
    name = "recorder"
    # keep recording through shutdown: its own final diagnostics belong in the file too
    close_inputs_on_stop = False

    def __init__(self, bus: Bus, cfg: RecorderConfig, *, verbose: bool = True) -> None:
        # its loop statistics are the flush cycle's (module docstring)
        super().__init__(bus, None, budget_s=cfg.flush_period_s, nominal_period_s=cfg.flush_period_s)
        self.cfg = cfg
        self.verbose = verbose
        self._queue: queue.SimpleQueue[Any] = queue.SimpleQueue()
        # Receive-thread counters (only that thread writes them).
        self.received = 0
        self.excluded = 0  # samples under cfg.exclude, not recorded by configuration
        self.dropped = 0
        self.queue_peak = 0
        # Writer-thread state (only that thread writes them): samples taken off the queue, and how
        # far behind the receive side the writer is (receive time of what it writes vs now)
        self.consumed = 0
        self.lag_ns = 0
        self.lag_peak_ns = 0
        self.behind = False
        self.writer: LogWriter | None = None
        self._writer_thread: threading.Thread | None = None
        self._sub: zenoh.Subscriber | None = None
        self._writer_done = threading.Event()
        self._drain_wake = threading.Event()  # set only to cut the drain sleep short at shutdown
        self.error = ""

    # -- ports ----------------------------------------------------------------
    def configure(self) -> None:
        sys.setswitchinterval(RX_SWITCH_INTERVAL_S)
        self.writer = LogWriter(self.cfg, self.bus.namespace, on_new_file=self._announce)
        self._writer_thread = threading.Thread(target=self._writer_loop, name="recorder-writer", daemon=True)
        self._writer_thread.start()
        self._sub = self.bus.raw_subscribe(self.bus.key(self.cfg.key_expr), self._make_callback())
        if self.cfg.clock_sync_period_s > 0:
            threading.Thread(target=self._clock_loop, name="recorder-clocks", daemon=True).start()

    def _clock_loop(self) -> None:
        """Every alive service's clock offset, now and then (services on another host stamp in
        their own clock; the offsets go into each file for tools.latency)."""
        first = True
        while not self._writer_done.wait(1.0 if first else self.cfg.clock_sync_period_s):
            first = False
            w = self.writer
            if w is None:
                return
            try:
                services = self.bus.alive_services(0.3) - {self.name}
            except Exception:  # noqa: BLE001 - the session is closing
                return
            for service in sorted(services):
                try:
                    off = self.bus.clock_offset(service, samples=8, timeout_s=0.5)
                except ValueError:
                    self.counters.inc("clock_unanswered")
                    continue
                except Exception:  # noqa: BLE001 - the session is closing
                    return
                w.clock_offsets[service] = (off.offset_ns, off.rtt_ns)

    def _announce(self, path: Path) -> None:
        if self.verbose:
            print(f"[recorder] writing {path}", flush=True)

    def _make_callback(self):  # noqa: ANN202 - a closure keeps the hot path to local lookups
        put = self._queue.put
        now = time.monotonic_ns
        max_backlog = self.cfg.max_backlog
        excluded = tuple(self.bus.key(p) for p in self.cfg.exclude)
        svc = self

        def on_sample(sample: zenoh.Sample) -> None:
            recv_ns = now()
            key = str(sample.key_expr)
            if excluded and key.startswith(excluded):
                svc.excluded += 1
                return
            n = svc.received + 1
            svc.received = n
            backlog = n - svc.consumed - svc.dropped
            if backlog > max_backlog:
                svc.dropped += 1
                return
            put((key, sample.payload.to_bytes(), str(sample.encoding), recv_ns))

        return on_sample

    # -- writer thread ----------------------------------------------------------
    def _writer_loop(self) -> None:
        assert self.writer is not None
        w = self.writer
        wake = self._drain_wake.wait
        get_nowait = self._queue.get_nowait
        write = w.write
        Empty = queue.Empty
        period_ns = int(self.cfg.flush_period_s * 1e9)
        next_flush = time.monotonic_ns() + period_ns
        stopping = False
        try:
            while not stopping:
                # Sleep, then drain: a writer blocked in get() is woken by every put() (a futex wake
                # and thread switch per message); draining every 5 ms measured ~10-20 % less CPU at 20 kHz.
                timeout = max(0.0, (next_flush - time.monotonic_ns()) / 1e9)
                wake(min(DRAIN_PERIOD_S, timeout))
                try:
                    item = get_nowait()
                except Empty:
                    item = False
                n = 0
                oldest_ns = 0
                while item is not False:
                    if item is _STOP:
                        stopping = True
                        break
                    if not n:
                        oldest_ns = item[3]  # the batch's first sample: the longest waiting
                    try:
                        write(*item)
                    except OSError as exc:
                        self._write_failed(exc)
                    n += 1
                    if n >= BATCH_MAX:
                        break
                    try:
                        item = get_nowait()
                    except Empty:
                        break
                now = time.monotonic_ns()
                if n:
                    self.consumed += n
                    self.note_lag(now - oldest_ns)
                if now >= next_flush:
                    self._flush(now)
                    next_flush = max(next_flush + period_ns, time.monotonic_ns() + period_ns // 10)
                    try:
                        w.rotate_if_due(time.monotonic_ns())
                    except OSError as exc:
                        self._write_failed(exc)
            # Drain whatever arrived before the subscriber was undeclared.
            while True:
                try:
                    item = get_nowait()
                except Empty:
                    break
                if item is not _STOP:
                    try:
                        write(*item)
                    except OSError as exc:
                        self._write_failed(exc)
                    self.consumed += 1
            w.close(self.extra_counters())
        except Exception as exc:  # noqa: BLE001 - report, never die silently
            self._write_failed(exc)
        finally:
            self._writer_done.set()

    def note_lag(self, lag_ns: int) -> None:
        """Never silently behind: the lag is in diagnostics (``lag_ms``, ``lag_peak_ms``), and
        crossing ``BEHIND_S`` (and coming back under half of it) is an event and a state change."""
        self.lag_ns = lag_ns
        if lag_ns > self.lag_peak_ns:
            self.lag_peak_ns = lag_ns
        if not self.behind and lag_ns > BEHIND_S * 1e9:
            self.behind = True
            self.counters.inc("behind")
            self.state = "degraded"
            text = f"recorder {lag_ns / 1e6:.0f} ms behind its input"
            self.emit_event(msgs.EventType.EVENT_FAULT, text, lag_ns / 1e9)
        elif self.behind and lag_ns < BEHIND_S * 0.5e9:
            self.behind = False
            if not self.error:
                self.state = "active"
            self.emit_event(msgs.EventType.EVENT_INFO, "recorder caught up", lag_ns / 1e9)

    def _flush(self, now_ns: int) -> None:
        assert self.writer is not None
        missed = self.stats.gap_missed(now_ns)
        try:
            self.writer.flush()
        except OSError as exc:
            self._write_failed(exc)
        self.stats.record(now_ns, time.monotonic_ns(), missed=missed)

    def _write_failed(self, exc: BaseException) -> None:
        if self.writer is not None:
            self.writer.counters.inc("write_errors")
        if not self.error:
            self.error = f"{type(exc).__name__}: {exc}"
            print(f"[recorder] write error: {self.error}", file=sys.stderr, flush=True)
        self.state = "degraded"

    # -- lifecycle --------------------------------------------------------------
    def extra_counters(self) -> dict[str, int]:
        w = self.writer
        wc = w.counters.as_dict() if w is not None else {}
        backlog = max(0, self.received - self.consumed - self.dropped)
        self.queue_peak = max(self.queue_peak, backlog)
        peak, self.lag_peak_ns = self.lag_peak_ns, self.lag_ns  # the peak of this diagnostics period
        return {
            "received": self.received,
            "consumed": self.consumed,  # samples taken off the queue (a batch is one sample, many written)
            "dropped": self.dropped,
            "excluded": self.excluded,
            "backlog": backlog,
            "backlog_peak": self.queue_peak,
            "lag_ms": self.lag_ns // 1_000_000,
            "lag_peak_ms": peak // 1_000_000,
            **wc,
        }

    def on_shutdown(self) -> None:
        if self._sub is not None:
            with contextlib.suppress(Exception):  # already closed with the session
                self._sub.undeclare()
            self._sub = None
        self._queue.put(_STOP)
        self._drain_wake.set()
        if self._writer_thread is not None:
            self._writer_thread.join(timeout=30.0)
        if self.verbose and self.writer is not None:
            c = self.extra_counters()
            files = ", ".join(str(p) for p in self.writer.files)
            print(
                f"[recorder] received {c['received']} written {c['written']} dropped {c['dropped']} -> {files}",
                flush=True,
            )

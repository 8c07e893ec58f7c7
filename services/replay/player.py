"""Replay logic without Zenoh: topic selection, key remapping, the playback schedule, the clock.

Kept apart from the service so tests drive it with a fake clock and a list
as the "bus" (Drake-style: the step is callable without wall-clock time).
"""

from __future__ import annotations

import dataclasses
import fnmatch
import math
import re
import threading
import time
from collections.abc import Callable, Iterable, Iterator

from shared.counters import Counters
from shared.mcap_io import McapFile, RecordedMessage, header_of

REGEX_PREFIX = "re:"


def compile_pattern(pattern: str) -> re.Pattern[str]:
    """A glob (``digit/state/*``; ``*`` also crosses ``/``) or, with the ``re:`` prefix, a regex (full match)."""
    if pattern.startswith(REGEX_PREFIX):
        try:
            return re.compile(pattern[len(REGEX_PREFIX) :])
        except re.error as exc:
            raise ValueError(f"bad regex {pattern!r}: {exc}") from None
    return re.compile(fnmatch.translate(pattern))


class TopicFilter:
    """Include (any match; empty = all) minus exclude (any match)."""

    def __init__(self, include: Iterable[str] = (), exclude: Iterable[str] = ()) -> None:
        self.include = [compile_pattern(p) for p in include]
        self.exclude = [compile_pattern(p) for p in exclude]

    def __call__(self, topic: str) -> bool:
        if self.include and not any(p.fullmatch(topic) for p in self.include):
            return False
        return not any(p.fullmatch(topic) for p in self.exclude)


def parse_remap(text: str) -> tuple[str, str]:
    src, sep, dst = text.partition("=")
    if not sep or not src.strip("/"):
        raise ValueError(f"--remap {text!r}: expected FROM=TO key prefixes, e.g. digit/=replay/")
    return src, dst


class Remapper:
    """Key prefix remapping on segment boundaries: ``digit`` or ``digit/`` maps ``digit/x`` but not ``digitX/x``."""

    def __init__(self, rules: Iterable[tuple[str, str]] = ()) -> None:
        self.rules = [(src.rstrip("/"), dst.rstrip("/")) for src, dst in rules]
        self._cache: dict[str, str] = {}

    def __call__(self, key: str) -> str:
        out = self._cache.get(key)
        if out is None:
            out = key
            for src, dst in self.rules:
                if key == src or key.startswith(src + "/"):
                    rest = key[len(src) :].lstrip("/")
                    out = f"{dst}/{rest}" if dst and rest else (dst or rest)
                    break
            self._cache[key] = out
        return out


@dataclasses.dataclass(frozen=True)
class PlayOptions:
    rate: float = 1.0
    start_offset_s: float = 0.0
    duration_s: float | None = None
    loop: bool = False
    include: tuple[str, ...] = ()
    exclude: tuple[str, ...] = ()
    remap: tuple[tuple[str, str], ...] = ()
    clock_hz: float = 100.0  # 0: no clock topic

    def validate(self) -> None:
        if not (self.rate > 0 and math.isfinite(self.rate)):
            raise ValueError(f"--rate must be a positive finite factor, got {self.rate}")
        if not (self.start_offset_s >= 0 and math.isfinite(self.start_offset_s)):
            raise ValueError(f"--start-offset must be >= 0 seconds, got {self.start_offset_s}")
        if self.duration_s is not None and not (self.duration_s > 0 and math.isfinite(self.duration_s)):
            raise ValueError(f"--duration must be > 0 seconds, got {self.duration_s}")
        if not (self.clock_hz >= 0 and math.isfinite(self.clock_hz)):
            raise ValueError(f"--clock-hz must be >= 0, got {self.clock_hz}")
        for p in (*self.include, *self.exclude):
            compile_pattern(p)


class BagClock:
    """Maps wall (monotonic) time to bag time and recorded sim time, for the clock topic.

    Sim time comes from the headers being replayed (the most recent non-zero
    ``sim_time_s``, advanced by bag time since), else bag seconds since the
    start of the recording. It never goes back within a segment: bag time is the
    recorder's receive time, which jitters against the sim's own time (a message
    logged 5 ms late moved the extrapolated clock back by 5 ms), so it holds instead.
    """

    def __init__(self, bag_origin_ns: int) -> None:
        self.bag_origin_ns = bag_origin_ns
        self._lock = threading.Lock()
        self._seg_bag_ns = bag_origin_ns
        self._seg_wall_ns = 0
        self._rate = 1.0
        self._sim_s = 0.0
        self._sim_bag_ns = 0
        self._last_sim_s = -math.inf  # the last sim time handed out in this segment
        self.running = False

    def start_segment(self, bag_ns: int, wall_ns: int, rate: float) -> None:
        with self._lock:
            self._seg_bag_ns, self._seg_wall_ns, self._rate = bag_ns, wall_ns, rate
            self._sim_bag_ns = 0
            self._last_sim_s = -math.inf  # a seek or loop may legitimately go back
            self.running = True

    def saw(self, bag_ns: int, sim_time_s: float) -> None:
        if sim_time_s > 0.0:
            self._sim_s, self._sim_bag_ns = sim_time_s, bag_ns  # two stores, read as a pair under the GIL

    def bag_now_ns(self, wall_ns: int) -> int:
        with self._lock:
            return self._seg_bag_ns + int((wall_ns - self._seg_wall_ns) * self._rate)

    def sim_time_s(self, wall_ns: int) -> float:
        bag = self.bag_now_ns(wall_ns)
        sim_s, at = self._sim_s, self._sim_bag_ns
        now_s = sim_s + max(0, bag - at) / 1e9 if at else (bag - self.bag_origin_ns) / 1e9
        if now_s < self._last_sim_s:
            now_s = self._last_sim_s
        self._last_sim_s = now_s
        return now_s

    @property
    def rate(self) -> float:
        return self._rate


class Player:
    """Publishes a file's messages on schedule: wall = segment start + (log_time - first) / rate."""

    def __init__(
        self,
        mcap: McapFile,
        opts: PlayOptions,
        publish: Callable[[str, str, bytes], None],
        *,
        clock_ns: Callable[[], int] = time.monotonic_ns,
        wait: Callable[[float], bool] | None = None,
    ) -> None:
        opts.validate()
        self.mcap = mcap
        self.opts = opts
        self.publish = publish
        self.remap = Remapper(opts.remap)
        selected = TopicFilter(opts.include, opts.exclude)
        self.topics = [t for t in mcap.topics if selected(t)]
        first, last = mcap.time_range_ns
        self.first_ns = first
        self.start_ns = first + int(opts.start_offset_s * 1e9)
        self.end_ns = last + 1 if opts.duration_s is None else self.start_ns + int(opts.duration_s * 1e9)
        self.clock = BagClock(first)
        self.counters = Counters("published", "loops", "bytes", "publish_errors", "late_max_us")
        self._clock_ns = clock_ns
        self._stop = threading.Event()
        self._wait = wait or self._stop.wait

    def stop(self) -> None:
        self._stop.set()

    def messages(self) -> Iterator[RecordedMessage]:
        """The selected messages of one pass, in log-time order (McapReadError on corrupt data)."""
        if not self.topics:
            return iter(())
        return self.mcap.messages(self.topics, self.start_ns, self.end_ns)

    def play_once(self) -> int:
        """One pass over the selection; returns messages published. Stops early on ``stop()``."""
        rate = self.opts.rate
        now = self._clock_ns
        seg_wall = now()
        self.clock.start_segment(self.start_ns, seg_wall, rate)
        c = self.counters
        n = 0
        for m in self.messages():
            if self._stop.is_set():
                break
            target = seg_wall + int((m.log_time_ns - self.start_ns) / rate)
            delay = target - now()
            if delay > 0 and self._wait(delay / 1e9):
                break  # stop() while waiting
            late_us = (now() - target) / 1e3
            c.peak("late_max_us", int(late_us))
            h = header_of(m.data) if m.schema_name else None
            if h is not None:
                self.clock.saw(m.log_time_ns, h.sim_time_s)
            try:
                self.publish(self.remap(m.topic), m.zenoh_encoding, m.data)
            except Exception:  # noqa: BLE001 - one bad publish is counted, the replay goes on
                c.inc("publish_errors")
                continue
            n += 1
            c.inc("published")
            c.inc("bytes", len(m.data))
        c.inc("loops")
        return n

    def play(self) -> None:
        while not self._stop.is_set():
            if self.play_once() == 0 or not self.opts.loop:
                break  # an empty selection must not spin in --loop

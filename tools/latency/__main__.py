"""Latency tool: per-service loop figures and end-to-end chains, from a log or live.

    python -m tools.latency --mcap FILE.mcap [--namespace NS] [--json] [--png OUT.png | --no-png]
    python -m tools.latency --live --namespace NS --duration S [--router EP]
    options: --chain 'state/robot -> cmd/joint' (repeatable; replaces the configured chains),
             --config TOML, --end-time receive|stamp,
             --clock-offset SERVICE=NS (repeat) / --sync-clocks (live): services on another host,
             whose stamps are another clock (shared/clock_sync.py; chains then use mapped stamps);
             a recording carries the recorder's own measurements, used when none are given

Exit status: 0 report written, 1 unreadable input (one line on stderr), 2 usage/config error.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import sys
import threading
import time
from collections.abc import Iterator
from pathlib import Path

from services.recorder.writer import CLOCK_OFFSETS_METADATA
from shared.config import ConfigError, load_dataclass
from shared.mcap_io import CLOCK_METADATA, McapFile, McapReadError
from shared.transport import Bus, TransportError
from tools.latency.analysis import Analyzer, Observation
from tools.latency.config import CONFIG_PATH, END_TIMES, LatencyConfig, parse_chain
from tools.latency.report import histogram_png, text_report


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="python -m tools.latency", description=__doc__.splitlines()[0])
    src = ap.add_mutually_exclusive_group(required=True)
    src.add_argument("--mcap", type=Path, help="analyse a recorded MCAP")
    src.add_argument("--live", action="store_true", help="capture <ns>/** live for --duration seconds")
    ap.add_argument("--namespace", default=None, help="robot namespace (default: from the file / 'digit')")
    ap.add_argument("--duration", type=float, default=10.0, help="live capture length in seconds")
    ap.add_argument("--config", type=Path, default=CONFIG_PATH, help=f"chains TOML (default {CONFIG_PATH})")
    ap.add_argument("--chain", action="append", default=[], metavar="SPEC", help="a chain, e.g. 'a/b -> c/d'")
    ap.add_argument("--end-time", choices=END_TIMES, default=None, help="chain end: receive (default) or stamp")
    ap.add_argument("--json", action="store_true", help="print the report as JSON")
    ap.add_argument("--png", type=Path, default=None, help="histogram PNG path (default next to the input)")
    ap.add_argument("--no-png", action="store_true")
    ap.add_argument(
        "--clock-offset",
        action="append",
        default=[],
        metavar="SERVICE=NS",
        help="that service's CLOCK_MONOTONIC minus the receive clock's, for a service on another host (repeat)",
    )
    ap.add_argument(
        "--sync-clocks",
        action="store_true",
        help="live: measure every alive service's clock offset first (round trips, shared/clock_sync.py)",
    )
    ap.add_argument("--zenoh-config", default=None)
    ap.add_argument("--router", default=None)
    return ap


def mcap_observations(f: McapFile) -> Iterator[Observation]:
    for m in f.messages():
        yield Observation(m.topic, m.zenoh_encoding, m.data, m.log_time_ns)


def infer_namespace(f: McapFile) -> str:
    ns = f.metadata().get(CLOCK_METADATA, {}).get("namespace")
    if ns:
        return ns
    heads: dict[str, int] = {}
    for t in f.topics:
        heads[t.split("/", 1)[0]] = heads.get(t.split("/", 1)[0], 0) + 1
    return max(heads, key=heads.get) if heads else "digit"


def recorded_offsets(f: McapFile) -> dict[str, int]:
    """Clock offsets the recorder measured (``digitnav.clock_offsets``: every alive service's
    clock minus the log time's), {} if it made none."""
    out = {}
    for service, text in f.metadata().get(CLOCK_OFFSETS_METADATA, {}).items():
        try:
            out[service] = int(text.split()[0])
        except (ValueError, IndexError):
            continue  # a damaged record is no offset
    return out


def parse_offsets(items: list[str]) -> dict[str, int]:
    out = {}
    for item in items:
        name, sep, value = item.partition("=")
        try:
            out[name] = int(value)
        except ValueError:
            sep = ""
        if not sep or not name:
            raise ValueError(f"--clock-offset: expected SERVICE=NANOSECONDS, got {item!r}")
    return out


def capture_live(args: argparse.Namespace, namespace: str, offsets: dict[str, int] | None = None) -> list[Observation]:
    """Capture for ``args.duration``; with ``--sync-clocks`` first fill ``offsets`` for every
    alive service (those that do not answer are left out and said so)."""
    captured: list[Observation] = []
    lock = threading.Lock()
    now = time.monotonic_ns
    bus = Bus("latency", namespace=namespace, config=args.zenoh_config, router=args.router)
    if args.sync_clocks and offsets is not None:
        for service in sorted(bus.alive_services()):
            try:
                off = bus.clock_offset(service)
            except ValueError as exc:
                print(f"latency: {exc}", file=sys.stderr)
                continue
            offsets[service] = off.offset_ns
            print(f"clock {service}: {off.offset_ns / 1e6:+.3f} ms (+- {off.rtt_ns / 2e6:.3f} ms)", file=sys.stderr)

    def on_sample(sample) -> None:  # noqa: ANN001 - zenoh.Sample
        obs = Observation(str(sample.key_expr), str(sample.encoding), sample.payload.to_bytes(), now())
        with lock:
            captured.append(obs)

    try:
        bus.raw_subscribe(f"{bus.namespace}/**", on_sample)
        time.sleep(args.duration)
    finally:
        bus.close()
    with lock:
        return list(captured)


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    try:
        cfg = load_dataclass(args.config, LatencyConfig)
        if args.chain:
            cfg = dataclasses.replace(cfg, chains=[parse_chain(s) for s in args.chain])
        if args.end_time:
            cfg = dataclasses.replace(cfg, end_time=args.end_time)
        if args.live and not (args.duration > 0 and math.isfinite(args.duration)):
            raise ValueError(f"--duration must be > 0, got {args.duration}")
        offsets = parse_offsets(args.clock_offset)
    except (ConfigError, ValueError) as exc:
        print(f"latency: {exc}", file=sys.stderr)
        return 2
    try:
        if args.mcap:
            with McapFile(args.mcap) as f:
                namespace = args.namespace or infer_namespace(f)
                if not offsets:  # the recorder's own measurements, if it made them
                    offsets = recorded_offsets(f)
                an = Analyzer(namespace, cfg, offsets).feed(mcap_observations(f))
            source = str(args.mcap)
            default_png = args.mcap.with_suffix(".latency.png")
        else:
            namespace = (args.namespace or "digit").strip("/")
            observed = capture_live(args, namespace, offsets)
            an = Analyzer(namespace, cfg, offsets).feed(observed)
            source = f"live {args.duration:g} s"
            default_png = Path("logs") / f"latency_{namespace}_{time.strftime('%Y-%m-%d_%H-%M-%S')}.png"
    except McapReadError as exc:
        print(f"latency: {exc}", file=sys.stderr)
        return 1
    except TransportError as exc:
        print(f"latency: {exc}", file=sys.stderr)
        return 1
    rep = an.report()
    chains = rep.pop("_chains")
    png = None
    if not args.no_png:
        try:
            png = histogram_png(chains, args.png or default_png, f"{source} ({namespace})")
        except OSError as exc:
            print(f"latency: cannot write PNG: {exc.strerror}", file=sys.stderr)
    rep["png"] = str(png) if png else None
    if args.json:
        print(json.dumps(rep, indent=1))
    else:
        print(text_report(rep, source))
        if png:
            print(f"\nhistogram: {png}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""Episode digest: one sha256 per recorded episode; equal digests = the same messages.

    python -m tools.digest PATH [PATH ...] [--topics] [--json]

PATH is an MCAP file or an episode folder (every *.mcap in it, by name). With two or more, each
is compared with the first and the topics that differ are named. What the digest covers and
leaves out: shared/digest.py.

Exit status: 0 one log, or all agree; 1 they differ; 2 an unreadable path or a usage error
(one line on stderr).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from shared.digest import EpisodeDigest, episode_digest
from shared.mcap_io import McapReadError


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="python -m tools.digest", description=__doc__.splitlines()[0])
    ap.add_argument("paths", nargs="+", type=Path, metavar="PATH", help="an MCAP file or an episode folder")
    ap.add_argument("--topics", action="store_true", help="print each log's per-topic table")
    ap.add_argument("--json", action="store_true", help="print the digests (with topics) and the comparison as JSON")
    return ap


def topic_table(d: EpisodeDigest) -> str:
    width = max((len(t) for t in d.topics), default=5)
    lines = [f"  {'topic':<{width}}  {'messages':>8}  sha256"]
    lines += [f"  {t:<{width}}  {n:>8}  {h[:16]}" for t, (n, h) in sorted(d.topics.items())]
    return "\n".join(lines)


def summary(path: Path, d: EpisodeDigest) -> str:
    bad = f", {d.undecodable} undecodable" if d.undecodable else ""
    return f"{d.hex}  {path}  ({d.messages} messages, {len(d.topics)} topics{bad})"


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    digests: list[EpisodeDigest] = []
    for path in args.paths:
        try:
            digests.append(episode_digest(path))
        except McapReadError as exc:
            print(f"digest: {exc}", file=sys.stderr)
            return 2
    first = digests[0]
    diffs = {str(p): first.diff(d) for p, d in zip(args.paths[1:], digests[1:]) if d.hex != first.hex}
    agree = not diffs
    if args.json:
        logs = [
            {
                "path": str(p),
                "sha256": d.hex,
                "short": d.short,
                "messages": d.messages,
                "undecodable": d.undecodable,
                "topics": {t: {"messages": n, "sha256": h} for t, (n, h) in sorted(d.topics.items())},
            }
            for p, d in zip(args.paths, digests)
        ]
        print(json.dumps({"logs": logs, "agree": agree, "differences": diffs}, indent=1))
        return 0 if agree else 1
    for path, d in zip(args.paths, digests):
        print(summary(path, d))
        if args.topics:
            print(topic_table(d))
    if len(digests) > 1:
        if agree:
            print(f"all {len(digests)} logs agree: {first.short}")
        else:
            print(f"logs differ ({len(diffs)} of {len(digests) - 1} against {args.paths[0]}):")
            for path, lines in diffs.items():
                print(f"  {path}:")
                for line in lines:
                    print(f"    {line}")
    return 0 if agree else 1


if __name__ == "__main__":
    sys.exit(main())

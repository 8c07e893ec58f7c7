"""Run one episode of a sweep again from its stored spec, and check it reproduces its digest.

    python -m tools.evaluate --rerun DIR [--episode N] [--realtime] [--out OUT]

DIR is a sweep's folder (its ``results.jsonl``: each row stores the ``EpisodeSpec`` it ran and
its episode digest). Without ``--episode`` the episodes are listed with their numbers. The
episode runs again in lockstep into OUT (default ``DIR/rerun-<episode>``) and its digest is
compared with the stored one; where they differ and the original log is still there, the topics
that differ are named. ``--realtime`` then runs the same spec in real time too and prints both
outcomes side by side (a real-time run is not expected to reproduce the digest).

Exit status: 0 the digest reproduced, 1 it did not, 2 a usage error or an unreadable sweep.
"""

from __future__ import annotations

import dataclasses
import json
import sys
from pathlib import Path

from shared.digest import episode_digest
from shared.mcap_io import McapReadError
from tools.demo.episode import EpisodeResult, EpisodeSpec, run_episode


def load_rows(sweep: Path) -> list[dict]:
    """The rows of ``sweep/results.jsonl`` in file order (ValueError: missing or damaged)."""
    path = sweep / "results.jsonl" if sweep.is_dir() else sweep
    if not path.is_file():
        raise ValueError(f"{path}: no such file (a sweep folder holds results.jsonl)")
    rows = []
    for n, line in enumerate(path.read_text().splitlines(), 1):
        if not line.strip():
            continue
        try:
            row = json.loads(line)
        except ValueError:
            raise ValueError(f"{path}:{n}: not a JSON line") from None
        if not isinstance(row, dict):
            raise ValueError(f"{path}:{n}: not a JSON object")
        rows.append(row)
    return rows


def listing(rows: list[dict]) -> str:
    lines = [f"{'#':>4}  {'episode':40s} {'end':10s} digest"]
    for i, r in enumerate(rows):
        name = Path(r.get("log_dir", "")).name or "?"
        lines.append(f"{i:4d}  {name:40s} {r.get('end_reason', '?'):10s} {str(r.get('digest', ''))[:16] or '-'}")
    return "\n".join(lines)


def outcome(r: EpisodeResult) -> str:
    ttg = f"{r.time_to_goal_s:.2f} s" if r.time_to_goal_s is not None else "-"
    return (
        f"{r.mode:9s} end {r.end_reason:10s} time to goal {ttg:>8s}  closest {r.min_distance_m:.3f} m  "
        f"falls {r.falls}  contacts {len(r.contacts)}  wall {r.wall_time_s:.1f} s  digest {r.digest[:16] or '-'}"
    )


def rerun(sweep: Path, episode: int | None, realtime: bool, out: Path | None) -> int:
    try:
        rows = load_rows(sweep)
    except ValueError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    if episode is None:
        print(listing(rows))
        return 0
    if not 0 <= episode < len(rows):
        print(f"error: --episode {episode}: the sweep has episodes 0..{len(rows) - 1}", file=sys.stderr)
        return 2
    row = rows[episode]
    if not isinstance(row.get("spec"), dict) or not row["spec"]:
        print(f"error: episode {episode} stores no spec (a sweep run before rows stored them)", file=sys.stderr)
        return 2
    try:
        spec = EpisodeSpec.from_dict(row["spec"])
    except (TypeError, ValueError) as exc:
        print(f"error: episode {episode}: its stored spec does not load: {exc}", file=sys.stderr)
        return 2
    want = str(row.get("digest", ""))
    name = Path(row.get("log_dir", "")).name or f"episode{episode}"
    base = out or (sweep if sweep.is_dir() else sweep.parent) / f"rerun-{name}"
    spec = dataclasses.replace(spec, namespace="")
    print(f"[rerun] episode {episode} ({name}), stored digest {want or '-'}", flush=True)
    again, _ = run_episode(spec, base / "lockstep")
    print(outcome(again))
    same = bool(want) and again.digest == want
    if same:
        print(f"[rerun] digest reproduced: {again.digest}")
    else:
        print(f"[rerun] digest NOT reproduced: stored {want or '-'}, now {again.digest or '-'}")
        original = row.get("log_dir", "")
        if original and Path(original).is_dir():
            try:
                for line in episode_digest(original).diff(episode_digest(again.log_dir)):
                    print(f"  {line}")
            except McapReadError as exc:
                print(f"  (cannot compare topics: {exc})")
    if realtime:
        rt, _ = run_episode(dataclasses.replace(spec, mode="realtime"), base / "realtime")
        print(outcome(rt))
    return 0 if same else 1

"""Offline look at one episode's MCAP: a per-step table of gait status and step commands.

    python -m tools.demo.analyse logs/demo-.../x.mcap [--steps] [--paths] [--events]

Per step (one line per touchdown): sim time, step index, stance foot, CoM, CoM speed along the
heading, heading, and the last step command that was for this step (mode, v, dtheta, flags), so a
fall or an oscillation can be traced to its inputs without re-running the stack.
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

from shared import msgs
from shared.mcap_io import McapFile, decode


def load(path: Path) -> dict[str, list]:
    """Decoded messages per relative topic ('gait/status', 'plan/step', ...), in log order."""
    out: dict[str, list] = {}
    with McapFile(path) as f:
        for m in f.messages():
            rel = m.topic.split("/", 1)[1] if "/" in m.topic else m.topic
            if rel in ("state/robot", "cmd/joint", "viz/scene"):
                continue
            d = decode(m)
            if d is not None:
                out.setdefault(rel, []).append(d)
    return out


def step_table(data: dict[str, list]) -> list[str]:
    cmds: dict[int, msgs.StepCommand] = {}
    n_cmd: dict[int, int] = {}
    for s in data.get("plan/step", []):
        cmds[s.for_step_index] = s
        n_cmd[s.for_step_index] = n_cmd.get(s.for_step_index, 0) + 1
    lines = ["   t_s  step ft  mode    com_x   com_y  v_sag  head_deg |  cmd: mode  v_end  dth_deg  n  flags"]
    last = None
    for g in data.get("gait/status", []):
        if g.step_index == last:
            continue
        last = g.step_index
        c, s = math.cos(g.heading_rad), math.sin(g.heading_rad)
        v = g.com_velocity_mps[0] * c + g.com_velocity_mps[1] * s if len(g.com_velocity_mps) == 3 else float("nan")
        cx, cy = (g.com_position_m[0], g.com_position_m[1]) if len(g.com_position_m) == 3 else (math.nan,) * 2
        cmd = cmds.get(g.step_index)
        ctext = ""
        if cmd is not None:
            flags = ("I" if cmd.infeasible else "") + ("B" if cmd.barrier_active else "")
            ctext = (
                f"{msgs.StepMode.Name(cmd.mode)[5:]:>10s} {cmd.sagittal_velocity_mps:6.2f} "
                f"{math.degrees(cmd.heading_change_rad):7.1f} {n_cmd[g.step_index]:2d}  {flags}"
            )
        lines.append(
            f"{g.header.sim_time_s:6.2f} {g.step_index:5d} {msgs.Foot.Name(g.stance_foot)[5:6]:>2s} "
            f"{msgs.GaitMode.Name(g.mode)[5:]:>5s} {cx:7.3f} {cy:7.3f} {v:6.2f} "
            f"{math.degrees(g.heading_rad):8.1f} | {ctext}"
        )
    return lines


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("mcap", type=Path)
    ap.add_argument("--paths", action="store_true", help="print every planner path")
    ap.add_argument("--events", action="store_true", help="print sim events (except contacts)")
    args = ap.parse_args(argv)
    data = load(args.mcap)
    print("\n".join(step_table(data)))
    if args.paths:
        for p in data.get("plan/path", []):
            pts = " ".join(f"({x:.2f},{y:.2f})" for x, y in zip(p.x_m, p.y_m))
            print(f"path t={p.header.sim_time_s:6.2f}: {pts}")
    if args.events:
        for e in data.get("events/sim", []):
            if e.type != msgs.EventType.EVENT_CONTACT:
                print(f"event t={e.header.sim_time_s:6.2f} {msgs.EventType.Name(e.type)} {e.text} {e.value:.3f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

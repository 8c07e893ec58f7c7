"""Attacks on the running stack, as a hostile or buggy peer would send them (issue 14's table).

    python -m tools.attack [--attacks all|name,...] [--mode realtime|lockstep] [--out DIR]

Each attack is one demo episode (head_on, real time, the sim <-> WBC pair over Zenoh so that a
peer on the bus can reach it; over the low-level link the kernel already refuses strangers). After
``--after`` simulation seconds an intruder session in the same namespace sends the attack; the
episode then runs to its end. Reported per attack: messages sent, the target's drop counters by
reason, how many real inputs the target refused, commands applied, gait and plan resets, and
whether the robot fell or reached its goal. ``attacks.json`` and ``attacks.md`` in ``--out``.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
import threading
import time
from collections.abc import Callable
from pathlib import Path

from shared import msgs, topics
from shared.msgs.bounds import minimal_message
from shared.transport import Bus, encoding_for
from tools.demo import episode
from tools.demo.episode import EpisodeSpec, free_port, run_episode

U64 = 2**64 - 1


def _state(tick: int = 0, seq: int = 0, source: str = "sim") -> msgs.RobotState:
    m = minimal_message(msgs.RobotState)  # the right shape: only the ordering is hostile
    m.tick = tick
    m.gt_base_quat_wxyz[0] = 1.0
    m.gt_base_position_m[2] = 1.0
    m.header.seq, m.header.source = seq, source
    return m


def _raw(bus: Bus, topic: topics.Topic, schema: str | None = None):
    return bus.session.declare_publisher(bus.key(topic.key), encoding=encoding_for(schema or topic.schema))


@dataclasses.dataclass(frozen=True)
class Attack:
    name: str
    what: str  # the row of the table
    target: str  # the service whose counters tell the story
    send: Callable[[Bus], int]  # sends the attack, returns messages sent


def forged_huge_seq_state(bus: Bus) -> int:
    pub = _raw(bus, topics.ROBOT_STATE)
    pub.put(_state(seq=U64).SerializeToString())
    return 1


def forged_huge_seq_command(bus: Bus) -> int:
    pub = _raw(bus, topics.JOINT_COMMAND)
    m = msgs.JointCommand(torque_nm=[0.0] * 20)
    m.header.seq, m.header.source = U64, "wbc"
    pub.put(m.SerializeToString())
    return 1


def fake_restart_states(bus: Bus) -> int:
    pub = _raw(bus, topics.ROBOT_STATE)
    for _ in range(30):
        pub.put(_state(tick=0, seq=1).SerializeToString())
        time.sleep(0.01)
    return 30


def mislabelled_state_as_command(bus: Bus) -> int:
    pub = _raw(bus, topics.JOINT_COMMAND)
    s = _state(tick=10**6, seq=1, source="wbc")
    s.joint_position_rad[:] = [5.0] * 20  # "torques" of 5 N m if it decoded as a command
    for _ in range(20):
        pub.put(s.SerializeToString())
        s.header.seq += 1
        time.sleep(0.01)
    return 20


def oversize_step_command(bus: Bus) -> int:
    pub = bus.publisher(topics.STEP_COMMAND)
    m = msgs.StepCommand(mode=msgs.StepMode.STEP_TRACK_PATH, sagittal_velocity_mps=0.3, for_step_index=10**6)
    m.horizon_x_m.extend([0.0] * 10**6)
    pub.publish(m)
    return 1


def empty_flood(bus: Bus) -> int:
    pub = _raw(bus, topics.GAIT)
    n, end = 0, time.monotonic() + 1.0
    while time.monotonic() < end:  # as fast as one Python thread can put: ~10 kHz here
        pub.put(b"")
        n += 1
    return n


ATTACKS = {
    a.name: a
    for a in (
        Attack("forged_seq_state", "RobotState, source sim, seq 2^64-1", "wbc", forged_huge_seq_state),
        Attack("forged_seq_command", "JointCommand, source wbc, seq 2^64-1", "sim", forged_huge_seq_command),
        Attack("fake_restart", "30 states with seq 1, tick 0", "wbc", fake_restart_states),
        Attack("mislabelled", "RobotState bytes published as JointCommand", "sim", mislabelled_state_as_command),
        Attack("oversize", "StepCommand with 10^6 horizon points", "wbc", oversize_step_command),
        Attack("flood", "1 s of empty GaitStatus at full speed", "mpc", empty_flood),
    )
}


def run_attack(attack: Attack, out: Path, mode: str, after_s: float, time_limit_s: float) -> dict:
    spec = EpisodeSpec(scenario="head_on", mode=mode, link=False, time_limit_s=time_limit_s,
                       namespace=f"atk{int(time.time() * 1000) % 10**8}")  # fmt: skip
    fired = threading.Event()
    sent = [0]
    # the episode's router port, chosen here so the intruder can join the episode's network
    port = episode.free_port()
    episode.free_port = lambda: port

    def progress(monitor) -> None:
        if not fired.is_set() and monitor.elapsed() >= after_s:
            fired.set()

            def go() -> None:
                with Bus("intruder", namespace=spec.namespace, router=f"tcp/127.0.0.1:{port}") as bus:
                    time.sleep(0.5)  # its publishers meet the subscribers
                    sent[0] = attack.send(bus)
                    time.sleep(0.5)

            threading.Thread(target=go, daemon=True).start()

    try:
        result, monitor = run_episode(spec, out / attack.name, progress=progress)
    finally:
        episode.free_port = free_port
    diag = getattr(monitor, "diag", {})

    def counters(svc: str) -> dict[str, int]:
        d = diag.get(svc)
        return {c.name: c.value for c in d.counters} if d else {}

    tc = counters(attack.target)
    drops = {k.split(":", 1)[1]: v for k, v in tc.items() if ":" in k and not k.startswith(("sent:", "deferred"))}
    wbc, sim, mpc = counters("wbc"), counters("sim"), counters("mpc")
    return {
        "attack": attack.name,
        "what": attack.what,
        "target": attack.target,
        "sent": sent[0],
        "target_drops": {k: v for k, v in drops.items() if v},
        "target_state": diag[attack.target].state if attack.target in diag else "",
        "wbc_commands_sent": wbc.get("sent:cmd/joint", 0),
        "sim_commands_applied": sim.get("commands_applied", 0),
        "gait_resets": wbc.get("sim_restarts", 0),
        "plan_resets": mpc.get("sim_restarts", 0),
        "fell": bool(result.falls),
        "goal": bool(result.goal_reached),
        "end_reason": getattr(result, "end_reason", ""),
    }


def table(rows: list[dict]) -> str:
    head = "| attack | target | sent | target's drops | gait / plan resets | commands applied | fell | goal |"
    lines = [head, "|---|---|---|---|---|---|---|---|"]
    for r in rows:
        drops = ", ".join(f"{k} {v}" for k, v in sorted(r["target_drops"].items())) or "-"
        lines.append(
            f"| {r['what']} | {r['target']} | {r['sent']} | {drops} | {r['gait_resets']} / {r['plan_resets']} | "
            f"{r['sim_commands_applied']} | {'yes' if r['fell'] else 'no'} | {'yes' if r['goal'] else 'no'} |"
        )
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--attacks", default="all", help=f"comma-separated: {', '.join(ATTACKS)}")
    ap.add_argument("--mode", choices=("realtime", "lockstep"), default="realtime")
    ap.add_argument("--after", type=float, default=5.0, help="attack after this many simulation seconds")
    ap.add_argument("--time-limit", type=float, default=30.0)
    ap.add_argument("--out", type=Path, default=None)
    args = ap.parse_args(argv)
    names = list(ATTACKS) if args.attacks == "all" else [a for a in args.attacks.split(",") if a]
    unknown = [n for n in names if n not in ATTACKS]
    if unknown:
        print(f"error: unknown attack(s) {', '.join(unknown)}; known: {', '.join(ATTACKS)}", file=sys.stderr)
        return 2
    out = args.out or Path("logs") / f"attacks-{time.strftime('%Y%m%d-%H%M%S')}"
    out.mkdir(parents=True, exist_ok=True)
    rows = []
    for name in names:
        rows.append(run_attack(ATTACKS[name], out, args.mode, args.after, args.time_limit))
        r = rows[-1]
        print(f"[attack] {name}: sent {r['sent']}, fell {r['fell']}, goal {r['goal']}, drops {r['target_drops']}")
    (out / "attacks.json").write_text(json.dumps(rows, indent=2))
    (out / "attacks.md").write_text(table(rows))
    print(table(rows))
    return 0


if __name__ == "__main__":
    sys.exit(main())

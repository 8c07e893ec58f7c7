"""Full control loop in real time: sim + wbc as two processes over Zenoh, walking.

The sim (real-time, 1 kHz, SCHED_FIFO where permitted) and the WBC run as
separate services; this process plays the MPC (a step command every 0.4 s:
walk straight at --speed) and listens to everything. Reported:
- state -> joint command latency: arrival of each JointCommand here minus the
  stamp of the RobotState that caused it (header cause_stamp_ns), i.e. what
  the sim sees, transport both ways plus the controller's compute;
- the sim's missed ticks (no fresh command for a tick) from its diagnostics;
- whether the robot fell, and how far it walked.

    ./stack bench-full_loop [--seconds 60] [--speed 0.4]
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))

from shared import msgs, topics  # noqa: E402
from shared.transport import ENV_ROUTER, Bus, free_loopback_port  # noqa: E402
from tools.demo.episode import cpu_share_between  # noqa: E402
from tools.launch.launcher import Launcher  # noqa: E402
from tools.launch.spec import LaunchSettings, LaunchSpec, ServiceSpec  # noqa: E402


def run(seconds: float, speed: float, log_dir: Path, pin: bool = False, listen_commands: bool = False) -> dict:
    port = free_loopback_port()
    endpoint = f"tcp/127.0.0.1:{port}"
    spec = LaunchSpec(
        launch=LaunchSettings(name="full_loop", shutdown_timeout_s=5.0),
        service=[
            ServiceSpec(
                name="router", module="services.router", args=["--listen", endpoint], wait_alive=False, ready_port=port
            ),
            ServiceSpec(
                name="sim",
                module="services.sim",
                args=["--realtime", "--set", "crowd.scenario=", "--set", f"max_sim_time_s={seconds + 30}"],
                cpus=[0] if pin else [],
            ),
            ServiceSpec(
                name="wbc", module="services.wbc", args=["--realtime"], cpus=[1] if pin else [], start_timeout_s=90.0
            ),
        ],
    )
    env = dict(os.environ)
    env[ENV_ROUTER] = endpoint
    namespace = f"fullloop{os.getpid()}"
    launcher = Launcher(spec, log_dir, namespace=namespace, env=env, quiet=True)
    launcher.start()
    bus = Bus("bench", namespace=namespace, router=endpoint)
    lat_ns: list[int] = []
    poses: list[msgs.BasePose] = []
    diag: dict[str, msgs.Diagnostics] = {}
    falls: list[msgs.Event] = []

    def on_cmd(cmd: msgs.JointCommand) -> None:
        lat_ns.append(time.monotonic_ns() - cmd.header.cause_stamp_ns)

    if listen_commands:  # off by default: a third 1 kHz subscriber costs the loop CPU on 2 cores
        bus.subscribe(topics.JOINT_COMMAND, on_cmd)
    bus.subscribe(topics.BASE_POSE, poses.append)
    bus.subscribe(topics.diagnostics("sim"), lambda d: diag.__setitem__("sim", d))
    bus.subscribe(topics.diagnostics("wbc"), lambda d: diag.__setitem__("wbc", d))
    bus.subscribe(topics.events("sim"), lambda e: falls.append(e) if e.type == msgs.EventType.EVENT_FALL else None)
    step_pub = bus.publisher(topics.STEP_COMMAND)
    time.sleep(1.0)
    cpu0 = (time.monotonic(), launcher.cpu_seconds())
    cmd = msgs.StepCommand(mode=msgs.StepMode.STEP_TRACK_PATH, sagittal_velocity_mps=speed, heading_change_rad=0.0)
    t_end = time.monotonic() + seconds + 3.0
    k = 0
    while time.monotonic() < t_end and not falls:
        cmd.for_step_index = k
        step_pub.publish(cmd)
        k += 1
        time.sleep(0.4)
    cpu1 = (time.monotonic(), launcher.cpu_seconds())
    sim_diag = diag.get("sim")
    wbc_diag = diag.get("wbc")
    bus.close()
    launcher.stop()
    lat = np.asarray(lat_ns[2000:], dtype=float) / 1e3  # skip start-up (stand, first steps)
    sim_lat = next((x for x in sim_diag.latencies if x.name == "state->cmd"), None) if sim_diag else None
    counters = {c.name: c.value for c in sim_diag.counters} if sim_diag else {}
    ticks = sim_diag.loop.cycles if sim_diag else 0
    x0 = poses[0].x_m if poses else 0.0
    res = {
        "seconds": seconds,
        "speed_cmd_mps": speed,
        "commands": int(lat.size),
        "latency_us": (
            {q: float(np.percentile(lat, p)) for q, p in (("p50", 50), ("p90", 90), ("p99", 99))}
            | {"max": float(lat.max())}
        )
        if lat.size
        else {},
        "sim_seen_latency_us": {
            "p50": sim_lat.p50_us,
            "p90": sim_lat.p90_us,
            "p99": sim_lat.p99_us,
            "max": sim_lat.max_us,
            "window": sim_lat.window,
        }
        if sim_lat
        else {},
        "sim_ticks": ticks,
        "sim_missed_commands": counters.get("missed_commands", 0),
        "sim_loop_missed_deadlines": sim_diag.loop.missed_deadlines if sim_diag else 0,
        "sim_period_p99_us": sim_diag.loop.period_p99_us if sim_diag else 0.0,
        "wbc_runtime_p50_us": wbc_diag.loop.runtime_p50_us if wbc_diag else 0.0,
        "wbc_runtime_p99_us": wbc_diag.loop.runtime_p99_us if wbc_diag else 0.0,
        "realtime_scheduling": bool(sim_diag and sim_diag.realtime_scheduling),
        "fell": bool(falls) or bool(poses and min(p.z_m for p in poses) < 0.6),
        "distance_walked_m": (poses[-1].x_m - x0) if poses else 0.0,
        "cpu_vcpu": cpu_share_between(cpu0, cpu1),
    }
    res["missed_pct"] = 100.0 * res["sim_missed_commands"] / max(ticks, 1)
    return res


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=60.0)
    ap.add_argument("--speed", type=float, default=0.4)
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--pin", action="store_true", help="sim on CPU 0, wbc on CPU 1")
    ap.add_argument("--listen-commands", action="store_true", help="also time commands in this process")
    args = ap.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        res = run(args.seconds, args.speed, Path(tmp), pin=args.pin, listen_commands=args.listen_commands)
    if args.json:
        print(json.dumps(res, indent=2))
        return 0
    lat = res["latency_us"]
    print(
        f"full loop, real time, {args.seconds:.0f} s walking at {args.speed} m/s "
        f"(SCHED_FIFO: {'yes' if res['realtime_scheduling'] else 'no'})"
    )
    sl = res["sim_seen_latency_us"]
    if sl:
        print(
            f"state -> joint command latency at the sim (last {sl['window']} commands): p50 {sl['p50']:.0f} us, "
            f"p90 {sl['p90']:.0f} us, p99 {sl['p99']:.0f} us (target <= 1000), max {sl['max']:.0f} us"
        )
    if lat:
        print(
            f"  same, seen by this 3rd process (n={res['commands']}): p50 {lat['p50']:.0f} us, p99 {lat['p99']:.0f} us"
        )
    print(
        f"sim ticks {res['sim_ticks']}, ticks without a fresh command {res['sim_missed_commands']} "
        f"({res['missed_pct']:.3f} %, target < 0.5 %), sim period p99 {res['sim_period_p99_us']:.0f} us"
    )
    print(
        f"wbc compute p50 {res['wbc_runtime_p50_us']:.0f} us, p99 {res['wbc_runtime_p99_us']:.0f} us; "
        f"fell: {res['fell']}; walked {res['distance_walked_m']:.2f} m"
    )
    cpu = res["cpu_vcpu"]
    print("CPU (vCPU): " + ", ".join(f"{k} {v:.2f}" for k, v in cpu.items()))
    return 0


if __name__ == "__main__":
    sys.exit(main())

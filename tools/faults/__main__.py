"""Fault injection: kill -9, SIGSTOP or restart each service while the robot walks (real time).

    python -m tools.faults [--services planner,mpc,wbc,recorder,sim] [--faults kill,stop,restart]
                              [--scenario head_on] [--after 5] [--observe 10] [--out logs/faults-...]

Per (service, fault): launch the stack, let the robot walk ``--after`` sim seconds,
inject the fault, observe ``--observe`` seconds, and report: how long until the
stack noticed (the first of: the launcher's heartbeat watchdog reporting the
service stalled, liveliness loss, the sim's damping fallback, the MPC's goal
fallback; SIGSTOP keeps the socket open, so only the heartbeat or a data-path
reaction sees it), what the robot did (fell / kept walking / stopped), whether a
restarted service rejoined, and for the recorder how many messages the recovered
log kept and how long before the kill its last one was logged (at most one chunk
= one flush period lost). Expected behaviour: docs/ARCHITECTURE.md "Failure behaviour".
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import os
import signal
import sys
import time
from pathlib import Path

from services.sim.scenario import load_scenario
from shared import msgs, topics
from shared.transport import ENV_ROUTER, Bus
from tools.demo.episode import EpisodeSpec, build_launch, free_port
from tools.launch.launcher import Launcher

FAULTS = ("kill", "stop", "restart")
SERVICES = ("planner", "mpc", "wbc", "recorder", "sim")
STOP_HOLD_S = 2.0


@dataclasses.dataclass
class FaultResult:
    service: str
    fault: str
    detected_ms: float | None = None
    detected_by: str = ""
    liveliness_ms: float | None = None
    fell: bool = False
    walked_after_m: float = 0.0
    moved_last_s_m: float | None = None  # base displacement over the last second observed
    rejoined: bool | None = None
    rejoin_s: float | None = None
    heartbeat_ms: float | None = None
    lost_window_ms: float | None = None  # recorder kill: kill time - last recovered message's log time
    mpc_fallback: bool = False
    mpc_fallback_ms: float | None = None  # first switch of the MPC to its goal fallback after the fault
    sim_damping: bool = False
    goal_reached: bool = False
    note: str = ""


class Watch:
    def __init__(self, bus: Bus, target: str) -> None:
        self.target = target
        self.t_lost: float | None = None
        self.t_back: float | None = None
        self.t_damping: float | None = None
        self.t_fallback: float | None = None
        self.t_stalled: float | None = None
        self.fell = False
        self.pose: msgs.BasePose | None = None
        self.inject_t: float | None = None
        self.fallback_before = False
        bus.watch_alive(self._alive)
        bus.subscribe(topics.events("sim"), self._event)
        bus.subscribe(topics.events("launcher"), self._supervisor)
        bus.subscribe(topics.BASE_POSE, self._pose)
        bus.subscribe(topics.STEP_COMMAND, self._step)

    def _alive(self, name: str, alive: bool) -> None:
        if name != self.target or self.inject_t is None:
            return
        now = time.monotonic()
        if not alive and self.t_lost is None:
            self.t_lost = now
        elif alive and self.t_lost is not None and self.t_back is None:
            self.t_back = now

    def _event(self, e: msgs.Event) -> None:
        if e.type == msgs.EventType.EVENT_FALL:
            self.fell = True
        damping_on = e.type == msgs.EventType.EVENT_MODE_CHANGE and e.value == 1.0
        if damping_on and self.inject_t is not None and self.t_damping is None:
            self.t_damping = time.monotonic()

    def _supervisor(self, e: msgs.Event) -> None:
        if self.inject_t is not None and self.t_stalled is None and e.text == f"stalled:{self.target}":
            self.t_stalled = time.monotonic()

    def _pose(self, p: msgs.BasePose) -> None:
        self.pose = p
        if p.z_m < 0.6:
            self.fell = True

    def _step(self, s: msgs.StepCommand) -> None:
        fallback = s.mode == msgs.StepMode.STEP_GOAL_FALLBACK
        if self.inject_t is None:
            self.fallback_before = fallback
        elif self.t_fallback is None and fallback and not self.fallback_before:
            self.t_fallback = time.monotonic()  # a switch to the fallback caused by the fault


def run_fault(service: str, fault: str, scenario: str, after_s: float, observe_s: float, out: Path) -> FaultResult:
    out.mkdir(parents=True, exist_ok=True)
    scen = load_scenario(scenario)
    spec = EpisodeSpec(scenario=scenario, mode="realtime", time_limit_s=after_s + observe_s + 30)
    port = free_port()
    env = dict(os.environ)
    env[ENV_ROUTER] = f"tcp/127.0.0.1:{port}"
    namespace = f"fault{os.getpid()}_{port}"
    launch = build_launch(spec, port, out, tuple(scen.robot.goal_m), scen.robot.goal_tolerance_m)
    policy = "on-failure" if fault == "restart" else "never"
    launch = dataclasses.replace(
        launch,
        service=[dataclasses.replace(s, restart=policy) if s.name == service else s for s in launch.service],
    )
    launcher = Launcher(launch, out, namespace=namespace, env=env, quiet=True)
    res = FaultResult(service=service, fault=fault)
    started_wall = time.time()
    launcher.start()
    bus = Bus("faults", namespace=namespace, router=env[ENV_ROUTER])
    watch = Watch(bus, service)
    goal = scen.robot.goal_m
    try:
        t_wait = time.monotonic() + 60
        while (watch.pose is None or watch.pose.header.sim_time_s < after_s) and time.monotonic() < t_wait:
            launcher.poll()
            time.sleep(0.05)
        x0 = (watch.pose.x_m, watch.pose.y_m) if watch.pose else (0.0, 0.0)
        mp = launcher.process(service)
        watch.inject_t = time.monotonic()
        if fault in ("kill", "restart"):
            mp.signal(signal.SIGKILL)
        else:
            mp.signal(signal.SIGSTOP)
        end = watch.inject_t + observe_s
        resumed = False
        x_last: tuple[float, float] | None = None
        while time.monotonic() < end:
            if x_last is None and watch.pose is not None and time.monotonic() >= end - 1.0:
                x_last = (watch.pose.x_m, watch.pose.y_m)
            if fault == "stop" and not resumed and time.monotonic() - watch.inject_t >= STOP_HOLD_S:
                mp.signal(signal.SIGCONT)
                resumed = True
            launcher.poll()
            time.sleep(0.02)
        if fault == "stop" and not resumed:
            mp.signal(signal.SIGCONT)
        p = watch.pose
        if p is not None:
            res.walked_after_m = math.hypot(p.x_m - x0[0], p.y_m - x0[1])
            if x_last is not None:
                res.moved_last_s_m = math.hypot(p.x_m - x_last[0], p.y_m - x_last[1])
            res.goal_reached = math.hypot(p.x_m - goal[0], p.y_m - goal[1]) <= scen.robot.goal_tolerance_m
    finally:
        bus.close()
        launcher.stop()
    # what counts as noticing: supervision (heartbeat watchdog, liveliness) for every service, and
    # the sim's damping fallback for the WBC (its own 20 ms command timeout). The MPC's goal
    # fallback is a reaction, reported apart: it also switches for reasons of its own.
    candidates = [("heartbeat", watch.t_stalled), ("liveliness", watch.t_lost)]
    if service == "wbc":
        candidates.append(("sim damping", watch.t_damping))
    first = min(((t, name) for name, t in candidates if t is not None), default=None)
    if first is not None:
        res.detected_ms = (first[0] - watch.inject_t) * 1e3
        res.detected_by = first[1]
    if watch.t_fallback is not None:
        res.mpc_fallback_ms = (watch.t_fallback - watch.inject_t) * 1e3
    res.liveliness_ms = None if watch.t_lost is None else (watch.t_lost - watch.inject_t) * 1e3
    res.heartbeat_ms = None if watch.t_stalled is None else (watch.t_stalled - watch.inject_t) * 1e3
    res.fell = watch.fell
    res.mpc_fallback = watch.t_fallback is not None
    res.sim_damping = watch.t_damping is not None
    if fault == "restart":
        res.rejoined = watch.t_back is not None
        res.rejoin_s = None if watch.t_back is None else watch.t_back - watch.inject_t
    if service == "recorder" and fault in ("kill", "restart"):
        res.note, res.lost_window_ms = _recover_note(out, int(watch.inject_t * 1e9), started_wall)
    return res


def _recover_note(out: Path, kill_ns: int, started_wall: float) -> tuple[str, float | None]:
    """Recover the killed recorder's file; how long before the kill its last message was logged.

    log_time is the recorder's CLOCK_MONOTONIC receive time, the clock of ``kill_ns``. With a
    forced chunk close every flush period, at most one period (+ one drain) may be missing.
    """
    from services.recorder.recover import RecoverError, recover
    from shared.mcap_io import McapFile

    # this run's files only (the output folder may hold earlier runs); the first is the killed one
    files = sorted(p for p in out.glob("*.mcap") if p.stat().st_mtime >= started_wall)
    if not files:
        return "no log", None
    try:
        rep = recover(files[0], out / "recovered.mcap")
    except RecoverError as exc:
        return f"recover failed: {exc}", None
    last_ns = max((m.log_time_ns for m in McapFile(out / "recovered.mcap").messages()), default=0)
    window_ms = (kill_ns - last_ns) / 1e6 if last_ns else None
    window = "-" if window_ms is None else f"{window_ms:.0f} ms"
    return f"killed recorder's log: {rep.messages} messages recovered, last one {window} before the kill", window_ms


def table(results: list[FaultResult]) -> str:
    lines = [
        "| service | fault | detected (ms) | by | heartbeat stall (ms) | liveliness lost (ms) | MPC fallback (ms) "
        "| fell | walked after (m) | rejoined (s) | note |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in results:
        det = "-" if r.detected_ms is None else f"{r.detected_ms:.0f}"
        live = "-" if r.liveliness_ms is None else f"{r.liveliness_ms:.0f}"
        beat = "-" if r.heartbeat_ms is None else f"{r.heartbeat_ms:.0f}"
        fb = "-" if r.mpc_fallback_ms is None else f"{r.mpc_fallback_ms:.0f}"
        rej = "-" if r.rejoined is None else (f"{r.rejoin_s:.1f}" if r.rejoined else "no")
        lines.append(
            f"| {r.service} | {r.fault} | {det} | {r.detected_by or '-'} | {beat} | {live} | {fb} | "
            f"{'YES' if r.fell else 'no'} | {r.walked_after_m:.2f} | {rej} | {r.note} |"
        )
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--services", default=",".join(SERVICES))
    ap.add_argument("--faults", default=",".join(FAULTS))
    ap.add_argument("--scenario", default="head_on")
    ap.add_argument("--after", type=float, default=5.0, help="inject after this many sim seconds")
    ap.add_argument("--observe", type=float, default=10.0)
    ap.add_argument("--out", type=Path, default=None)
    args = ap.parse_args(argv)
    out = args.out or Path("logs") / f"faults-{time.strftime('%Y%m%d-%H%M%S')}"
    results = []
    for svc in [s for s in args.services.split(",") if s]:
        for fault in [f for f in args.faults.split(",") if f]:
            if fault not in FAULTS:
                print(f"error: unknown fault {fault!r} (one of {FAULTS})", file=sys.stderr)
                return 2
            print(f"[faults] {svc}: {fault} ...", flush=True)
            r = run_fault(svc, fault, args.scenario, args.after, args.observe, out / f"{svc}-{fault}")
            results.append(r)
            print(f"[faults]   detected {r.detected_ms} ms by {r.detected_by or '-'}, fell {r.fell}", flush=True)
    text = table(results)
    (out / "faults.md").write_text(text)
    (out / "faults.json").write_text(json.dumps([dataclasses.asdict(r) for r in results], indent=2))
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())

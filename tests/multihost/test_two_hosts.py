"""The robot and the offboard computer as two hosts (Linux network namespaces, a delaying relay
between them, the offboard clock 1000 s ahead): the robot walks to its goal, and the offboard
recorder gets every BLOCK-class message. Skipped, saying why, where namespaces cannot be made."""

from __future__ import annotations

import json
import math
import shutil
import time
from pathlib import Path

import numpy as np
import pytest

from shared import msgs, topics
from shared.mcap_io import McapFile
from shared.transport import Bus
from tests.multihost import netns
from tests.multihost.harness import LinkSettings, TwoHostStack
from tools.demo.episode import EpisodeSpec
from tools.latency.__main__ import mcap_observations, recorded_offsets
from tools.latency.analysis import Analyzer
from tools.latency.config import LatencyConfig, parse_chain
from tools.soak.__main__ import account_recording

pytestmark = pytest.mark.slow


@pytest.fixture
def hosts():
    if shutil.which("unshare") is None:
        pytest.skip("needs unshare(1) for the offboard host's clock")
    try:
        h = netns.create()
    except netns.UnavailableError as exc:
        pytest.skip(f"cannot make network namespaces here: {exc}")
    yield h
    netns.remove(h)


def reached(goal: tuple[float, float], tol: float):
    """Done: a second after the goal, or (lockstep) the sim ended the episode and everything it
    sent has arrived; the caller checks that the goal was reached."""

    def done(m) -> bool:
        return (m.t_goal is not None and m.t_last - m.t_goal >= 1.0) or m.has_everything_from("sim")

    return done


def test_robot_walks_to_its_goal_across_two_hosts(hosts, tmp_path: Path) -> None:
    print(json.dumps(walk_across_two_hosts(hosts, tmp_path, "lockstep"), indent=1))


def walk_across_two_hosts(hosts: netns.TwoHosts, tmp_path: Path, mode: str) -> dict:
    """ci_short across the two hosts in ``mode``, checked; its figures (also the two-host demo,
    tests/multihost/demo.py)."""
    spec = EpisodeSpec(scenario="ci_short", mode=mode, time_limit_s=40.0, record=True)
    link = LinkSettings(delay_s=0.002, jitter_s=0.001, stall_every_s=5.0, stall_s=0.2)
    stack = TwoHostStack(hosts, spec, tmp_path / "two", link)
    try:
        stack.start()
        # the observer shares the robot's clock; the offboard host's reads 1000 s more
        clocks = {s: stack.bus.clock_offset(s) for s in ("sim", "wbc", "recorder", "planner", "mpc")}
        ok = stack.run_until(reached(stack.goal, stack.tolerance), timeout_s=300.0)
        m = stack.monitor
        ok = ok and m.t_goal is not None
        where = f"robot at {m.robot_xy[-1][1:] if m.robot_xy else None}, sim t {m.elapsed():.1f} s"
    finally:
        stack.stop()
    for s in ("sim", "wbc"):
        assert abs(clocks[s].offset_ns) <= clocks[s].rtt_ns // 2 + 1, clocks[s]
    for s in ("recorder", "planner", "mpc"):  # through the relay: within half a round trip of 1000 s
        assert abs(clocks[s].offset_ns - 1000e9) <= clocks[s].rtt_ns // 2 + 1, clocks[s]
    assert m.falls == 0, where
    assert ok, f"goal {stack.goal} not reached: {where}"
    assert m.min_dist > 0.55, "a collision"
    # the planning layers ran offboard, across the link: the robot followed their plans
    assert len(m.paths) > 10 and len(m.step_cmds) > 10
    assert stack.relay.stalls >= 1 and stack.relay.bytes > 0
    # nothing recorded is lost: every BLOCK-class message published on either host is in the MCAP
    res = account_recording(tmp_path / "two" / "recording", dict(m.diag), {}, m.elapsed(), 1, m.falls, {}, {})
    lost = {r["topic"]: r["lost"] for r in res.topics if r["lost"] and r["delivery"] == "block"}
    assert res.lost_block == 0, lost
    assert res.mcap_files, "the offboard recorder wrote nothing"
    # the offboard clock runs 1000 s ahead: a stamp compared across hosts would have made the
    # planner see the robot as stale forever (no paths) or the WBC drop every command
    assert stack.counters("wbc").get("step_commands_applied", 0) > 10
    # latency from the offboard recording (its log times: the recorder's clock), every stamp
    # mapped into that clock; without the offsets the same chains are off by the 1000 s
    ref = clocks["recorder"].offset_ns
    with McapFile(res.mcap_files[-1]) as mf:
        offsets = recorded_offsets(mf)  # what the recorder measured itself, written into the file
    for s in ("sim", "wbc", "planner", "mpc"):  # ... agrees with the observer's own view
        assert abs(offsets[s] - (clocks[s].offset_ns - ref)) < 20e6, (s, offsets[s], clocks[s])
    figures = chain_latencies(res.mcap_files, stack.namespace, offsets)
    naive = chain_latencies(res.mcap_files, stack.namespace, {})
    for name, (p50, p99, n) in figures.items():
        assert n > 5 and 0 < p50 <= p99 < 1e9, (name, figures[name])  # under a second, positive
    assert abs(naive["path->step->cmd"][0]) > 900e9  # the clock gap, not a latency
    sim_lat = next(lat for lat in m.diag["sim"].latencies if lat.name == "state->cmd")
    report = {
        "mode": mode,
        "link": link.describe(),
        "goal reached at sim s": round(m.t_goal - (m.t_start or 0.0), 2),
        "falls / collisions": (m.falls, m.collision_events),
        "closest person m": round(m.min_dist, 2),
        "clock offsets ms (to the robot)": {s: round(c.offset_ns / 1e6, 3) for s, c in clocks.items()},
        "state->cmd on the robot (sim-measured) p50 / p99 us": (sim_lat.p50_us, sim_lat.p99_us),
        **{f"{k} p50 / p99 ms": (round(v[0] / 1e6, 2), round(v[1] / 1e6, 2)) for k, v in figures.items()},
        "lost block / drop": (res.lost_block, res.lost_drop),
        "relay": {"chunks": stack.relay.chunks, "stalls": stack.relay.stalls},
    }
    (tmp_path / "two" / "figures.json").write_text(json.dumps(report, indent=1))
    assert math.isfinite(m.min_dist)
    return report


def chain_latencies(files: list[str], namespace: str, offsets: dict[str, int]) -> dict[str, tuple]:
    """p50, p99 (ns) and count of the end-to-end chains across the link, from the recording."""
    chains = [
        parse_chain("plan/path,plan:plan/step,plan:cmd/joint"),  # planner (offboard) -> torque (robot)
        parse_chain("state/robot,cause:gait/status,cause:plan/step"),  # robot -> MPC (offboard)
    ]
    names = ("path->step->cmd", "state->gait->step")
    cfg = LatencyConfig(chains=chains, end_time="stamp")
    an = Analyzer(namespace, cfg, offsets)
    for f in files:
        with McapFile(f) as mf:
            an.feed(mcap_observations(mf))
    out = {}
    for name, c in zip(names, chains):
        e2e = an.chain(c).end_to_end_ns
        out[name] = (float(np.percentile(e2e, 50)), float(np.percentile(e2e, 99)), len(e2e)) if len(e2e) else (0, 0, 0)
    return out


def test_offboard_link_down_for_2_s_robot_holds_then_planning_rejoins(hosts, tmp_path: Path) -> None:
    """The link drops for 2 s mid-walk (every connection reset, new ones refused): the robot,
    left without step commands, walks in place or stands and does not fall; the offboard
    services reconnect by themselves and the robot walks on to its goal; the recorder (offboard)
    says what it missed. In real time: in deterministic lockstep the sim would wait for the
    planning layers instead, so the robot is never left without them."""
    print(json.dumps(link_down_across_two_hosts(hosts, tmp_path, "realtime"), indent=1))


def link_down_across_two_hosts(hosts: netns.TwoHosts, tmp_path: Path, mode: str) -> dict:
    """The link-down run in ``mode``, checked; its figures (also tests/multihost/demo.py)."""
    spec = EpisodeSpec(scenario="ci_short", mode=mode, time_limit_s=60.0, record=True)
    stack = TwoHostStack(hosts, spec, tmp_path / "two", LinkSettings())
    outage_s = 2.0
    try:
        stack.start()
        m = stack.monitor
        assert stack.run_until(lambda mon: len(mon.footsteps) >= 6, timeout_s=200.0), "never walked"
        steps_before = len(m.step_cmds)
        t_cut_sim = m.t_last
        stack.relay.reset(outage_s)
        t_cut = time.monotonic()
        time.sleep(outage_s)
        # rejoined: a step command the MPC computed after the link came back reaches the robot
        rejoined = stack.run_until(
            lambda mon: any(t > t_cut_sim + 0.5 for t, _, _ in mon.step_cmds[steps_before:]), 60.0
        )
        rejoin_s = time.monotonic() - t_cut - outage_s
        modes = list(m.gait_modes)
        ok = stack.run_until(reached(stack.goal, stack.tolerance), timeout_s=300.0)
    finally:
        stack.stop()
    assert m.falls == 0
    assert rejoined, "the planning layers never came back"
    # during the outage the robot got no new step commands and fell back on its own
    held = [mode for t, mode in modes if t_cut_sim < t < t_cut_sim + outage_s + 1.0]
    held += [mode for t, mode in modes if t <= t_cut_sim][-1:]  # the mode it was in when the link fell
    assert ok, "goal not reached after the link came back"
    rec = stack.counters("recorder")
    # the robot side on its own: with no step command for a step the controller walks it in place
    # (and stands after step_command_timeout_s, by arrival time on its own host)
    assert stack.counters("wbc").get("steps_without_command", 0) >= 1
    window = [v for t, v in m.com_speed if t_cut_sim + 1.5 < t < t_cut_sim + outage_s + 1.5]
    figures = {
        "mode": mode,
        "CoM speed m/s at the link cut / lowest in the outage": (
            round(next((v for t, v in reversed(m.com_speed) if t <= t_cut_sim), 0.0), 2),
            round(min(window), 2) if window else None,
        ),
        "steps walked in place (no command)": stack.counters("wbc").get("steps_without_command", 0),
        "sim seconds without a step command": round(gap_sim_s(m.step_cmds, t_cut_sim), 2),
        "outage_s": outage_s,
        "rejoin_after_link_up_s": round(rejoin_s, 2),
        "gait modes during the outage": sorted({msgs_name(mode) for mode in held}),
        "recorder missed": rec.get("missed", 0),
        "relay resets / refused": (stack.relay.resets, stack.relay.refused),
    }
    (tmp_path / "two" / "disconnect.json").write_text(json.dumps(figures, indent=1))
    assert rec.get("missed", 0) > 0, "the recorder saw no gap: was the link really down?"
    gaps = {}
    for f in sorted((tmp_path / "two" / "recording").glob("*.mcap")):
        gaps.update(McapFile(f).metadata().get("digitnav.recorder.gaps", {}))
    assert any("state/robot" in k for k in gaps), gaps
    return figures


def gap_sim_s(step_cmds: list[tuple[float, float, float]], after: float) -> float:
    """The longest wait for a step command after ``after`` (simulation seconds)."""
    t = [c[0] for c in step_cmds if c[0] >= after - 1.0]
    return max((b - a for a, b in zip(t, t[1:])), default=0.0)


def msgs_name(mode: int) -> str:
    return msgs.GaitMode.Name(mode)


def test_secure_mode_across_the_two_hosts(hosts, tmp_path: Path) -> None:
    """docs/SECURITY.md across the link: one enforcing router on the robot (ACL, passwords,
    mutual TLS, its certificate naming both addresses it is dialled by), every service and
    launcher logged in as itself. The robot walks to its goal; a planner login that tries to
    command steps through the link is refused by the router; the recorder misses nothing."""
    spec = EpisodeSpec(scenario="ci_short", mode="lockstep", time_limit_s=40.0, record=True)
    stack = TwoHostStack(hosts, spec, tmp_path / "two", LinkSettings(), secure=True)
    forged: list[msgs.StepCommand] = []
    try:
        stack.start()
        assert stack.creds.router_endpoint.startswith("tls/")
        stack.bus.subscribe(topics.STEP_COMMAND, lambda s: forged.append(s) if s.header.source == "forger" else None)
        offset = stack.bus.clock_offset("planner")  # the ACL lets the monitor ask clocks
        # the planner's own credentials, through the relay, publishing what only the MPC may
        with Bus("forger", namespace=stack.namespace, config=stack.creds.client_config("planner")) as rogue:
            pub = rogue.publisher(topics.STEP_COMMAND)
            for _ in range(20):
                pub.publish(msgs.StepCommand(sagittal_velocity_mps=1.3))
                time.sleep(0.05)
        ok = stack.run_until(reached(stack.goal, stack.tolerance), timeout_s=300.0)
        m = stack.monitor
    finally:
        stack.stop()
    assert ok and m.falls == 0
    assert forged == [], "the router let a planner login put plan/step"
    assert abs(offset.offset_ns - 1000e9) <= offset.rtt_ns // 2 + 1
    res = account_recording(tmp_path / "two" / "recording", dict(m.diag), {}, m.elapsed(), 1, 0, {}, {})
    assert res.lost_block == 0, [r for r in res.topics if r["lost"] and r["delivery"] == "block"]

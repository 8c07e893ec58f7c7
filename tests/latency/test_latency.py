"""Latency tool on a synthetic log with known latencies, on bad input, and live on a real router."""

from __future__ import annotations

import dataclasses
import json
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from services.recorder.config import RecorderConfig
from services.recorder.writer import LogWriter
from shared import msgs, topics
from shared.transport import Bus
from tests.recorder.util import REPO, wait_subscribed
from tools.latency.analysis import Analyzer, Observation
from tools.latency.config import ChainConfig, LatencyConfig, parse_chain

T0 = 10_000_000_000
US = 1000
MS = 1_000_000


def enc(cls) -> str:
    return f"application/protobuf;{cls.DESCRIPTOR.full_name}"


def header(m, stamp: int, cause: int = 0, plan: int = 0):
    m.header.stamp_ns, m.header.cause_stamp_ns, m.header.plan_stamp_ns = stamp, cause, plan
    return m


def synthetic_log(tmp_path: Path) -> Path:
    """1 s at 1 kHz: state -> cmd with latency 200 + 10*(i%10) us (receive), plus a plan chain and diagnostics."""
    w = LogWriter(RecorderConfig(output_dir=tmp_path), "digit")
    rows: list[tuple[int, str, str, bytes]] = []

    def put(t: int, rel: str, m) -> None:
        rows.append((t, f"digit/{rel}", enc(type(m)), m.SerializeToString()))

    step_stamp = 0
    path_stamp = 0
    for i in range(1000):
        t = T0 + i * MS
        put(t + 20 * US, "state/robot", header(msgs.RobotState(tick=i), t))
        if i % 100 == 0:  # crowd at 10 Hz; the planner takes every 4th with 5 ms of work
            put(t + 30 * US, "crowd/state", header(msgs.CrowdState(), t + 1))
            if i % 400 == 0:
                path_stamp = t + 5 * MS
                put(path_stamp + 50 * US, "plan/path", header(msgs.Path(), path_stamp, cause=t + 1))
        cmd = header(msgs.JointCommand(for_tick=i), t + 100 * US, cause=t, plan=step_stamp)
        put(t + 200 * US + 10 * US * (i % 10), "cmd/joint", cmd)
        if i % 100 == 50 and path_stamp:  # step at 10 Hz under the latest path, 300 us after a state
            step_stamp = t + 300 * US
            put(step_stamp + 40 * US, "plan/step", header(msgs.StepCommand(), step_stamp, cause=t, plan=path_stamp))
    for k, (cycles, missed, rt_max) in enumerate([(100, 0, 300.0), (1100, 2, 900.0)]):
        d = msgs.Diagnostics(service="wbc", state="active")
        d.loop.nominal_period_us, d.loop.cycles, d.loop.missed_deadlines = 1000.0, cycles, missed
        d.loop.runtime_p50_us, d.loop.runtime_p99_us, d.loop.runtime_max_us = 120.0, 250.0, rt_max
        d.loop.period_p50_us, d.loop.period_p99_us, d.loop.period_max_us = 1000.0, 1100.0, 1900.0
        put(T0 + k * 900 * MS, "diag/wbc", header(d, T0 + k * 900 * MS))
    bad = msgs.Diagnostics(service="sim")
    bad.loop.runtime_p50_us = float("nan")
    put(T0 + 5 * MS, "diag/sim", header(bad, T0 + 5 * MS))
    rows.append((T0 + 6 * MS, "digit/diag/junk", enc(msgs.Diagnostics), b"\xff\xff\xff"))
    rows.append((T0 + 7 * MS, "digit/state/robot", enc(msgs.RobotState), b"\xffgarbage"))
    rows.append((T0 + 8 * MS, "digit/cmd/joint", enc(msgs.Diagnostics), msgs.Diagnostics().SerializeToString()))
    for t, key, e, data in sorted(rows):
        w.write(key, data, e, t)
    w.close()
    return w.path


def run_cli(*args: str, timeout: float = 60) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "tools.latency", *args],
        cwd=REPO,
        env=dict(os.environ, PYTHONPATH=str(REPO)),
        capture_output=True,
        text=True,
        timeout=timeout,
    )


def test_chains_services_and_drops_from_log(tmp_path: Path) -> None:
    path = synthetic_log(tmp_path)
    png = tmp_path / "hist.png"
    done = run_cli("--mcap", str(path), "--json", "--png", str(png))
    assert done.returncode == 0, done.stderr
    rep = json.loads(done.stdout)
    chains = {c["name"]: c for c in rep["chains"]}
    sc = chains["state->cmd"]["end_to_end_us"]
    expected = np.array([200 + 10 * (i % 10) for i in range(1000)], float)
    assert sc["n"] == 1000
    for key, q in (("p50", 50), ("p90", 90), ("p99", 99), ("p99.9", 99.9)):
        assert sc[key] == pytest.approx(np.percentile(expected, q))
    assert sc["max"] == pytest.approx(290.0)
    # crowd -> path (cause) -> first step under it -> first torque under that step
    plan = chains["crowd->path->step->cmd"]
    assert plan["complete"] == 3 and plan["start_messages"] == 10
    # crowd at t+1 ns, path at +5 ms, first step at +50.3 ms, first cmd under it: tick 51, received +51.21 ms
    assert plan["end_to_end_us"]["p50"] == pytest.approx(51_210 - 0.001, abs=0.01)
    assert [h["p50"] for h in plan["hops_us"]] == pytest.approx([5000 - 0.001, 45_300, 800], abs=0.01)
    wbc = rep["services"]["wbc"]
    assert wbc["missed_deadlines"] == 2 and wbc["cycles_in_window"] == 1000 and wbc["runtime_max_us_all"] == 900
    assert "sim" not in rep["services"] and "junk" not in rep["services"]
    assert rep["dropped"] == {
        "cmd/joint:wrong_schema": 1,
        "diag/junk:decode_error": 1,
        "diag/sim:non_finite": 1,
        "state/robot:bad_header": 1,
    }
    assert png.stat().st_size > 1000 and rep["png"] == str(png)
    text = run_cli("--mcap", str(path), "--no-png")
    assert text.returncode == 0 and "state->cmd" in text.stdout and "wbc" in text.stdout


def test_custom_chain_and_stamp_end_time() -> None:
    an = Analyzer("ns", LatencyConfig(chains=[parse_chain("state/robot -> cause:cmd/joint")], end_time="stamp"))
    for i in range(10):
        s = header(msgs.RobotState(), T0 + i * MS).SerializeToString()
        c = header(msgs.JointCommand(), T0 + i * MS + 150 * US, cause=T0 + i * MS).SerializeToString()
        an.add(Observation("ns/state/robot", enc(msgs.RobotState), s, T0 + i * MS + 10))
        an.add(Observation("ns/cmd/joint", enc(msgs.JointCommand), c, T0 + i * MS + 900 * US))
    an.add(Observation("other/state/robot", enc(msgs.RobotState), s, T0))
    rep = an.report()
    assert rep["chains"][0]["end_to_end_us"]["max"] == pytest.approx(150.0)
    assert rep["other_namespace"] == 1
    with pytest.raises(ValueError):
        parse_chain("only/one")
    with pytest.raises(ValueError):
        ChainConfig(topics=["a/b", "c/d"], links=["bogus"]).validate()


def test_sim_link_pairs_a_decision_with_the_input_of_its_sim_time() -> None:
    """``sim``: the path planned at a pose's simulation time, whatever arrived in between; a path
    of another sim time is not that pose's."""
    an = Analyzer("ns", LatencyConfig(chains=[parse_chain("state/pose,sim:plan/path")], end_time="stamp"))
    for i in range(40):  # poses at 25 Hz; a path every 10th pose, 14 ms after it
        t_sim, stamp = 0.02 + 0.04 * i, T0 + i * 40 * MS
        pose = header(msgs.BasePose(), stamp)
        pose.header.sim_time_s = t_sim
        an.add(Observation("ns/state/pose", enc(msgs.BasePose), pose.SerializeToString(), stamp + 10))
        if i % 10 == 0:
            path = header(msgs.Path(), stamp + 14 * MS)
            path.header.sim_time_s = t_sim
            an.add(Observation("ns/plan/path", enc(msgs.Path), path.SerializeToString(), stamp + 15 * MS))
    odd = header(msgs.Path(), T0 + 5 * MS)
    odd.header.sim_time_s = 0.51  # no pose at 0.51 s: matches nothing
    an.add(Observation("ns/plan/path", enc(msgs.Path), odd.SerializeToString(), T0 + 6 * MS))
    e2e = an.report()["chains"][0]["end_to_end_us"]
    assert e2e["n"] == 4 and e2e["min"] == pytest.approx(14000.0) and e2e["max"] == pytest.approx(14000.0)


@pytest.mark.parametrize("content", [b"", b"definitely not an mcap", b"\x89MCAP0\r\n\x01\x00\x00"])
def test_unreadable_mcap_is_one_line_error(tmp_path: Path, content: bytes) -> None:
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(content)
    done = run_cli("--mcap", str(bad))
    assert done.returncode == 1
    assert len(done.stderr.strip().splitlines()) == 1 and "Traceback" not in done.stderr
    assert done.stderr.startswith("latency: ")


def test_bad_chain_is_usage_error(tmp_path: Path) -> None:
    done = run_cli("--mcap", str(tmp_path / "x.mcap"), "--chain", "a/b -> bogus:c/d")
    assert done.returncode == 2 and len(done.stderr.strip().splitlines()) == 1


def test_live_capture(router_endpoint: str, namespace: str, tmp_path: Path) -> None:
    proc = subprocess.Popen(
        [sys.executable, "-m", "tools.latency", "--live", "--namespace", namespace, "--duration", "2.5",
         "--json", "--png", str(tmp_path / "live.png")],
        cwd=REPO, env=dict(os.environ, PYTHONPATH=str(REPO)), stdout=subprocess.PIPE, stderr=subprocess.PIPE,
        text=True,
    )  # fmt: skip
    bus = Bus("test_live", namespace=namespace)
    try:
        wait_subscribed(bus, bus.key("state/robot"), proc)
        state_pub = bus.publisher(topics.ROBOT_STATE)
        cmd_pub = bus.publisher(topics.JOINT_COMMAND)
        for i in range(200):
            state = msgs.RobotState(tick=i)
            state_pub.publish(state)
            cmd_pub.publish(msgs.JointCommand(for_tick=i), cause=state.header)
            time.sleep(0.002)  # pacing: a 500 Hz state/command stream, as a loop would send it
        out, err = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
        bus.close()
    assert proc.returncode == 0, err
    rep = json.loads(out)
    sc = next(c for c in rep["chains"] if c["name"] == "state->cmd")
    assert sc["end_to_end_us"]["n"] >= 190  # the tail may not have arrived before the capture ended
    assert 0 < sc["end_to_end_us"]["p50"] < 100_000


def test_chains_across_two_clocks_use_the_clock_offsets() -> None:
    """Planner and MPC on a host whose clock reads 1000 s more: with their offsets the chain's
    durations are the true ones; without, a clock difference would pose as latency."""
    shift = 1_000_000_000_000  # 1000 s
    cfg = LatencyConfig(chains=[parse_chain("plan/path,plan:plan/step,plan:cmd/joint")])

    def obs(t: int, rel: str, m, source: str) -> Observation:
        m.header.source = source
        return Observation(f"digit/{rel}", enc(type(m)), m.SerializeToString(), t)

    path = header(msgs.Path(), T0 + shift)  # offboard stamps
    step = header(msgs.StepCommand(), T0 + 3 * MS + shift, plan=T0 + shift)
    cmd = header(msgs.JointCommand(), T0 + 10 * MS, plan=T0 + 3 * MS + shift)  # robot stamp
    feed = [
        obs(T0 + 2 * MS, "plan/path", path, "planner"),  # receive times: the observer, robot clock
        obs(T0 + 5 * MS, "plan/step", step, "mpc"),
        obs(T0 + 11 * MS, "cmd/joint", cmd, "wbc"),
    ]
    for end_time, e2e in (("stamp", 10 * MS), ("receive", 11 * MS)):
        cfg = dataclasses.replace(cfg, end_time=end_time)
        mapped = Analyzer("digit", cfg, clock_offsets={"planner": shift, "mpc": shift}).feed(feed).chain(cfg.chains[0])
        assert mapped.end_to_end_ns.tolist() == [e2e]
        assert [h.tolist() for h in mapped.hops_ns] == [[3 * MS], [7 * MS]]
        naive = Analyzer("digit", cfg).feed(feed).chain(cfg.chains[0])  # chains still match on raw stamps
        assert naive.end_to_end_ns.tolist() == [e2e - shift]

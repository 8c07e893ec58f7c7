"""The full stack in lockstep on a short scenario: reaches the goal, no collision, no fall,
and the MCAP it writes decodes with nothing but the schemas embedded in the file; then the
long-lived mission cycle (stop and stand at a goal, walk on to a new one)."""

from __future__ import annotations

import math
import os
import threading
import time
from collections import Counter
from pathlib import Path

import pytest
from mcap.reader import make_reader
from mcap_protobuf.decoder import DecoderFactory

from services.goal.ids import new_goal_id
from shared import msgs, topics
from shared.transport import ENV_ROUTER, Bus
from tools.demo.episode import EpisodeSpec, build_launch, free_port, run_episode
from tools.launch.launcher import Launcher

pytestmark = pytest.mark.slow


def decode_everything(path: Path) -> Counter:
    """Decode every message of every channel from the file's own schemas (no project code)."""
    per_topic: Counter = Counter()
    with path.open("rb") as fh:
        reader = make_reader(fh, decoder_factories=[DecoderFactory()])
        for _schema, channel, _message, decoded in reader.iter_decoded_messages():
            assert decoded is not None
            per_topic[channel.topic] += 1
    return per_topic


def test_full_stack_lockstep_reaches_goal(tmp_path):
    spec = EpisodeSpec(scenario="ci_short", mode="lockstep", time_limit_s=25.0, wall_timeout_s=240.0)
    result, _ = run_episode(spec, tmp_path / "episode")
    assert result.error == ""
    assert result.falls == 0, "the robot fell"
    assert result.collisions == 0
    assert result.goal_reached, f"goal not reached in {result.sim_time_s:.1f} s"
    assert result.success
    mcap = Path(result.mcap)
    assert mcap.is_file()
    counts = decode_everything(mcap)
    ns = next(iter(counts)).split("/")[0]
    for rel in ("state/robot", "cmd/joint", "plan/path", "plan/step", "crowd/state", "gait/status", "plan/goal"):
        assert counts[f"{ns}/{rel}"] > 0, f"nothing recorded on {rel}"
    assert any(t.startswith(f"{ns}/diag/") for t in counts)


def test_goal_stop_stand_then_new_goal_walks_again(tmp_path):
    """Long-lived operation: goal reached -> MPC STOP -> the WBC stands; a new goal (as
    ``python -m services.goal send X Y`` publishes it) -> it walks again and gets there."""
    # lockstep would end the episode a second after the first goal: here it goes on to the second
    spec = EpisodeSpec(
        scenario="ci_short",
        mode="lockstep",
        time_limit_s=60.0,
        record=False,
        overrides=(("sim", "lockstep.stop_after_goal_s=-1.0"),),
    )
    port = free_port()
    env = dict(os.environ, **{ENV_ROUTER: f"tcp/127.0.0.1:{port}", "OMP_NUM_THREADS": "1"})
    namespace = f"goal{os.getpid()}_{port}"
    launcher = Launcher(build_launch(spec, port, tmp_path, (3.0, 0.0), 0.3), tmp_path, namespace=namespace, env=env)
    second = (2.0, 1.5)
    seen = {"stood_at_goal": False, "walked_again": False, "second_reached": False, "fell": False}
    latest: dict[str, msgs.GaitStatus] = {}
    trace: list[str] = []  # (sim t, x, y, mode) every 2 s: a failure says where the robot went
    lock = threading.Lock()
    bus = None
    try:
        launcher.start()
        bus = Bus("tester", namespace=namespace, router=env[ENV_ROUTER])
        goal_pub = bus.publisher(topics.GOAL)

        def on_gait(g: msgs.GaitStatus) -> None:
            with lock:
                latest["g"] = g
                t = g.header.sim_time_s
                if len(g.com_position_m) == 3 and (not trace or t >= float(trace[-1].split()[0]) + 2.0):
                    x, y = g.com_position_m[0], g.com_position_m[1]
                    trace.append(f"{t:.1f} {x:+.2f} {y:+.2f} {msgs.GaitMode.Name(g.mode)} step {g.step_index}")

        def on_event(e: msgs.Event) -> None:
            if e.type == msgs.EventType.EVENT_FALL:
                seen["fell"] = True

        bus.subscribe(topics.GAIT, on_gait)
        bus.subscribe(topics.events("sim"), on_event)
        wall_end = time.monotonic() + 240.0

        def until() -> bool:
            with lock:
                g = latest.get("g")
            if g is None or len(g.com_position_m) != 3:
                return time.monotonic() > wall_end
            x, y = g.com_position_m[0], g.com_position_m[1]
            standing = g.mode == msgs.GaitMode.GAIT_STAND and g.step_index > 0
            if not seen["stood_at_goal"] and standing and math.hypot(x - 3.0, y) < 0.5:
                seen["stood_at_goal"] = True
                goal_pub.publish(msgs.Goal(x_m=second[0], y_m=second[1], tolerance_m=0.3, goal_id=new_goal_id()))
            elif seen["stood_at_goal"] and g.mode == msgs.GaitMode.GAIT_WALK:
                seen["walked_again"] = True
            if seen["walked_again"] and math.hypot(x - second[0], y - second[1]) < 0.4:
                seen["second_reached"] = True
            return seen["second_reached"] or seen["fell"] or time.monotonic() > wall_end

        launcher.run(until=until)
    finally:
        if bus is not None:
            bus.close()
        launcher.stop()
    where = "; ".join(trace[-40:])
    assert not seen["fell"], where
    assert seen["stood_at_goal"], f"never stood at the first goal: {where}"
    assert seen["walked_again"], f"did not walk again after a new goal: {where}"
    assert seen["second_reached"], f"new goal not reached: {where}"

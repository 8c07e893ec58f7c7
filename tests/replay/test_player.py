"""Replay logic without Zenoh: selection, remapping, schedule, clock; CLI errors on bad files."""

from __future__ import annotations

import dataclasses
import subprocess
import sys
from pathlib import Path

import pytest

from services.recorder.config import RecorderConfig
from services.recorder.writer import LogWriter
from services.replay.player import Player, PlayOptions, Remapper, TopicFilter, parse_remap
from shared import msgs
from shared.mcap_io import McapFile, read_messages
from tests.recorder.util import REPO

ENC = "application/protobuf;digitnav.RobotState"


def make_log(tmp_path: Path) -> Path:
    """digit/state/robot every 10 ms for 1 s (sim time 5.0 + t), digit/cmd/joint every 100 ms."""
    w = LogWriter(RecorderConfig(output_dir=tmp_path), "digit")
    t0 = 1_000_000_000
    for i in range(100):
        m = msgs.RobotState(tick=i)
        m.header.seq, m.header.stamp_ns, m.header.sim_time_s = i + 1, t0 + i * 10_000_000, 5.0 + i * 0.01
        w.write("digit/state/robot", m.SerializeToString(), ENC, t0 + i * 10_000_000 + 1000)
        if i % 10 == 0:
            c = msgs.JointCommand(for_tick=i)
            c.header.seq, c.header.stamp_ns = i // 10 + 1, t0 + i * 10_000_000 + 500
            w.write("digit/cmd/joint", c.SerializeToString(), "application/protobuf;digitnav.JointCommand",
                    t0 + i * 10_000_000 + 2000)  # fmt: skip
    w.close()
    return w.path


class FakeTime:
    def __init__(self) -> None:
        self.ns = 0

    def clock(self) -> int:
        return self.ns

    def wait(self, s: float) -> bool:
        self.ns += int(s * 1e9)
        return False


def play(path: Path, **kw) -> tuple[list[tuple[int, str, bytes]], Player]:
    out: list[tuple[int, str, bytes]] = []
    t = FakeTime()
    with McapFile(path) as f:
        p = Player(f, PlayOptions(**kw), lambda k, e, d: out.append((t.ns, k, d)), clock_ns=t.clock, wait=t.wait)
        p.play()
    return out, p


def test_filters_glob_regex_and_exclude() -> None:
    f = TopicFilter(["digit/state/*", "re:digit/(cmd|plan)/.*"], ["*/plan/goal"])
    assert f("digit/state/robot") and f("digit/cmd/joint") and f("digit/plan/path")
    assert not f("digit/plan/goal") and not f("digit/crowd/state") and not f("other/state/robot")
    assert TopicFilter()("anything")
    with pytest.raises(ValueError, match="bad regex"):
        TopicFilter(["re:("])


def test_remap_on_segment_boundaries() -> None:
    r = Remapper([parse_remap("digit/=replay/"), parse_remap("a=b/c")])
    assert r("digit/state/robot") == "replay/state/robot"
    assert r("digitX/state") == "digitX/state"
    assert r("a/x") == "b/c/x" and r("a") == "b/c"
    assert Remapper([parse_remap("digit=")])("digit/cmd/joint") == "cmd/joint"
    with pytest.raises(ValueError):
        parse_remap("noequals")


def test_full_play_keeps_order_timing_and_bytes(tmp_path: Path) -> None:
    path = make_log(tmp_path)
    out, p = play(path, remap=(("digit", "replay"),))
    assert len(out) == 110 and p.counters["published"] == 110
    assert all(k.startswith("replay/") for _, k, _ in out)
    assert [d for _, _, d in out] == [m.data for m in read_messages(path)]  # bytes and order unchanged
    # the schedule follows log_time: message i at 10 ms * i (to within the fake clock's ns)
    times = [t for t, k, _ in out if k.endswith("state/robot")]
    assert times[50] - times[0] == 500_000_000


def test_rate_offset_duration_and_topics(tmp_path: Path) -> None:
    path = make_log(tmp_path)
    out, _ = play(path, rate=2.0, start_offset_s=0.2, duration_s=0.5, include=("*/state/*",))
    ticks = [msgs.RobotState.FromString(d).tick for _, _, d in out]
    assert ticks == list(range(20, 70))
    assert out[-1][0] - out[0][0] == pytest.approx(49 * 10_000_000 / 2.0, abs=2)


def test_loop_replays_again_and_clock_tracks_sim_time(tmp_path: Path) -> None:
    path = make_log(tmp_path)
    t = FakeTime()
    out: list[str] = []
    with McapFile(path) as f:
        p = Player(f, PlayOptions(loop=True, include=("*/cmd/*",)), lambda k, e, d: out.append(k),
                   clock_ns=t.clock, wait=t.wait)  # fmt: skip
        p.play_once()
        p.play_once()
        assert len(out) == 20 and p.counters["loops"] == 2
        p2 = Player(f, PlayOptions(), lambda *a: None, clock_ns=t.clock, wait=t.wait)
        p2.play_once()
        # after the last state (sim 5.99 at bag t=0.99 s) the clock reads the recorded sim time
        assert p2.clock.sim_time_s(t.ns) == pytest.approx(5.99, abs=0.002)


@pytest.mark.parametrize(
    ("content", "expect"),
    [(b"", "empty file"), (b"garbage garbage garbage", "bad magic"), (b"\x89MCAP0\r\n\x01\x02", "")],
)
def test_cli_rejects_corrupt_mcap_with_one_line(tmp_path: Path, content: bytes, expect: str) -> None:
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(content)
    done = subprocess.run(
        [sys.executable, "-m", "services.replay", str(bad)], cwd=REPO, capture_output=True, text=True, timeout=60
    )
    assert done.returncode != 0
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in done.stderr, done.stderr
    assert lines[0].startswith("replay: ") and expect in lines[0]


def test_cli_rejects_truncated_file_and_names_recover(tmp_path: Path) -> None:
    path = make_log(tmp_path)
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(path.read_bytes()[:-200])
    done = subprocess.run(
        [sys.executable, "-m", "services.replay", str(cut)], cwd=REPO, capture_output=True, text=True, timeout=60
    )
    assert done.returncode == 1 and len(done.stderr.strip().splitlines()) == 1
    assert "recover" in done.stderr


def test_options_validated() -> None:
    for bad in ({"rate": 0.0}, {"rate": float("nan")}, {"start_offset_s": -1.0}, {"duration_s": 0.0}):
        with pytest.raises(ValueError):
            dataclasses.replace(PlayOptions(), **bad).validate()


def test_bag_clock_never_goes_back_within_a_segment():
    from services.replay.player import BagClock

    origin = 1_000_000_000
    clock = BagClock(origin)
    clock.start_segment(origin, 0, 1.0)  # wall ns 0 = bag origin, rate 1
    clock.saw(origin, 1.000)
    assert clock.sim_time_s(10_000_000) == pytest.approx(1.010)
    # a message the recorder logged late: bag time 12 ms, but only 7 ms of sim time later
    clock.saw(origin + 12_000_000, 1.007)
    assert clock.sim_time_s(12_000_000) == pytest.approx(1.010)  # held, not 1.007
    assert clock.sim_time_s(20_000_000) == pytest.approx(1.015)  # and runs on from the new pair
    clock.start_segment(origin, 30_000_000, 1.0)  # a seek back: a new segment may go back
    clock.saw(origin, 1.000)
    assert clock.sim_time_s(30_000_000) == pytest.approx(1.000)

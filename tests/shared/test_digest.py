"""Episode digest (shared/digest.py, tools/digest) on real MCAP files written by the recorder's writer."""

from __future__ import annotations

import dataclasses
import hashlib
import json
import random
import subprocess
import sys
from collections.abc import Callable
from pathlib import Path

import pytest
from google.protobuf.message import Message

from services.recorder.config import RecorderConfig
from services.recorder.writer import LogWriter
from shared import msgs
from shared.digest import EXCLUDED_TOPICS, WALL_CLOCK_FIELDS, episode_digest, is_excluded
from shared.mcap_io import McapReadError

REPO = Path(__file__).resolve().parents[2]
TICKS = 20

Item = tuple[str, Message]  # relative key, message (episode content, no wall-clock values yet)


def _enc(m: Message) -> str:
    return f"application/protobuf;{m.DESCRIPTOR.full_name}"


def _header(m: Message, seq: int, source: str, sim_time_s: float) -> Message:
    m.header.seq, m.header.source, m.header.sim_time_s = seq, source, sim_time_s
    return m


def episode() -> list[Item]:
    """A short deterministic episode: what the sim, WBC, MPC, planner and goal publish, plus the
    bookkeeping topics the digest leaves out. In publish order."""
    items: list[Item] = []
    for t in range(1, TICKS + 1):
        s = 0.001 * t
        items.append(("state/robot", _header(msgs.RobotState(tick=t, joint_position_rad=[0.01 * t] * 12), t, "sim", s)))
        cmd = msgs.JointCommand(torque_nm=[0.5 * t + j for j in range(12)], for_tick=t)
        cmd.header.cause_seq = t
        items.append(("cmd/joint", _header(cmd, t, "wbc", s)))
        if t % 2 == 0:
            g = msgs.GaitStatus(phase=t / TICKS, step_index=t // 4, com_position_m=[0.1 * t, 0.0, 0.9])
            items.append(("gait/status", _header(g, t // 2, "wbc", s)))
        if t % 5 == 0:
            step = msgs.StepCommand(sagittal_velocity_mps=0.3, for_step_index=t // 4, horizon_x_m=[0.1 * t, 0.2 * t])
            items.append(("plan/step", _header(step, t // 5, "mpc", s)))
            scene = msgs.SceneUpdate()
            e = scene.entities.add(id="crowd", frame_id="world")
            e.timestamp.seconds, e.timestamp.nanos = 0, int(s * 1e9)  # sim time, as the sim sets it
            e.cylinders.add().pose.position.x = 0.05 * t
            items.append(("viz/scene", scene))
        if t % 10 == 0:
            path = msgs.Path(x_m=[0.0, 0.5, 1.0], y_m=[0.0, 0.1 * t, 0.2], dt_s=0.4, model="lstm")
            items.append(("plan/path", _header(path, t // 10, "planner", s)))
            items.append(("diag/sim", _header(msgs.Diagnostics(service="sim", state="active"), t // 10, "sim", 0.0)))
        if t in (3, 13):  # one topic, two publishers
            items.append(("plan/goal", _header(msgs.Goal(x_m=4.0, y_m=float(t), goal_id=t), t // 10 + 1, "goal", s)))
            items.append(
                ("plan/goal", _header(msgs.Goal(x_m=-4.0, y_m=float(t), goal_id=t), t // 10 + 1, "operator", s))
            )
        if t == 7:
            items.append(
                ("events/sim", _header(msgs.Event(type=msgs.EventType.EVENT_CONTACT, text="touchdown"), 1, "sim", s))
            )
    items.append(("health/sim", _header(msgs.Heartbeat(service="sim", loop_cycles=TICKS), 1, "sim", 0.0)))
    items.append(("link/sim", _header(msgs.LinkOffer(address="127.0.0.1:40000", session=1), 1, "sim", 0.0)))
    items.append(("clock", _header(msgs.Clock(sim_time_s=0.02, rate=1.0), 1, "replay", 0.0)))
    items.append(("events/launcher", _header(msgs.Event(text="wbc started"), 1, "launcher", 0.0)))
    return items


def _copy(items: list[Item]) -> list[Item]:
    out = []
    for key, m in items:
        c = type(m)()
        c.CopyFrom(m)
        out.append((key, c))
    return out


def _wall_clock(items: list[Item], rng: random.Random) -> list[Item]:
    """What differs between two runs of one episode: stamps, measured durations, and the
    bookkeeping topics' content (diagnostics figures, heartbeat counts, link sessions, clocks)."""
    items = _copy(items)
    for _, m in items:
        if msgs.has_header(type(m)):
            m.header.stamp_ns = rng.randrange(1, 2**62)
            m.header.cause_stamp_ns = rng.randrange(1, 2**62)
            m.header.plan_stamp_ns = rng.randrange(0, 2**62)
        if isinstance(m, msgs.GaitStatus):
            m.compute_time_us = rng.uniform(50, 900)
        elif isinstance(m, msgs.StepCommand):
            m.solve_time_us = rng.uniform(200, 5000)
        elif isinstance(m, msgs.Diagnostics):
            m.rss_mb, m.pid = rng.uniform(80, 200), rng.randrange(1000, 99999)
            m.loop.runtime_p99_us = rng.uniform(1, 100)
            m.latencies.add(name="state -> cmd", p50_us=rng.uniform(10, 90))
        elif isinstance(m, msgs.LinkOffer):
            m.session = rng.randrange(2**63)
        elif isinstance(m, msgs.Clock):
            m.sim_time_s = rng.uniform(0, 1)
    extra = rng.randrange(0, 4)  # heartbeats sent on a wall-clock timer: a different count per run
    items += [("health/sim", _header(msgs.Heartbeat(service="sim"), 2 + i, "sim", 0.0)) for i in range(extra)]
    return items


def _interleave(items: list[Item], rng: random.Random) -> list[Item]:
    """A different arrival order: every (topic, publisher) stream keeps its own order, the
    streams are merged at random (as several publishers' messages reach the recorder)."""
    streams: dict[tuple[str, str], list[Item]] = {}
    for key, m in items:
        source = m.header.source if msgs.has_header(type(m)) else ""
        streams.setdefault((key, source), []).append((key, m))
    queues = [list(reversed(s)) for s in streams.values()]
    out: list[Item] = []
    while queues:
        q = rng.choice(queues)
        out.append(q.pop())
        if not q:
            queues.remove(q)
    return out


def record(
    out_dir: Path,
    items: list[Item],
    *,
    namespace: str = "digit",
    seed: int | None = None,
    rotate_after: int = 0,
    raw: tuple[tuple[str, bytes, str], ...] = (),
) -> Path:
    """Write ``items`` with the recorder's LogWriter (a run's wall-clock noise and arrival order
    from ``seed``); ``rotate_after`` > 0 starts a new file after that many messages. The folder."""
    rng = random.Random(seed)
    if seed is not None:
        items = _interleave(_wall_clock(items, rng), rng)
    now = [0]
    cfg = RecorderConfig(output_dir=out_dir, max_file_duration_s=1.0 if rotate_after else 0.0)
    w = LogWriter(cfg, namespace, clock_ns=lambda: now[0])
    recv = rng.randrange(10**9, 10**12)
    for i, (key, m) in enumerate(items):
        if rotate_after and i == rotate_after:
            now[0] = 2 * 10**9
            assert w.rotate_if_due(now[0])
        recv += rng.randrange(1, 10**6)
        w.write(f"{namespace}/{key}", m.SerializeToString(), _enc(m), recv)
    for key, data, enc in raw:
        recv += 1000
        w.write(f"{namespace}/{key}", data, enc, recv)
    w.close()
    return out_dir


def _find(items: list[Item], key: str, seq: int) -> Message:
    return next(m for k, m in items if k == key and msgs.has_header(type(m)) and m.header.seq == seq)


def changed(edit: Callable[[list[Item]], None]) -> list[Item]:
    items = _copy(episode())
    edit(items)
    return items


@pytest.fixture
def base(tmp_path: Path):
    return episode_digest(record(tmp_path / "base", episode(), seed=1))


# -- what does not count ---------------------------------------------------------------------
def test_two_runs_with_different_wall_clock_namespace_and_order_agree(tmp_path: Path) -> None:
    a = record(tmp_path / "a", episode(), namespace="digit", seed=1)
    b = record(tmp_path / "b", episode(), namespace="ep_7f3a", seed=2)
    c = record(tmp_path / "c", episode(), namespace="episodes/b19c", seed=3)  # a namespace with a slash
    da, db, dc = episode_digest(a), episode_digest(b), episode_digest(c)
    assert da.hex == db.hex == dc.hex and da.diff(db) == [] and da.short == da.hex[:16]
    assert len(da.hex) == 64
    # the runs really differed: bookkeeping content and heartbeat counts were random per run
    assert next(a.glob("*.mcap")).read_bytes() != next(b.glob("*.mcap")).read_bytes()
    assert set(da.topics) == {
        "state/robot",
        "cmd/joint",
        "gait/status",
        "plan/step",
        "plan/path",
        "plan/goal",
        "viz/scene",
        "events/sim",
    }
    assert da.topics["state/robot"][0] == TICKS and da.topics["plan/goal"][0] == 4
    assert da.messages == sum(n for n, _ in da.topics.values()) and da.undecodable == 0


def test_every_cleared_field_exists() -> None:
    for name, fields in WALL_CLOCK_FIELDS.items():
        cls = msgs.Header if name == "digitnav.Header" else msgs.MESSAGE_TYPES[name]
        for field in fields:
            assert field in cls.DESCRIPTOR.fields_by_name, (name, field)
    assert set(WALL_CLOCK_FIELDS["digitnav.Header"]) == {"stamp_ns", "cause_stamp_ns", "plan_stamp_ns"}


def test_excluded_topics_match_whole_path_components() -> None:
    assert EXCLUDED_TOPICS  # one tuple, in one place
    for key in (
        "diag/sim",
        "health/wbc",
        "link/sim",
        "clock",
        "clock/sim",
        "batch/state/robot",
        "events/launcher",
        "events/recorder",
    ):
        assert is_excluded(key), key
    assert is_excluded("lockstep/join/wbc")
    for key in ("clockwork", "events/sim", "lockstep/tick", "state/robot", "plan/diag/x", "events/launcher2"):
        assert not is_excluded(key), key


# -- what counts -----------------------------------------------------------------------------
def test_one_float_of_one_payload_changes_the_digest(tmp_path: Path, base) -> None:
    def torque(items: list[Item]) -> None:
        _find(items, "cmd/joint", 7).torque_nm[3] += 1e-9

    d = episode_digest(record(tmp_path / "x", changed(torque), seed=2))
    assert d.hex != base.hex
    assert base.diff(d) == [f"cmd/joint: same count ({TICKS}), different content"]
    assert {t for t in d.topics if d.topics[t] != base.topics[t]} == {"cmd/joint"}


def test_a_lost_message_changes_the_digest(tmp_path: Path, base) -> None:
    def drop(items: list[Item]) -> None:
        items.remove(next(i for i in items if i[0] == "plan/step" and i[1].header.seq == 2))

    d = episode_digest(record(tmp_path / "x", changed(drop), seed=2))
    assert d.hex != base.hex and d.messages == base.messages - 1
    assert base.diff(d) == ["plan/step: 4 vs 3 messages"]


def test_a_duplicated_message_changes_the_digest(tmp_path: Path, base) -> None:
    def duplicate(items: list[Item]) -> None:
        key, m = next(i for i in items if i[0] == "state/robot" and i[1].header.seq == 5)
        items.append((key, m))

    d = episode_digest(record(tmp_path / "x", changed(duplicate), seed=2))
    assert d.hex != base.hex
    assert base.diff(d) == [f"state/robot: {TICKS} vs {TICKS + 1} messages"]


@pytest.mark.parametrize(
    ("topic", "edit"),
    [
        ("state/robot", lambda h: setattr(h, "seq", 500)),
        ("gait/status", lambda h: setattr(h, "sim_time_s", h.sim_time_s + 1e-6)),
        ("cmd/joint", lambda h: setattr(h, "cause_seq", h.cause_seq + 1)),
        ("plan/path", lambda h: setattr(h, "source", "planner2")),
    ],
    ids=["seq", "sim_time_s", "cause_seq", "source"],
)
def test_header_fields_that_are_not_wall_clock_count(tmp_path: Path, base, topic: str, edit) -> None:
    d = episode_digest(record(tmp_path / "x", changed(lambda items: edit(_find(items, topic, 1).header)), seed=2))
    assert d.hex != base.hex
    assert base.diff(d) == [f"{topic}: same count ({base.topics[topic][0]}), different content"]


def test_scene_timestamps_are_sim_time_and_count(tmp_path: Path, base) -> None:
    def later(items: list[Item]) -> None:
        next(m for k, m in items if k == "viz/scene").entities[0].timestamp.nanos += 1

    d = episode_digest(record(tmp_path / "x", changed(later), seed=2))
    assert base.diff(d) == ["viz/scene: same count (4), different content"]


def test_a_new_or_missing_topic_is_named(tmp_path: Path, base) -> None:
    def no_events(items: list[Item]) -> None:
        items.remove(next(i for i in items if i[0] == "events/sim"))

    d = episode_digest(record(tmp_path / "x", changed(no_events), seed=2))
    assert base.diff(d) == ["events/sim: only in the first (1 messages)"]
    assert d.diff(base) == ["events/sim: only in the second (1 messages)"]


def test_the_digest_is_the_documented_formula(tmp_path: Path) -> None:
    """Recomputed from the module docstring's definition, on two publishers of one topic that
    arrive out of (source, seq) order and a topic without a header (log order)."""
    goals = [
        _header(msgs.Goal(x_m=2.0, goal_id=2), 2, "operator", 0.5),
        _header(msgs.Goal(x_m=1.0, goal_id=1), 1, "operator", 0.1),
        _header(msgs.Goal(x_m=9.0, goal_id=9), 1, "goal", 0.3),
    ]
    scenes = [msgs.SceneUpdate(), msgs.SceneUpdate()]
    scenes[0].entities.add(id="b")
    scenes[1].entities.add(id="a")
    items: list[Item] = [("plan/goal", goals[0]), ("viz/scene", scenes[0]), ("plan/goal", goals[1])]
    items += [("viz/scene", scenes[1]), ("plan/goal", goals[2])]
    unsequenced = [_header(msgs.Event(text="b"), 0, "sim", 0.2), _header(msgs.Event(text="a"), 0, "sim", 0.1)]
    items += [("events/sim", m) for m in unsequenced]  # seq 0: log order, not sorted
    for _, m in items:
        if msgs.has_header(type(m)):
            m.header.stamp_ns = 123  # cleared: the expected bytes below have no stamp
    d = episode_digest(record(tmp_path / "x", items, namespace="ns"))

    def topic(messages: list[Message]) -> tuple[int, bytes]:
        h = hashlib.sha256()
        for m in messages:
            data = m.SerializeToString(deterministic=True)
            h.update(len(data).to_bytes(8, "little") + data)
        return len(messages), h.digest()

    for m in goals:
        m.header.ClearField("stamp_ns")
    for m in unsequenced:
        m.header.ClearField("stamp_ns")
    expected = {
        "plan/goal": topic([goals[2], goals[1], goals[0]]),
        "viz/scene": topic(scenes),
        "events/sim": topic(unsequenced),
    }
    episode = hashlib.sha256()
    for name in sorted(expected):
        n, digest = expected[name]
        episode.update(name.encode() + b"\0" + n.to_bytes(8, "little") + digest)
    assert d.topics == {k: (n, h.hex()) for k, (n, h) in expected.items()}
    assert d.hex == episode.hexdigest() and d.messages == 7


# -- files -----------------------------------------------------------------------------------
def test_a_folder_of_rotated_files_is_one_episode(tmp_path: Path) -> None:
    items = episode()  # publish order: half the scene updates (no header: log order) in each file
    one = record(tmp_path / "one", items)
    rotated = record(tmp_path / "rotated", items, rotate_after=len(items) // 2)
    files = sorted(rotated.glob("*.mcap"))
    assert len(files) == 2 and len(list(one.glob("*.mcap"))) == 1
    whole = episode_digest(one)
    assert episode_digest(rotated).hex == whole.hex
    assert episode_digest(files).hex == whole.hex  # a list of files, in order
    assert episode_digest(next(one.glob("*.mcap"))).hex == whole.hex  # one file
    assert episode_digest(files[::-1]).diff(whole) == ["viz/scene: same count (4), different content"]
    first_only = episode_digest(files[0])
    assert first_only.hex != whole.hex and first_only.messages < whole.messages


def test_an_undecodable_payload_is_counted_not_raised(tmp_path: Path) -> None:
    enc = "application/protobuf;digitnav.RobotState"
    bad = record(tmp_path / "bad", episode(), seed=1, raw=(("state/robot", b"\xff\xfe garbage", enc),))
    d = episode_digest(bad)
    assert d.undecodable == 1 and d.topics["state/robot"][0] == TICKS + 1
    again = episode_digest(
        record(tmp_path / "again", episode(), seed=2, raw=(("state/robot", b"\xff\xfe garbage", enc),))
    )
    assert again.hex == d.hex  # raw bytes: still deterministic


def test_payloads_without_a_schema_of_ours_are_hashed_as_bytes(tmp_path: Path, base) -> None:
    log = (("debug/json", b'{"a": 1}', "application/json"),)
    d = episode_digest(record(tmp_path / "x", episode(), seed=2, raw=log))
    assert d.undecodable == 0 and d.topics["debug/json"][0] == 1
    assert base.diff(d) == ["debug/json: only in the second (1 messages)"]


def test_unreadable_paths_raise_one_line_errors(tmp_path: Path) -> None:
    (tmp_path / "empty").mkdir()
    (tmp_path / "junk.mcap").write_bytes(b"not an mcap")
    for path in (tmp_path / "missing.mcap", tmp_path / "empty", tmp_path / "junk.mcap"):
        with pytest.raises(McapReadError) as info:
            episode_digest(path)
        assert "\n" not in str(info.value)


# -- CLI -------------------------------------------------------------------------------------
def run_cli(*args: str | Path) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "tools.digest", *map(str, args)], cwd=REPO, capture_output=True, text=True, timeout=120
    )


def test_cli_equal_different_and_missing(tmp_path: Path) -> None:
    a = record(tmp_path / "a", episode(), seed=1)
    b = record(tmp_path / "b", episode(), namespace="ep_x", seed=2)
    c = record(tmp_path / "c", changed(lambda items: setattr(_find(items, "plan/path", 2), "dt_s", 0.5)), seed=3)

    same = run_cli(a, b, "--topics")
    assert same.returncode == 0, same.stderr
    digest = episode_digest(a)
    assert same.stdout.count(digest.hex) == 2 and "agree" in same.stdout and "cmd/joint" in same.stdout

    differ = run_cli(a, c)
    assert differ.returncode == 1, differ.stderr
    assert "plan/path: same count (2), different content" in differ.stdout
    assert "cmd/joint" not in differ.stdout

    js = run_cli(a, c, "--json")
    assert js.returncode == 1
    report = json.loads(js.stdout)
    assert report["agree"] is False and report["logs"][0]["sha256"] == digest.hex
    assert report["differences"] == {str(c): ["plan/path: same count (2), different content"]}

    missing = run_cli(a, tmp_path / "nowhere")
    assert missing.returncode == 2
    assert missing.stderr.strip().count("\n") == 0 and "nowhere" in missing.stderr
    assert "Traceback" not in missing.stderr

    assert run_cli(a).returncode == 0


def test_wall_clock_helper_really_varies_what_it_claims(tmp_path: Path) -> None:
    """Guard for the tests above: two seeds give different stamps, durations and order."""
    rng1, rng2 = random.Random(1), random.Random(2)
    a, b = _interleave(_wall_clock(episode(), rng1), rng1), _interleave(_wall_clock(episode(), rng2), rng2)
    assert [k for k, _ in a] != [k for k, _ in b]
    ga = next(m for k, m in a if k == "gait/status")
    gb = next(m for k, m in b if k == "gait/status" and m.header.seq == ga.header.seq)
    assert ga.compute_time_us != gb.compute_time_us and ga.header.stamp_ns != gb.header.stamp_ns
    assert dataclasses.is_dataclass(episode_digest(record(tmp_path / "x", a)))

"""Message schemas: generated code matches the .proto files, every message has a header."""

from __future__ import annotations

import subprocess
import sys

from shared import msgs
from shared.msgs import generate


def test_generated_code_matches_protos():
    assert generate.check() == []


def test_generate_check_cli_exit_code():
    out = subprocess.run(
        [sys.executable, str(generate.MSG_DIR / "generate.py"), "--check"], capture_output=True, text=True
    )
    assert out.returncode == 0, out.stdout + out.stderr


def test_every_digitnav_message_carries_the_header():
    ours = [c for name, c in msgs.MESSAGE_TYPES.items() if name.startswith("digitnav.")]
    assert len(ours) >= 11
    for cls in ours:
        assert msgs.has_header(cls), cls.DESCRIPTOR.full_name
    for field in ("seq", "stamp_ns", "sim_time_s", "cause_stamp_ns"):
        assert field in msgs.Header.DESCRIPTOR.fields_by_name


def test_roundtrip_robot_state():
    m = msgs.RobotState()
    m.header.seq = 7
    m.joint_position_rad.extend([0.1 * i for i in range(20)])
    back = msgs.RobotState.FromString(m.SerializeToString())
    assert back == m


def test_no_pickle_anywhere_in_the_code():
    from pathlib import Path

    repo = Path(__file__).resolve().parents[2]
    offenders = []
    for p in list(repo.glob("shared/**/*.py")) + list(repo.glob("services/**/*.py")):
        text = p.read_text()
        if "import pickle" in text or "pickle.load" in text:
            offenders.append(str(p))
    assert offenders == []


def test_one_crowd_shape_rule_for_every_consumer():
    from services.mpc.service import MpcService
    from services.planner.service import PlannerService

    ok = msgs.CrowdState(id=[1, 2], x_m=[0.0, 1.0], y_m=[0.0, 1.0], vx_mps=[0.0, 0.1], vy_mps=[0.0, 0.0])
    assert msgs.crowd_is_consistent(ok)
    ok.radius_m.extend([0.25, 0.3])
    assert msgs.crowd_is_consistent(ok)
    for field, extra in (("id", 9), ("x_m", 2.0), ("y_m", 2.0), ("vx_mps", 0.5), ("vy_mps", 0.5), ("radius_m", 0.2)):
        bad = msgs.CrowdState()
        bad.CopyFrom(ok)
        getattr(bad, field).append(extra)  # one pedestrian too many in one field: an attacker's favourite
        assert not msgs.crowd_is_consistent(bad), field
    # the services apply this rule, not one of their own
    for cls in (MpcService, PlannerService):
        assert not hasattr(cls, "_valid_crowd"), cls


def test_every_repeated_field_and_string_has_a_bound():
    import robot_model as rm
    from shared.msgs.bounds import NUM_JOINTS, unbounded_fields

    assert NUM_JOINTS == rm.NUM_JOINTS
    missing = [f for name, cls in msgs.MESSAGE_TYPES.items() if name.startswith("digitnav.")
               for f in unbounded_fields(cls.DESCRIPTOR)]  # fmt: skip
    assert missing == []


def test_bounds_refuse_oversize_and_short_shapes_nested_included():
    from shared.msgs.bounds import bounds_checker

    check = bounds_checker(msgs.StepCommand.DESCRIPTOR)
    assert check(msgs.StepCommand(horizon_x_m=[0.0] * 9)) == ""
    assert check(msgs.StepCommand(horizon_x_m=[0.0] * 10**6)) == "horizon_x_m>64"  # the attack of issue 14
    path = msgs.Path(x_m=[0.0] * 8)
    path.samples.add(x_m=[0.0] * 65)
    assert bounds_checker(msgs.Path.DESCRIPTOR)(path) == "x_m>64"
    assert bounds_checker(msgs.JointCommand.DESCRIPTOR)(msgs.JointCommand(torque_nm=[0.0] * 3)) == "torque_nm<20"
    h = msgs.Goal()
    h.header.source = "x" * 65
    assert bounds_checker(msgs.Goal.DESCRIPTOR)(h) == "source>64"

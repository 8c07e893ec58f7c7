"""The viz service turns path, step command and gait status into one Foxglove SceneUpdate."""

from __future__ import annotations

import json
import time
from pathlib import Path

from services.viz.__main__ import VizService
from shared import msgs, topics
from shared.transport import Bus
from tests.conftest import running


def test_plan_scene_over_zenoh(router_endpoint, namespace):
    got: list[msgs.SceneUpdate] = []
    with running(VizService(Bus("viz", namespace=namespace))):
        peer = Bus("tester", namespace=namespace)
        try:
            peer.subscribe(topics.PLAN_SCENE, got.append)
            path_pub, step_pub, gait_pub = (peer.publisher(t) for t in (topics.PATH, topics.STEP_COMMAND, topics.GAIT))
            time.sleep(0.5)
            path = msgs.Path(x_m=[0.3 * k for k in range(8)], y_m=[0.0] * 8, dt_s=0.4)
            for _ in range(3):
                path.samples.add(x_m=[0.3 * k for k in range(8)], y_m=[0.1] * 8)
            path_pub.publish(path)
            step_pub.publish(msgs.StepCommand(horizon_x_m=[0.0, 0.3, 0.6], horizon_y_m=[0.0, 0.0, 0.0]))
            for k in range(3):
                g = msgs.GaitStatus(step_index=k)
                g.stance_foot_position_m.extend([0.2 * k, 0.2 * (-1) ** k, 0.0])
                gait_pub.publish(g)
            end = time.monotonic() + 3
            while time.monotonic() < end and not (got and len(got[-1].entities) == 4):
                time.sleep(0.05)
        finally:
            peer.close()
    ents = {e.id: e for e in got[-1].entities}
    assert set(ents) == {"path", "samples", "horizon", "footsteps"}
    assert len(ents["path"].lines[0].points) == 8 and len(ents["samples"].lines) == 3
    assert len(ents["horizon"].spheres) == 3 and len(ents["footsteps"].cubes) == 3


def test_foxglove_layout_names_the_scene_topics():
    layout = json.loads((Path(__file__).resolve().parents[1] / "foxglove" / "layout.json").read_text())
    panel = layout["configById"]["3D!scene"]
    assert {"digit/viz/scene", "digit/viz/plan"} <= set(panel["topics"])
    # message paths name the recorded topic as it is in the MCAP (no leading slash: Foxglove's
    # path grammar takes ``digit/gait/status.field``; ``/digit/...`` would be another topic)
    known = {f"digit/{t.key}": t.msg_type for t in vars(topics).values() if isinstance(t, topics.Topic)}
    for make in (topics.diagnostics, topics.events):
        known.update({f"digit/{make(s).key}": make(s).msg_type for s in ("sim", "wbc", "mpc")})
    paths = [p["value"] for c in layout["configById"].values() for p in c.get("paths", [])]
    paths += [c["topicPath"] for c in layout["configById"].values() if "topicPath" in c]
    assert paths
    for path in paths:
        topic, _, fields = path.partition(".")
        assert topic in known, path
        desc = known[topic].DESCRIPTOR
        for name in [f.split("[")[0] for f in fields.split(".") if f]:  # every field exists
            assert name in desc.fields_by_name, path
            field = desc.fields_by_name[name]
            desc = field.message_type if field.message_type is not None else desc

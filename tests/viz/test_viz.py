"""The viz service turns path, step command and gait status into one Foxglove SceneUpdate."""

from __future__ import annotations

import json
from pathlib import Path

from services.viz.__main__ import VizService
from shared import msgs, topics
from shared.transport import Bus
from tests.conftest import running, wait_for


def plan_inputs() -> dict:
    path = msgs.Path(x_m=[0.3 * k for k in range(8)], y_m=[0.0] * 8, dt_s=0.4)
    for _ in range(3):
        path.samples.add(x_m=[0.3 * k for k in range(8)], y_m=[0.1] * 8)
    step = msgs.StepCommand(horizon_x_m=[0.0, 0.3, 0.6], horizon_y_m=[0.0, 0.0, 0.0])
    return {topics.PATH: path, topics.STEP_COMMAND: step}


def gait(k: int) -> msgs.GaitStatus:
    g = msgs.GaitStatus(step_index=k)
    g.stance_foot_position_m.extend([0.2 * k, 0.2 * (-1) ** k, 0.0])
    return g


def check_scene(scene: msgs.SceneUpdate, footsteps: int = 3) -> None:
    ents = {e.id: e for e in scene.entities}
    assert set(ents) == {"path", "samples", "horizon", "footsteps"}
    assert len(ents["path"].lines[0].points) == 8 and len(ents["samples"].lines) == 3
    assert len(ents["horizon"].spheres) == 3 and len(ents["footsteps"].cubes) == footsteps


def test_plan_scene_from_path_step_and_footsteps():
    viz = VizService(None)
    assert viz.update({}, 0.0) == ()  # nothing to draw
    for k in [0, 1, 1, 2]:  # a repeated step index is one footstep
        assert viz.note_footstep(gait(k))
    ((topic, scene, *_),) = viz.update(plan_inputs(), 0.2)
    assert topic is topics.PLAN_SCENE
    check_scene(scene)


def test_plan_scene_over_zenoh(router_endpoint, namespace):
    got: list[msgs.SceneUpdate] = []
    with running(VizService(Bus("viz", namespace=namespace))), Bus("tester", namespace=namespace) as peer:
        peer.subscribe(topics.PLAN_SCENE, got.append)
        pubs = {t: peer.publisher(t) for t in (topics.PATH, topics.STEP_COMMAND, topics.GAIT)}

        def feed() -> bool:
            for topic, msg in plan_inputs().items():
                pubs[topic].publish(msg)
            pubs[topics.GAIT].publish(gait(next(steps)))
            return bool(got) and len(got[-1].entities) == 4 and len(got[-1].entities[-1].cubes) >= 3

        steps = iter(range(100_000))
        assert wait_for(feed, poll_s=0.05)
    check_scene(got[-1], footsteps=len(got[-1].entities[-1].cubes))


def test_foxglove_layout_names_the_scene_topics():
    layout = json.loads((Path(__file__).resolve().parents[2] / "foxglove" / "layout.json").read_text())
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


def test_a_lockstep_scene_draws_the_footholds_before_its_tick_only():
    """In lockstep the gait status of the tick being drawn may or may not have arrived yet: it is
    left out, so what is drawn does not depend on arrival order; earlier ones are drawn."""
    viz = VizService(None)
    for k, t in enumerate((0.1, 0.2, 0.3)):
        g = gait(k)
        g.header.sim_time_s = t
        viz.note_footstep(g)
    cubes = {e.id: e for e in viz.build({}, 0.3).entities}["footsteps"].cubes
    assert len(cubes) == 2  # 0.1 and 0.2, not the status of 0.3 itself
    assert viz.build({}, 0.1).entities == []  # nothing before the first
    assert len({e.id: e for e in viz.build({}).entities}["footsteps"].cubes) == 3  # real time: all

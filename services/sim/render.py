"""Offscreen video of an episode (optional; no test needs it).

Two halves, so no OpenGL ever runs inside the 1 kHz loop:

* ``FrameRecorder``: in the sim loop, copies qpos and the pedestrian mocap positions into
  preallocated arrays at ``fps`` (a ~1 us copy every 33 ticks) and saves them as ``.npz``;
* ``render_frames``: rebuilds the same scene (digit.xml + pedestrian cylinders) and renders the
  frames headless with a camera tracking the pelvis, to MP4 (imageio + ffmpeg) or, without
  ffmpeg, GIF (downscaled to 320x240 at <= 15 fps to keep it small).

Headless OpenGL: the backend is fixed when mujoco is imported, so ``main()`` runs the renderer in
a child process with ``MUJOCO_GL=egl`` first and ``MUJOCO_GL=osmesa`` if that fails. On this
machine (2-vCPU VM, no GPU) EGL works (Mesa's software EGL); osmesa does not (libOSMesa is not
installed); ffmpeg/imageio-ffmpeg are not installed, so the output is a GIF.

    python -m services.sim.render logs/sim_frames.npz logs/episode.mp4        # frames from the service
    python -m services.sim.render --scenario crossing --seconds 8 logs/crossing.gif  # self-contained preview

The preview mode simulates in-process with a stiff joint PD holding the stand pose (the robot
stands while the crowd moves); walking needs the stack (wbc/mpc/planner over Zenoh).
"""

from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np

GIF_SIZE = (320, 240)
GIF_MAX_FPS = 15.0


class FrameRecorder:
    """Preallocated pose capture at ``fps`` of sim time (call ``capture`` after every tick)."""

    def __init__(self, model, control_dt_s: float, fps: float, max_seconds: float) -> None:
        self.every_ticks = max(1, round(1.0 / (fps * control_dt_s)))
        self.fps = 1.0 / (self.every_ticks * control_dt_s)
        capacity = int(max_seconds * self.fps) + 1
        self.qpos = np.zeros((capacity, model.nq))
        self.mocap = np.zeros((capacity, model.nmocap, 3))
        self.count = 0

    def capture(self, tick: int, data) -> None:
        if tick % self.every_ticks or self.count >= len(self.qpos):
            return
        self.qpos[self.count] = data.qpos
        self.mocap[self.count] = data.mocap_pos
        self.count += 1

    def save(self, path: str | Path, radii_m: np.ndarray, collide: bool, goal_xy) -> Path:
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        np.savez_compressed(
            path,
            qpos=self.qpos[: self.count],
            mocap=self.mocap[: self.count],
            fps=self.fps,
            radii=np.asarray(radii_m, dtype=float),
            collide=collide,
            goal=np.asarray(goal_xy if goal_xy is not None else (np.nan, np.nan), dtype=float),
        )
        return path


def _ffmpeg_available() -> bool:
    try:
        import imageio_ffmpeg  # noqa: F401

        return True
    except ImportError:
        return shutil.which("ffmpeg") is not None


def render_frames(frames_path: str | Path, out_path: str | Path, width: int = 640, height: int = 480) -> Path:
    """Render a FrameRecorder file to video; returns the written path (suffix may become .gif)."""
    import imageio.v2 as imageio
    import mujoco

    from services.sim.scene import build_model

    z = np.load(frames_path)
    goal = z["goal"]
    model = build_model(z["radii"], bool(z["collide"]), None if np.isnan(goal).any() else tuple(goal))
    data = mujoco.MjData(model)
    out = Path(out_path)
    fps = float(z["fps"])
    if out.suffix.lower() != ".gif" and not _ffmpeg_available():
        out = out.with_suffix(".gif")
        print(f"[render] ffmpeg not available: writing {out}", file=sys.stderr)
    stride = 1
    if out.suffix.lower() == ".gif":
        width, height = GIF_SIZE
        stride = max(1, round(fps / GIF_MAX_FPS))
    model.vis.global_.offwidth = max(model.vis.global_.offwidth, width)
    model.vis.global_.offheight = max(model.vis.global_.offheight, height)
    # digit.xml has one overhead light: brighten the headlight so the floor and the crowd read well.
    model.vis.headlight.ambient[:] = 0.45
    model.vis.headlight.diffuse[:] = 0.6
    renderer = mujoco.Renderer(model, height, width)
    cam = mujoco.MjvCamera()
    cam.type = mujoco.mjtCamera.mjCAMERA_TRACKING
    cam.trackbodyid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "pelvis")
    # Behind and above the robot, looking along +x (the scenarios' walking direction).
    cam.distance, cam.elevation, cam.azimuth = 7.0, -30.0, 0.0
    out.parent.mkdir(parents=True, exist_ok=True)
    kwargs = {"duration": stride / fps, "loop": 0} if out.suffix.lower() == ".gif" else {"fps": fps}
    with imageio.get_writer(out, **kwargs) as writer:
        for i in range(0, len(z["qpos"]), stride):
            data.qpos[:] = z["qpos"][i]
            data.mocap_pos[:] = z["mocap"][i]
            mujoco.mj_kinematics(model, data)
            renderer.update_scene(data, camera=cam)
            writer.append_data(renderer.render())
    renderer.close()
    return out


def preview_frames(scenario: str, seconds: float, frames_path: Path, fps: float = 30.0) -> Path:
    """Simulate a scenario in-process (robot held standing by a stiff PD) and save its frames."""
    from services.sim.config import SimConfig
    from services.sim.core import SimCore
    from shared.config import from_dict

    cfg = from_dict({"crowd": {"scenario": scenario}}, SimConfig)
    core = SimCore(cfg)
    rec = FrameRecorder(core.model, core.control_dt_s, fps, seconds)
    q_stand = core.data.qpos[7:].copy()
    kp, kd = 1000.0, 20.0  # docs/ROBOT.md "Standing": 800-1400 Nm/rad holds a stand without balance control
    for _ in range(int(seconds / core.control_dt_s)):
        core.apply_command(kp * (q_stand - core.data.qpos[7:]) - kd * core.data.qvel[6:])
        core.step_tick()
        rec.capture(core.tick, core.data)
    return rec.save(frames_path, core.crowd.radius, cfg.crowd.pedestrians_collide, core.scenario.robot.goal_m)


def render_with_fallback(frames_path: Path, out_path: Path, extra: list[str] | None = None) -> int:
    """Render in a child process, trying MUJOCO_GL=egl then osmesa; returns the child's exit code."""
    rc = 1
    for backend in ("egl", "osmesa"):
        env = dict(os.environ, MUJOCO_GL=backend)
        cmd = [sys.executable, "-m", "services.sim.render", str(frames_path), str(out_path), *(extra or [])]
        rc = subprocess.run(cmd, env=env, check=False).returncode
        if rc == 0:
            return 0
        print(f"[render] MUJOCO_GL={backend} failed (exit {rc})", file=sys.stderr)
    return rc


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description="Render a sim episode offscreen (MP4, or GIF without ffmpeg).")
    ap.add_argument("inputs", nargs="+", help="FRAMES.npz OUT, or OUT with --scenario")
    ap.add_argument("--scenario", default=None, help="simulate this scenario in-process instead of reading frames")
    ap.add_argument("--seconds", type=float, default=8.0)
    ap.add_argument("--width", type=int, default=640)
    ap.add_argument("--height", type=int, default=480)
    args = ap.parse_args(argv)
    size = ["--width", str(args.width), "--height", str(args.height)]
    if args.scenario:
        out = Path(args.inputs[-1])
        frames = preview_frames(args.scenario, args.seconds, out.with_suffix(".frames.npz"))
        return render_with_fallback(frames, out, size)
    if len(args.inputs) != 2:
        ap.error("expected FRAMES.npz OUT")
    frames, out = Path(args.inputs[0]), Path(args.inputs[1])
    if "MUJOCO_GL" not in os.environ:
        return render_with_fallback(frames, out, size)
    written = render_frames(frames, out, args.width, args.height)
    print(f"[render] wrote {written} (MUJOCO_GL={os.environ['MUJOCO_GL']})")
    return 0


if __name__ == "__main__":
    sys.exit(main())

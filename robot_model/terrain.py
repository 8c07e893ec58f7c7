"""Terrain for the lockstep harness: digit.xml plus static ground geoms, composed with MjSpec.

digit.xml is never edited. A terrain is a ground profile along world x, piecewise linear: each
``Segment`` becomes one box whose top face is that piece (tilted for a slope), as wide as
``half_width_m`` either side of y = 0. Outside the segments the ground is the floor plane, which
is moved to the lowest height of the profile. So a way down (downhill, step down) starts on a
platform at z = 0 and the robot starts at its usual keyframe in every terrain, on the flat.

Every terrain geom is named ``GROUND_GEOM_PREFIX...`` and collides like the floor, so
robot_model.contacts counts foot forces on it and treats any other robot geom touching it as a
fall.

    from robot_model import terrain
    model, data = terrain.load_mujoco(terrain.slope(5.0))    # at the 'stand' keyframe
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import mujoco

import robot_model as rm

#: how far the profile reaches behind the start and ahead of it (m); walks stay well inside
X_BEHIND_M: float = -10.0
X_AHEAD_M: float = 40.0
BOX_THICKNESS_M: float = 0.2  # of a sloped box, below its top face
TERRAIN_RGBA = (0.62, 0.66, 0.74, 1.0)


@dataclass(frozen=True)
class Segment:
    """One straight piece of the ground profile: top surface from (x0, z0) to (x1, z1)."""

    x0: float
    x1: float
    z0: float
    z1: float

    def height_at(self, x: float) -> float:
        return self.z0 + (self.z1 - self.z0) * (x - self.x0) / (self.x1 - self.x0)


@dataclass(frozen=True)
class Terrain:
    """A ground profile along x (segments in x order, not overlapping), the floor plane elsewhere."""

    name: str
    segments: tuple[Segment, ...] = ()
    floor_z_m: float = 0.0  # height of the floor plane, the ground outside the segments
    half_width_m: float = 2.0
    start_x_m: float = 0.0  # where the terrain feature starts (the end of the flat approach)

    def height_at(self, x: float) -> float:
        """Ground height at world x (inside the strip |y| <= half_width_m)."""
        for s in self.segments:
            if s.x0 <= x < s.x1:
                return s.height_at(x)
        return self.floor_z_m


def flat() -> Terrain:
    return Terrain("flat")


def slope(angle_deg: float, start_x_m: float = 1.0, length_m: float = 8.0) -> Terrain:
    """Flat approach up to ``start_x_m``, then a slope (positive = uphill) of ``length_m``, then flat."""
    rise = length_m * math.tan(math.radians(angle_deg))
    x1 = start_x_m + length_m
    kind = "up" if angle_deg > 0 else "down"
    name = f"slope_{kind}_{abs(angle_deg):g}deg"
    if rise > 0.0:  # the floor is the approach; a plateau at the top
        segs = (Segment(start_x_m, x1, 0.0, rise), Segment(x1, X_AHEAD_M, rise, rise))
        return Terrain(name, segs, 0.0, start_x_m=start_x_m)
    # a start platform at z = 0; the floor is the bottom
    segs = (Segment(X_BEHIND_M, start_x_m, 0.0, 0.0), Segment(start_x_m, x1, 0.0, rise))
    return Terrain(name, segs, rise, start_x_m=start_x_m)


def step(height_m: float, start_x_m: float = 1.0) -> Terrain:
    """Flat approach up to ``start_x_m``, then the ground ``height_m`` higher (lower if negative)."""
    name = f"step_{'up' if height_m > 0 else 'down'}_{abs(height_m) * 100:g}cm"
    if height_m > 0.0:
        return Terrain(name, (Segment(start_x_m, X_AHEAD_M, height_m, height_m),), 0.0, start_x_m=start_x_m)
    return Terrain(name, (Segment(X_BEHIND_M, start_x_m, 0.0, 0.0),), height_m, start_x_m=start_x_m)


def build_spec(terrain: Terrain) -> mujoco.MjSpec:
    """digit.xml's spec with the floor moved to ``terrain.floor_z_m`` and one box per segment."""
    spec = mujoco.MjSpec.from_file(str(rm.MODEL_PATH))
    floor = spec.geom(rm.FLOOR_GEOM)
    floor.pos = [0.0, 0.0, terrain.floor_z_m]
    # the terrain touches the robot as the floor does (same filtering bits and contact parameters)
    contact = {
        "contype": floor.contype,
        "conaffinity": floor.conaffinity,
        "condim": floor.condim,
        "friction": list(floor.friction),
        "solref": list(floor.solref),
        "solimp": list(floor.solimp),
        "priority": floor.priority,
    }
    for i, seg in enumerate(terrain.segments):
        dx, dz = seg.x1 - seg.x0, seg.z1 - seg.z0
        length = math.hypot(dx, dz)
        if length <= 0.0:
            continue
        angle = math.atan2(dz, dx)  # > 0 uphill
        # flat pieces reach down to the floor (a step has a vertical face); sloped ones are a thick plate
        thick = BOX_THICKNESS_M if dz != 0.0 else max(seg.z0 - terrain.floor_z_m, 0.0)
        if thick <= 0.0:
            continue  # level with the floor: the floor is that ground already
        nx, nz = -math.sin(angle), math.cos(angle)  # top-face normal
        cx = 0.5 * (seg.x0 + seg.x1) - 0.5 * thick * nx
        cz = 0.5 * (seg.z0 + seg.z1) - 0.5 * thick * nz
        # a rotation about y by -angle tilts the box's +x up by angle
        quat = [math.cos(-0.5 * angle), 0.0, math.sin(-0.5 * angle), 0.0]
        spec.worldbody.add_geom(
            name=f"{rm.GROUND_GEOM_PREFIX}{terrain.name}_{i}",
            type=mujoco.mjtGeom.mjGEOM_BOX,
            size=[0.5 * length, terrain.half_width_m, 0.5 * thick],
            pos=[cx, 0.0, cz],
            quat=quat,
            rgba=list(TERRAIN_RGBA),
            **contact,
        )
    return spec


def load_mujoco(terrain: Terrain) -> tuple[mujoco.MjModel, mujoco.MjData]:
    """Like ``robot_model.load_mujoco``, on ``terrain``: data at the ``stand`` keyframe, forward computed."""
    model = build_spec(terrain).compile()
    data = mujoco.MjData(model)
    key = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_KEY, rm.STAND_KEYFRAME)
    mujoco.mj_resetDataKeyframe(model, data, key)
    mujoco.mj_forward(model, data)
    return model, data


__all__ = ["Segment", "Terrain", "flat", "slope", "step", "build_spec", "load_mujoco", "X_BEHIND_M", "X_AHEAD_M"]

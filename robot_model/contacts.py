"""Contact queries on a MuJoCo model of digit.xml: foot forces and fall detection.

Shared by the sim service, the controller tests and the walking report so that "fallen" means
the same thing everywhere: the pelvis is less than ``FALL_PELVIS_HEIGHT_M`` above the ground
under it, or any robot geom other than a foot touches the ground. The ground is the floor plus
any terrain geoms (named ``GROUND_GEOM_PREFIX...``, see robot_model.terrain).
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from robot_model import BASE_BODY, FLOOR_GEOM, FOOT_GEOMS, GROUND_GEOM_PREFIX

FALL_PELVIS_HEIGHT_M: float = 0.6
_DOWN = np.array((0.0, 0.0, -1.0))


@dataclass(frozen=True)
class FallStatus:
    fallen: bool
    reason: str  # "" when not fallen


def ground_geom_ids(model: mujoco.MjModel) -> frozenset[int]:
    """Geom ids of the ground: the floor and every geom named ``GROUND_GEOM_PREFIX...``."""
    ids = {mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, FLOOR_GEOM)}
    for g in range(model.ngeom):
        name = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_GEOM, g)
        if name and name.startswith(GROUND_GEOM_PREFIX):
            ids.add(g)
    ids.discard(-1)
    return frozenset(ids)


class ContactReader:
    """Per-model lookups done once; then cheap per-step queries on an MjData."""

    def __init__(self, model: mujoco.MjModel) -> None:
        self.model = model
        self.floor_id = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, FLOOR_GEOM)
        self.ground_ids = ground_geom_ids(model)
        # Terrain only: with the bare floor the ground is the plane at its height, no ray needed.
        self._terrain_ids = tuple(sorted(self.ground_ids - {self.floor_id}))
        self._floor_z = float(model.geom_pos[self.floor_id, 2]) if self.floor_id >= 0 else 0.0
        self.foot_ids = tuple(mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_GEOM, g) for g in FOOT_GEOMS)
        self.pelvis_id = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, BASE_BODY)
        self._wrench = np.zeros(6)

    def foot_forces(self, data: mujoco.MjData, out: np.ndarray | None = None) -> np.ndarray:
        """Ground normal force (N, >= 0) on [left, right] foot, summed over contact points."""
        forces = np.zeros(2) if out is None else out
        forces[:] = 0.0
        ground = self.ground_ids
        for i in range(data.ncon):
            c = data.contact[i]
            g1, g2 = c.geom1, c.geom2
            if g1 in ground:
                other = g2
            elif g2 in ground:
                other = g1
            else:
                continue
            for side, foot in enumerate(self.foot_ids):
                if other == foot:
                    mujoco.mj_contactForce(self.model, data, i, self._wrench)
                    forces[side] += self._wrench[0]  # contact-frame normal component
        return forces

    def ground_height_below(self, data: mujoco.MjData, xyz: np.ndarray) -> float:
        """Height of the highest ground surface below ``xyz`` (the floor's if nothing else is there)."""
        best = self._floor_z
        m = self.model
        for g in self._terrain_ids:
            # a ray down against this geom alone: the robot's own geoms cannot hide the ground
            dist = mujoco.mju_rayGeom(data.geom_xpos[g], data.geom_xmat[g], m.geom_size[g], xyz, _DOWN, m.geom_type[g])
            if dist >= 0.0:
                best = max(best, float(xyz[2]) - dist)
        return best

    def fall_status(self, data: mujoco.MjData) -> FallStatus:
        """The project-wide fall check (pelvis too low above the ground, or a non-foot geom on the ground)."""
        pelvis = data.xpos[self.pelvis_id]
        height = float(pelvis[2]) - (self.ground_height_below(data, pelvis) if self._terrain_ids else self._floor_z)
        if height < FALL_PELVIS_HEIGHT_M:
            return FallStatus(True, f"pelvis height {height:.3f} m < {FALL_PELVIS_HEIGHT_M} m")
        ground = self.ground_ids
        for i in range(data.ncon):
            c = data.contact[i]
            if c.geom1 in ground:
                other, floor = c.geom2, c.geom1
            elif c.geom2 in ground:
                other, floor = c.geom1, c.geom2
            else:
                continue
            if other not in self.foot_ids:
                name = mujoco.mj_id2name(self.model, mujoco.mjtObj.mjOBJ_GEOM, other)
                where = "the floor" if floor == self.floor_id else f"the ground ('{self.model.geom(floor).name}')"
                return FallStatus(True, f"non-foot geom '{name or other}' touches {where}")
        return FallStatus(False, "")

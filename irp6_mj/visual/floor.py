"""The floor under the arm: its height and how close the arm's links come to it.

The scene's floor is an infinite plane (``models/scene.xml``). The lowest point of
every moving geom is computed exactly for the arm's primitives (sphere, capsule,
cylinder, box) from the geom's world placement, and from its bounding box for any other
type, so a pose that would put a link through the floor can be reported before it is
drawn.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

FLOOR_CLEARANCE = 0.0
"""Height [m] above the floor below which a link counts as going through it."""


def floor_height(model: mujoco.MjModel) -> float | None:
    """Height [m] of the model's highest horizontal plane geom (the floor); None without one."""
    heights = [
        float(model.geom_pos[i][2])
        for i in range(model.ngeom)
        if model.geom_type[i] == mujoco.mjtGeom.mjGEOM_PLANE and model.geom_bodyid[i] == 0
    ]
    return max(heights) if heights else None


def moving_geoms(model: mujoco.MjModel) -> list[int]:
    """Ids of the visible (groups 0-2) geoms on bodies that move with a joint."""
    return [
        i
        for i in range(model.ngeom)
        if model.geom_type[i] != mujoco.mjtGeom.mjGEOM_PLANE
        and model.geom_group[i] < 3
        and model.body_weldid[model.geom_bodyid[i]] != 0
    ]


def geom_bottoms(model: mujoco.MjModel, data: mujoco.MjData, geoms: list[int]) -> np.ndarray:
    """Lowest world height [m] of each of ``geoms`` at the placement in ``data`` (kinematics done)."""
    out = np.empty(len(geoms))
    for k, g in enumerate(geoms):
        z = data.geom_xpos[g][2]
        axis_z = data.geom_xmat[g].reshape(3, 3)[2]  # world z of the geom's local x, y, z axes
        size, kind = model.geom_size[g], model.geom_type[g]
        if kind == mujoco.mjtGeom.mjGEOM_SPHERE:
            drop = size[0]
        elif kind == mujoco.mjtGeom.mjGEOM_CAPSULE:
            drop = size[1] * abs(axis_z[2]) + size[0]
        elif kind == mujoco.mjtGeom.mjGEOM_CYLINDER:
            drop = size[1] * abs(axis_z[2]) + size[0] * np.sqrt(max(0.0, 1.0 - axis_z[2] ** 2))
        elif kind == mujoco.mjtGeom.mjGEOM_BOX:
            drop = float(np.abs(axis_z) @ size)
        else:  # bounding box of anything else (meshes, ellipsoids): conservative
            centre, half = model.geom_aabb[g][:3], model.geom_aabb[g][3:]
            z = z + axis_z @ centre
            drop = float(np.abs(axis_z) @ half)
        out[k] = z - drop
    return out


@dataclass(frozen=True)
class FloorCheck:
    """How close the arm came to the floor over a set of poses.

    Attributes:
        floor: floor height [m].
        lowest: lowest point of any moving link [m].
        pose_index: index of the pose that reached ``lowest``.
        geom: name of the geom that reached it (its body and id when unnamed).
    """

    floor: float
    lowest: float
    pose_index: int
    geom: str

    @property
    def clearance(self) -> float:
        """Height [m] of the lowest link point above the floor (negative: through it)."""
        return self.lowest - self.floor

    @property
    def through_floor(self) -> bool:
        """Whether some pose puts a link below the floor."""
        return self.clearance < FLOOR_CLEARANCE


def check_floor(model: mujoco.MjModel, poses: np.ndarray) -> FloorCheck | None:
    """Lowest point of the arm's moving links over ``poses`` against the floor.

    Args:
        model: the model (with its floor plane, e.g. ``models/scene.xml``).
        poses: joint positions [rad or m], (P, n).

    Returns:
        The check, or None when the model has no floor or ``poses`` is empty.
    """
    floor = floor_height(model)
    poses = np.atleast_2d(np.asarray(poses, float))
    geoms = moving_geoms(model)
    if floor is None or poses.shape[0] == 0 or not geoms:
        return None
    data = mujoco.MjData(model)
    best = (np.inf, 0, geoms[0])
    for p, q in enumerate(poses):
        data.qpos[:] = q
        mujoco.mj_kinematics(model, data)
        bottoms = geom_bottoms(model, data, geoms)
        k = int(np.argmin(bottoms))
        if bottoms[k] < best[0]:
            best = (float(bottoms[k]), p, geoms[k])
    g = best[2]
    name = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_GEOM, g)
    if not name:
        body = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_BODY, model.geom_bodyid[g]) or "?"
        name = f"{body} (geom {g})"
    return FloorCheck(floor=floor, lowest=best[0], pose_index=best[1], geom=name)

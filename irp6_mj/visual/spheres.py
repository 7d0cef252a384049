"""Spheres [m] that cover the arm's visible geoms over a set of poses (:func:`pose_spheres`;
a point is a sphere of radius 0): what the fitted camera
(:func:`irp6_mj.visual.camera.fit_camera`) keeps in frame."""

from __future__ import annotations

import mujoco
import numpy as np

from irp6_mj.visual.floor import moving_geoms

RIM_POINTS = 16
"""Points on each end circle of a cylinder in :func:`pose_spheres`."""


def _geom_spheres(model: mujoco.MjModel, g: int) -> tuple[np.ndarray, np.ndarray]:
    """Spheres in the geom's own frame that cover geom ``g``: centres (N, 3) [m], radii (N,) [m].

    Spheres are covered exactly, capsules by the spheres at the two ends of their axis
    (exact for the camera's fit, whose conditions are linear along the axis, so the axis's
    ends bind), cylinders by points on their end circles, boxes by their corners,
    anything else by its bounding box's corners.
    """
    size, kind = model.geom_size[g], model.geom_type[g]
    signs = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)], float)
    if kind == mujoco.mjtGeom.mjGEOM_SPHERE:
        return np.zeros((1, 3)), np.array([size[0]])
    if kind == mujoco.mjtGeom.mjGEOM_CAPSULE:
        r, h = size[0], size[1]
        return np.array([[0.0, 0.0, -h], [0.0, 0.0, h]]), np.full(2, r)
    if kind == mujoco.mjtGeom.mjGEOM_CYLINDER:
        r, h = size[0], size[1]
        a = np.linspace(0, 2 * np.pi, RIM_POINTS, endpoint=False)
        rim = np.column_stack([r * np.cos(a), r * np.sin(a)])
        pts = np.vstack([np.column_stack([rim, np.full(a.size, z)]) for z in (-h, h)])
        return pts, np.zeros(len(pts))
    if kind == mujoco.mjtGeom.mjGEOM_BOX:
        return signs * size[:3], np.zeros(8)
    centre, half = model.geom_aabb[g][:3], model.geom_aabb[g][3:]
    return centre + signs * half, np.zeros(8)


def pose_spheres(model: mujoco.MjModel, poses: np.ndarray, *, static: bool = True) -> tuple[np.ndarray, np.ndarray]:
    """Spheres [m] that cover the arm's visible geoms over ``poses`` (a point is a sphere of radius 0).

    Args:
        model: the model.
        poses: joint positions [rad or m], (P, n).
        static: include (once) the visible geoms that do not move, the pedestal; planes
            (the floor) never count.

    Returns:
        ``(centres, radii)``: world centres (N, 3) [m] and radii (N,) [m].
    """
    data = mujoco.MjData(model)
    moving = moving_geoms(model)
    fixed = [
        i
        for i in range(model.ngeom)
        if static
        and model.geom_type[i] != mujoco.mjtGeom.mjGEOM_PLANE
        and model.geom_group[i] < 3
        and model.body_weldid[model.geom_bodyid[i]] == 0
    ]
    local = {g: _geom_spheres(model, g) for g in moving + fixed}

    def place(geoms: list[int]) -> tuple[np.ndarray, np.ndarray]:
        c = [local[g][0] @ data.geom_xmat[g].reshape(3, 3).T + data.geom_xpos[g] for g in geoms]
        return np.vstack(c), np.concatenate([local[g][1] for g in geoms])

    centres, radii = [], []
    for p, q in enumerate(np.atleast_2d(poses)):
        data.qpos[:] = q
        mujoco.mj_kinematics(model, data)
        for geoms in (moving, fixed) if p == 0 else (moving,):
            if geoms:
                c, r = place(geoms)
                centres.append(c)
                radii.append(r)
    if not centres:
        return np.zeros((0, 3)), np.zeros(0)
    return np.vstack(centres), np.concatenate(radii)

"""The desired-pose ghost and the red tint of joints outside their range, as the frame
renderer (:mod:`irp6_mj.visual.renderer`) and the interactive viewer
(:mod:`irp6_mj.visual.viewer_scene`) both draw them: their colours, the tolerances [m], [-]
below which a link gets no ghost copy, the blend of the ghost's image over the arm's, and
the geoms each joint's tint colours."""

from __future__ import annotations

import mujoco
import numpy as np

GHOST_RGB = (0.35, 0.8, 1.0)
"""Colour of the desired-pose ghost."""
GHOST_ALPHA = 0.45
"""Opacity of the ghost composited over the rendered arm [-]."""
GHOST_RGBA = (*GHOST_RGB, GHOST_ALPHA)
"""Ghost colour and opacity as one RGBA tuple (for drawing a ghost in other scenes)."""
LIMIT_RGBA = (0.95, 0.08, 0.05, 1.0)
"""Tint of the links whose joint is outside its range."""
GHOST_POS_TOL = 2e-3
"""Ghost copies are drawn for geoms whose desired position differs by more [m] ..."""
GHOST_ROT_TOL = 5e-3
"""... or whose desired rotation matrix differs by more in any entry [-] (about 0.3 deg)."""


def blend_ghost(img: np.ndarray, ghost: np.ndarray, alpha: float = GHOST_ALPHA) -> np.ndarray:
    """Blend the non-black pixels of ``ghost`` over ``img`` with opacity ``alpha`` [-].

    Only the bounding box of the ghost's pixels is touched, so a small ghost costs little.

    Args:
        img: RGB image (H, W, 3), uint8.
        ghost: RGB image of the same size, black (0, 0, 0) where there is no ghost.
        alpha: opacity of the ghost.

    Returns:
        A new image.
    """
    mask = (ghost[..., 0] | ghost[..., 1] | ghost[..., 2]) > 0
    out = img.copy()
    rows, cols = np.flatnonzero(mask.any(axis=1)), np.flatnonzero(mask.any(axis=0))
    if rows.size == 0:
        return out
    box = (slice(rows[0], rows[-1] + 1), slice(cols[0], cols[-1] + 1))
    m, o, g = mask[box], out[box], ghost[box]
    o[m] = (o[m] * (1 - alpha) + g[m] * alpha).astype(np.uint8)
    return out


def ghost_differs(data: mujoco.MjData, ghost_data: mujoco.MjData, geom: int) -> bool:
    """Whether geom ``geom`` sits elsewhere at the ghost's pose than at the actual one (beyond
    :data:`GHOST_POS_TOL` or :data:`GHOST_ROT_TOL`; kinematics done in both)."""
    return bool(
        np.linalg.norm(ghost_data.geom_xpos[geom] - data.geom_xpos[geom]) >= GHOST_POS_TOL
        or np.max(np.abs(ghost_data.geom_xmat[geom] - data.geom_xmat[geom])) >= GHOST_ROT_TOL
    )


def joint_geoms(model: mujoco.MjModel, names: tuple[str, ...] | None = None) -> np.ndarray:
    """Per geom, the index of the joint that moves its body directly, or -1 (the geoms tinted
    when that joint is off its range): the index in ``names`` (a run's joints, matched to
    the model's by name, in order where the model leaves some unnamed), default in
    :class:`~irp6_mj.visual.joints.ArmJoints` order."""
    kinds = (int(mujoco.mjtJoint.mjJNT_HINGE), int(mujoco.mjtJoint.mjJNT_SLIDE))
    ids = [j for j in range(model.njnt) if int(model.jnt_type[j]) in kinds]
    if names is not None:
        index = {name: k for k, name in enumerate(names)}
        pairs = [(index[model.joint(j).name], j) for j in ids if model.joint(j).name in index]
    if names is None or (len(pairs) < len(names) and len(ids) == len(names)):  # unnamed joints: in order
        pairs = list(enumerate(ids))
    body_joint = {int(model.jnt_bodyid[j]): k for k, j in reversed(pairs)}
    return np.array([body_joint.get(int(model.geom_bodyid[g]), -1) for g in range(model.ngeom)], int)

"""Contacts along a run: where the plant's links touched the scene (a floor) or each other.

The controllers' model (M, N, G, F, :mod:`irp6_mj.model.dynamics`) holds no contact force,
so a run in which a link touches something measures the collision as much as the control
law; the commands say so (docs/your-own-arm.md). The IRp-6's scene draws its floor without
contact, so its runs never touch.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

__all__ = ["Contact", "first_contact"]


@dataclass(frozen=True)
class Contact:
    """The first contact of a run.

    Attributes:
        t: time of the first logged step with a contact [s].
        geoms: the names of the two geoms in contact then (``a geom of <body>`` where unnamed).
        steps: logged steps with at least one contact.
    """

    t: float
    geoms: tuple[str, str]
    steps: int


def _name(model: mujoco.MjModel, geom: int) -> str:
    """The geom's name, or ``a geom of <body>`` where it has none."""
    name = mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_GEOM, geom)
    if name:
        return name
    body = int(model.geom_bodyid[geom])
    return f"a geom of {mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_BODY, body) or f'body {body}'}"


def first_contact(model: mujoco.MjModel, t: np.ndarray, q: np.ndarray) -> Contact | None:
    """The first of the poses ``q`` [rad] (K, nq) at times ``t`` [s] (K,) in which two
    geoms of ``model`` touch (MuJoCo's collision detection at that pose, as the plant's
    step finds it), or None if none does or the model has contacts switched off."""
    if model.opt.disableflags & mujoco.mjtDisableBit.mjDSBL_CONTACT:
        return None
    q = np.asarray(q)  # qpos takes the values as floats
    if q.ndim != 2 or q.shape[1] != model.nq or len(t) != q.shape[0]:
        raise ValueError(f"q must be (len(t), nq) = ({len(t)}, {model.nq}), got {q.shape}")
    data = mujoco.MjData(model)
    first, steps = None, 0
    for k, pose in enumerate(q):
        data.qpos[:] = pose
        mujoco.mj_fwdPosition(model, data)
        if data.ncon:
            steps += 1
            if first is None:
                c = data.contact[0]
                first = (float(t[k]), (_name(model, int(c.geom1)), _name(model, int(c.geom2))))
    return None if first is None else Contact(t=first[0], geoms=first[1], steps=steps)

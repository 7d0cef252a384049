"""What the interactive viewer adds to MuJoCo's picture: the ghost, the red tint, the
overlay card and the keys that pause and step.

The same as in the videos (:mod:`irp6_mj.visual.renderer`): :class:`ViewerGhost` puts
translucent copies of the links at q_d into the viewer's ``user_scn`` (only the links
whose place differs from the actual one); :class:`ViewerTint` colours the links of the
joints outside their range red in the viewer's own copy of the model (the simulation's
model is never touched); :func:`viewer_card` is the videos' header and gauges
(:func:`irp6_mj.visual.overlay.overlay_card`), shown with the handle's ``set_images``.
:class:`KeyControls` is the viewer's key callback: space pauses and resumes, the right
arrow steps one frame (:data:`STEP_S`) while paused.
"""

from __future__ import annotations

import threading

import mujoco
import numpy as np

from irp6_mj.visual.ghost import GHOST_RGB, GHOST_RGBA, LIMIT_RGBA, ghost_differs, joint_geoms
from irp6_mj.visual.joints import ArmJoints
from irp6_mj.visual.overlay import frame_text, joint_status, overlay_card

CARD_WIDTH, CARD_HEIGHT = 480, 360
"""Frame size [px] whose overlay the viewer shows (the videos' default panel)."""
STEP_S = 1 / 30
"""Simulated time [s] of one step with the right arrow (one video frame)."""
KEY_SPACE, KEY_RIGHT = 32, 262
"""GLFW key codes of the pause and step keys."""


class ViewerGhost:
    """Draws the desired pose as translucent geoms into a viewer's ``user_scn``."""

    def __init__(self, model: mujoco.MjModel) -> None:
        self.model = model
        self.data = mujoco.MjData(model)
        self.actual = mujoco.MjData(model)
        self.option = mujoco.MjvOption()
        self.perturb = mujoco.MjvPerturb()

    def draw(self, scn: mujoco.MjvScene | None, q: np.ndarray, q_d: np.ndarray) -> int:
        """Fill ``scn`` with the links at ``q_d`` that are not where they are at ``q``; their count."""
        if scn is None:
            return 0
        self.data.qpos[:] = q_d
        self.actual.qpos[:] = q
        mujoco.mj_kinematics(self.model, self.data)
        mujoco.mj_kinematics(self.model, self.actual)
        scn.ngeom = 0
        mujoco.mjv_addGeoms(self.model, self.data, self.option, self.perturb, mujoco.mjtCatBit.mjCAT_DYNAMIC, scn)
        k = 0
        for i in range(scn.ngeom):
            g = scn.geoms[i]
            if g.objtype == mujoco.mjtObj.mjOBJ_GEOM and not ghost_differs(self.actual, self.data, g.objid):
                continue
            if k != i:
                mujoco.mjv_initGeom(scn.geoms[k], int(g.type), np.asarray(g.size, float).copy(),
                                    np.asarray(g.pos, float).copy(), np.asarray(g.mat, float).ravel().copy(),
                                    np.asarray(g.rgba, np.float32).copy())  # fmt: skip
                scn.geoms[k].dataid = g.dataid
            k += 1
        scn.ngeom = k
        for i in range(k):
            g = scn.geoms[i]
            g.rgba[:] = GHOST_RGBA
            g.matid = -1
            g.castshadow = False
            g.transparent = True
        return k


class ViewerTint:
    """Tints, in the viewer's model, the links of the joints outside their range."""

    def __init__(self, model: mujoco.MjModel, joints: ArmJoints) -> None:
        self.model, self.joints = model, joints
        self._geom_joint = joint_geoms(model)
        self._rgba, self._matid = model.geom_rgba.copy(), model.geom_matid.copy()

    def apply(self, q: np.ndarray) -> np.ndarray:
        """Tint the links of the joints of ``q`` outside their range, restore the others; the mask (n,)."""
        bad = self.joints.outside(q)
        for g, j in enumerate(self._geom_joint):
            if j >= 0 and bad[j]:
                self.model.geom_rgba[g] = LIMIT_RGBA
                self.model.geom_matid[g] = -1
            else:
                self.model.geom_rgba[g] = self._rgba[g]
                self.model.geom_matid[g] = self._matid[g]
        return bad


def viewer_card(
    joints: ArmJoints,
    label: str,
    t: float,
    q: np.ndarray,
    q_d: np.ndarray | None,
    *,
    goal: np.ndarray | None = None,
    note: str | None = None,
) -> np.ndarray:
    """The videos' overlay (header and gauges) for the viewer: RGB (h, :data:`CARD_WIDTH`, 3), uint8."""
    legend = tuple(int(255 * c) for c in GHOST_RGB) if q_d is not None else None
    text = frame_text(joints, label, t, q, q_d, goal=goal, note=note)
    return overlay_card(CARD_WIDTH, CARD_HEIGHT, text, joints, q, q_d, status=joint_status(joints, q, goal),
                        legend=legend)  # fmt: skip


class KeyControls:
    """The viewer's key callback (called on the viewer's thread): space pauses and resumes,
    the right arrow asks for one :data:`STEP_S` step while paused."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self.paused = False
        self._steps = 0

    def __call__(self, key: int) -> None:
        with self._lock:
            if key == KEY_SPACE:
                self.paused = not self.paused
            elif key == KEY_RIGHT and self.paused:
                self._steps += 1

    def take_steps(self) -> int:
        """Steps asked for since the last call."""
        with self._lock:
            n, self._steps = self._steps, 0
            return n

"""Off-screen frames of the arm: actual pose, a translucent ghost of the desired pose,
joints outside their range tinted red, and the overlay (header and per-joint gauges).

The ghost is drawn in a second pass: the arm's moving geoms placed at q_d (only those
whose placement differs from the actual one) are rendered alone, opaque and lit, and
blended over the first image with :data:`~irp6_mj.visual.ghost.GHOST_ALPHA`. It shows
"through" the arm (X-ray style), so a ghost that nearly coincides with a link tints it
evenly instead of z-fighting with it, and a ghost hidden behind the arm is still seen. Both
passes share one OpenGL context (making one costs more than a pass).
Under the overlay's opaque bands nothing is rendered: a frame with the overlay renders the
window between them alone (:func:`window_frustum`), a third fewer pixels.
The arm's joints (n, names and ranges) come from the run's limits, or the model
(:class:`~irp6_mj.visual.joints.ArmJoints`).

The OpenGL context comes from :func:`irp6_mj.visual.gl.make_renderer`, the camera from
:mod:`irp6_mj.visual.camera`, the ghost's and the tint's colours, tolerances and blend from
:mod:`irp6_mj.visual.ghost` and the text from :mod:`irp6_mj.visual.overlay`.
"""

from __future__ import annotations

import mujoco
import numpy as np

from irp6_mj.errors import ParameterError
from irp6_mj.visual.camera import CameraSpec, fit_camera
from irp6_mj.visual.ghost import GHOST_RGB, LIMIT_RGBA, blend_ghost, ghost_differs, joint_geoms
from irp6_mj.visual.gl import make_renderer
from irp6_mj.visual.joints import ArmJoints
from irp6_mj.visual.overlay import draw_overlay, frame_text, joint_status, overlay_layout

BAND_RGB = (58, 60, 66)
"""Colour of the overlay's bands before they are dimmed (nothing is rendered under them)."""


def window_frustum(scene: mujoco.MjvScene, rows: tuple[int, int], height: int) -> None:
    """Narrow the scene's camera frustum to image rows ``rows`` = (first, end) of a frame
    ``height`` [px] tall, so that a viewport of ``end - first`` rows renders exactly those rows
    of the full frame (MuJoCo takes the frustum's width from the viewport's aspect)."""
    r0, r1 = rows
    for i in range(2):  # both eyes (the mono picture averages them)
        cam = scene.camera[i]
        top, bottom = float(cam.frustum_top), float(cam.frustum_bottom)
        cam.frustum_top = top - (top - bottom) * r0 / height
        cam.frustum_bottom = top - (top - bottom) * r1 / height


class FrameRenderer:
    """Renders frames of the arm at a pose, with the desired-pose ghost and the overlay.

    Args:
        model: the arm's model (not modified: a copy is rendered, with an off-screen buffer
            of the image's size and the chosen shadow-map size).
        width, height: image size [px].
        camera: see :data:`CameraSpec`; ``None``/``"auto"`` uses :meth:`fit` (or a fit to
            the model's rest pose until :meth:`fit` is called).
        shadows: draw shadows (off by default: barely visible with the scene's lights,
            and 3x slower on a CPU renderer).
        reflection: draw the floor's reflection (doubles the geometry pass).
        shadowsize: shadow map size [px] when ``shadows``.
        joints: the joints the overlay and the tint show (a run's: :meth:`ArmJoints.from_limits
            <irp6_mj.visual.joints.ArmJoints.from_limits>`); default from the model.

    Raises:
        RenderError: if no OpenGL context can be created.
        ParameterError: on a non-positive size or an unknown camera.
    """

    def __init__(
        self,
        model: mujoco.MjModel,
        width: int = 480,
        height: int = 360,
        *,
        camera: CameraSpec = None,
        shadows: bool = False,
        reflection: bool = False,
        shadowsize: int = 2048,
        joints: ArmJoints | None = None,
    ) -> None:
        if int(width) < 8 or int(height) < 8:
            raise ParameterError(f"image size must be at least 8 x 8 px, got {width} x {height}")
        self.width, self.height = int(width), int(height)
        m = model.__copy__()
        # The off-screen buffer is the image's size, not the model's (1920 x 1080 for the IRp-6's
        # scene): each pass clears the whole multisampled buffer, so a larger one costs a sixth
        # more per frame on a CPU renderer and changes no pixel of the image.
        m.vis.global_.offwidth, m.vis.global_.offheight = self.width, self.height
        m.vis.quality.shadowsize = int(shadowsize)
        self.model = m
        self.joints = (joints or ArmJoints.from_model(m)).validated()
        self.data = mujoco.MjData(m)
        self.ghost_data = mujoco.MjData(m)
        self.option = mujoco.MjvOption()
        self.shadows, self.reflection = shadows, reflection
        self._geom_joint = joint_geoms(m, self.joints.names if joints is not None else None)
        self.camera = self._resolve_camera(camera)
        lay = overlay_layout(self.width, self.height, self.joints.n)
        top, end = lay.top, self.height - lay.bottom
        self.window = (top, end) if end - top >= 8 else (0, self.height)
        """Rows (first, end) [px] rendered under an overlay: those between its bands."""
        self._contexts: dict[int, mujoco.Renderer] = {}
        self._context(self.window)

    def _context(self, rows: tuple[int, int]) -> mujoco.Renderer:
        """The context that renders ``rows`` of the frame, made on first use."""
        key = rows[1] - rows[0]
        if key not in self._contexts:
            model = self.model
            ctx = make_renderer(model, self.width, key)
            # A fresh context's first frame may round a pixel differently from every later one:
            # draw one and discard it, so a frame is the same whichever context draws it when.
            warm = mujoco.MjData(model)
            mujoco.mj_kinematics(model, warm)
            ctx.update_scene(warm, self.camera, self.option)
            ctx.render()
            self._contexts[key] = ctx
        return self._contexts[key]

    # -- camera
    def _resolve_camera(self, camera: CameraSpec) -> mujoco.MjvCamera:
        if camera is None or (isinstance(camera, str) and camera == "auto"):
            return fit_camera(self.model, self.model.qpos0[None, :], width=self.width, height=self.height)
        if isinstance(camera, mujoco.MjvCamera):
            return camera
        cam_id = camera
        if isinstance(camera, str):
            cam_id = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_CAMERA, camera)
        names = ["auto"] + [self.model.camera(i).name for i in range(self.model.ncam)]
        if not isinstance(cam_id, int | np.integer) or not 0 <= int(cam_id) < self.model.ncam:
            raise ParameterError(f"unknown camera {camera!r}; expected one of {names}")
        cam = mujoco.MjvCamera()
        cam.type = mujoco.mjtCamera.mjCAMERA_FIXED
        cam.fixedcamid = int(cam_id)
        return cam

    def fit(self, poses: np.ndarray, **kwargs: float | None) -> None:
        """Fit the free camera to ``poses`` [rad] (P, n); kwargs go to :func:`fit_camera`."""
        self.camera = fit_camera(self.model, poses, width=self.width, height=self.height, **kwargs)

    # -- frames
    def render(
        self,
        q: np.ndarray,
        q_d: np.ndarray | None = None,
        *,
        label: str | None = None,
        t: float | None = None,
        note: str | None = None,
        goal: np.ndarray | None = None,
        ghost: bool = True,
        overlay: bool = True,
        highlight: bool = True,
    ) -> np.ndarray:
        """Render the arm at ``q`` [rad] with a ghost at ``q_d`` [rad].

        Args:
            q: actual joint positions [rad], (n,).
            q_d: desired joint positions [rad], (n,); no ghost or error line when None.
            label: controller name for the overlay.
            t: simulation time [s] for the overlay.
            note: an extra overlay segment.
            goal: where the run's reference ends, (n,): a joint whose goal lies beyond its
                range is labelled as such (:func:`~irp6_mj.visual.overlay.limit_status`).
            ghost: draw the translucent desired pose.
            overlay: draw the overlay (needs ``label``).
            highlight: tint the links of joints outside their range red.

        Returns:
            RGB image (height, width, 3), uint8.
        """
        m, d = self.model, self.data
        with_overlay = overlay and label is not None
        rows = self.window if with_overlay else (0, self.height)
        arm = self._context(rows)
        scn = arm.scene
        d.qpos[:] = q
        mujoco.mj_kinematics(m, d)
        arm.update_scene(d, self.camera, self.option)
        if rows != (0, self.height):
            window_frustum(scn, rows, self.height)
        scn.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = self.shadows
        scn.flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = self.reflection
        if highlight:
            bad = self.joints.outside(q)
            if bad.any():
                for i in range(scn.ngeom):
                    g = scn.geoms[i]
                    if g.objtype == mujoco.mjtObj.mjOBJ_GEOM and g.objid >= 0:
                        j = self._geom_joint[g.objid]
                        if j >= 0 and bad[j]:
                            g.rgba[:] = LIMIT_RGBA
        img = arm.render()
        if ghost and q_d is not None:
            img = self._composite_ghost(img, q_d, rows)
        if rows != (0, self.height):
            full = np.empty((self.height, self.width, 3), np.uint8)
            full[:] = BAND_RGB
            full[rows[0] : rows[1]] = img
            img = full
        if with_overlay:
            legend = tuple(int(255 * c) for c in GHOST_RGB) if ghost and q_d is not None else None
            img = draw_overlay(
                img,
                frame_text(self.joints, label, t, q, q_d, goal=goal, note=note),
                self.joints,
                q,
                q_d,
                status=joint_status(self.joints, q, goal),
                legend=legend,
            )
        return img

    def _composite_ghost(self, img: np.ndarray, q_d: np.ndarray, rows: tuple[int, int]) -> np.ndarray:
        """Render the moving geoms at ``q_d`` alone and blend them over ``img``.

        The ghost context's scene is filled at q_d and compacted in place into the ghost
        copies. A geom whose desired placement matches its actual one (within
        :data:`~irp6_mj.visual.ghost.GHOST_POS_TOL`, :data:`~irp6_mj.visual.ghost.GHOST_ROT_TOL`)
        gets no copy, so the ghost appears only where the poses differ.
        """
        m, d, gd = self.model, self.data, self.ghost_data
        gd.qpos[:] = q_d
        mujoco.mj_kinematics(m, gd)
        ctx = self._context(rows)
        ctx.update_scene(gd, self.camera, self.option)
        scn = ctx.scene
        if rows != (0, self.height):
            window_frustum(scn, rows, self.height)
        rgba = np.array([*GHOST_RGB, 1.0], dtype=np.float32)
        k = 0
        for i in range(scn.ngeom):
            g = scn.geoms[i]
            if g.objtype != mujoco.mjtObj.mjOBJ_GEOM or g.category != mujoco.mjtCatBit.mjCAT_DYNAMIC:
                continue
            gid = g.objid
            pos, mat = gd.geom_xpos[gid], gd.geom_xmat[gid]
            if not ghost_differs(d, gd, gid):
                continue
            gtype, size, dataid = int(g.type), np.asarray(g.size, float).copy(), int(g.dataid)
            new = scn.geoms[k]  # k <= i: compacting in place never overwrites an unread geom
            mujoco.mjv_initGeom(new, gtype, size, pos, mat, rgba)
            new.dataid = dataid
            new.category = mujoco.mjtCatBit.mjCAT_DECOR
            new.objtype = mujoco.mjtObj.mjOBJ_UNKNOWN
            new.objid = -1
            new.emission = 0.35
            new.specular = 0.3
            new.shininess = 0.5
            new.castshadow = False
            k += 1
        if k == 0:
            return img
        scn.ngeom = k
        saved = scn.flags.copy()
        for f in (mujoco.mjtRndFlag.mjRND_SKYBOX, mujoco.mjtRndFlag.mjRND_SHADOW, mujoco.mjtRndFlag.mjRND_REFLECTION):
            scn.flags[f] = False
        try:
            ghost = ctx.render()  # black background where no ghost geom is
        finally:
            scn.flags[:] = saved  # the flags outlive mjv_updateScene: restore the skybox
        return blend_ghost(img, ghost)

    def close(self) -> None:
        """Free the GL contexts."""
        for ctx in self._contexts.values():
            ctx.close()
        self._contexts.clear()

    def __enter__(self) -> FrameRenderer:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

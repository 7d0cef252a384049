"""Off-screen rendering of the arm: actual pose, a translucent ghost of the desired pose,
joints outside their Table 1 limits tinted red, and a text overlay.

The ghost is drawn in a second pass: the arm's moving geoms placed at q_d (only those
whose placement differs from the actual one) are rendered alone, opaque and lit, and
blended over the first image with :data:`GHOST_ALPHA`. It shows "through" the arm
(X-ray style), so a ghost that nearly coincides with a link tints it evenly instead of
z-fighting with it, and a ghost hidden behind the arm is still seen.

Rendering goes through :class:`mujoco.Renderer`, whose OpenGL context comes from the
backend named by ``MUJOCO_GL`` (:mod:`irp6_mj` picks ``egl`` unless the user chose;
on a machine without a GPU, EGL runs through Mesa's llvmpipe). When no context can be
made, :class:`~irp6_mj.errors.RenderError` says which backends to try.

The default camera is fitted to the run: a free camera at a fixed elevation whose
distance and look-at point keep every link of every pose (actual and desired) in frame,
so the arm is as large as the motion allows.
"""

from __future__ import annotations

import os
import time
import warnings
from collections.abc import Sequence
from functools import lru_cache
from pathlib import Path

import mujoco
import numpy as np
from PIL import Image, ImageDraw, ImageFont

from irp6_mj.errors import ParameterError, RenderError
from irp6_mj.model.params import NJ, PAPER
from irp6_mj.simulation.closed_loop import RunLog

GHOST_RGB = (0.35, 0.8, 1.0)
"""Colour of the desired-pose ghost."""
GHOST_ALPHA = 0.45
"""Opacity of the ghost composited over the rendered arm [-]."""
GHOST_RGBA = (*GHOST_RGB, GHOST_ALPHA)
"""Ghost colour and opacity as one RGBA tuple (for drawing a ghost in other scenes)."""
LIMIT_RGBA = (0.95, 0.08, 0.05, 1.0)
"""Tint of the links whose joint is outside its Table 1 limit."""
GHOST_POS_TOL = 2e-3
"""Ghost copies are drawn for geoms whose desired position differs by more [m] ..."""
GHOST_ROT_TOL = 5e-3
"""... or whose desired rotation matrix differs by more in any entry [-] (about 0.3 deg)."""
OVERLAY_TOP = 0.2
"""Fraction of the image height at the top that the fitted camera keeps free for the overlay."""
DEFAULT_ELEVATION = -18.0
"""Elevation [deg] of the fitted camera (negative: looking down)."""
AZIMUTH_OFFSET = 125.0
"""Fitted camera's azimuth [deg] relative to the arm's mean heading (joint 1 angle)."""

GL_HINT = "try MUJOCO_GL=egl (GPU, or Mesa's llvmpipe on a CPU) or MUJOCO_GL=osmesa (needs libOSMesa)"

CameraSpec = str | int | mujoco.MjvCamera | None
"""``None`` or ``"auto"``: camera fitted to the motion; a model camera's name or id; or
a ready :class:`mujoco.MjvCamera`."""


# --------------------------------------------------------------------------- GL
def gl_backend() -> str:
    """The OpenGL backend MuJoCo uses here (the ``MUJOCO_GL`` value, ``"default"`` if unset)."""
    return os.environ.get("MUJOCO_GL", "") or "default"


def make_renderer(model: mujoco.MjModel, width: int, height: int) -> mujoco.Renderer:
    """Create a :class:`mujoco.Renderer`, turning a GL failure into :class:`RenderError`.

    Args:
        model: the model to render; its off-screen buffer must be at least ``width`` x
            ``height`` (see :class:`FrameRenderer`, which enlarges it on a copy).
        width, height: image size [px].

    Raises:
        RenderError: if no OpenGL context can be created (one line, naming the backends).
        ParameterError: if the image is larger than the model's off-screen buffer.
    """
    buf = (model.vis.global_.offwidth, model.vis.global_.offheight)
    if width > buf[0] or height > buf[1]:
        raise ParameterError(
            f"image {width} x {height} px exceeds the model's off-screen buffer {buf[0]} x {buf[1]} px; "
            "use FrameRenderer (it enlarges the buffer) or set <visual><global offwidth/offheight>"
        )
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # glfw reports its failures as warnings first
            return mujoco.Renderer(model, height=height, width=width)
    except Exception as exc:  # FatalError, ImportError, RuntimeError, EGL/OSMesa errors ...
        text = str(exc).strip()
        first = text.splitlines()[0] if text else type(exc).__name__
        raise RenderError(
            f"cannot create an OpenGL context for off-screen rendering with MUJOCO_GL={gl_backend()} "
            f"({type(exc).__name__}: {first}); {GL_HINT}"
        ) from None


def check_gl(model: mujoco.MjModel | None = None) -> str:
    """Check that off-screen rendering works by rendering one small frame.

    Args:
        model: model to render (default: a one-box scene).

    Returns:
        One line naming the backend and, when PyOpenGL can tell, the GL renderer.

    Raises:
        RenderError: if no OpenGL context can be created or the frame comes back blank.
    """
    if model is None:
        model = mujoco.MjModel.from_xml_string(
            '<mujoco><worldbody><light pos="0 0 2"/><geom type="box" size=".1 .1 .1" rgba="1 0 0 1"/>'
            "</worldbody></mujoco>"
        )
    renderer = make_renderer(model, 64, 48)
    try:
        data = mujoco.MjData(model)
        mujoco.mj_forward(model, data)
        renderer.update_scene(data)
        img = renderer.render()
        info = ""
        try:
            from OpenGL import GL

            name = GL.glGetString(GL.GL_RENDERER)
            version = GL.glGetString(GL.GL_VERSION)
            if name:
                info = f": {name.decode()} / OpenGL {version.decode() if version else '?'}"
        except Exception:  # PyOpenGL absent or bound to another platform: name unknown
            pass
    finally:
        renderer.close()
    if img is None or img.size == 0 or int(img.max()) == 0:
        raise RenderError(f"the OpenGL context with MUJOCO_GL={gl_backend()} renders blank frames; {GL_HINT}")
    return f"MUJOCO_GL={gl_backend()}{info}"


# --------------------------------------------------------------------- log time base
def log_duration(log: RunLog) -> float:
    """Simulated time [s] a log covers: its K samples at Ts plus the final state at K Ts."""
    t = np.asarray(log.t, float)
    if t.size < 2:
        raise ParameterError(f"a log needs at least 2 samples to be rendered or plotted, got {t.size}")
    Ts = float(np.median(np.diff(t)))
    return float(t[-1] + Ts)


def sample_log(log: RunLog, times: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Actual and desired joint positions [rad] at ``times`` [s], linearly interpolated.

    The final state ``q_final`` closes the actual trajectory at :func:`log_duration`; the
    desired pose is held after its last sample. Times outside the log are clamped (a log
    that ended early, e.g. on divergence, holds its last pose).

    Returns:
        ``(q, q_d)``, each of shape ``(len(times), 6)``.
    """
    t = np.asarray(log.t, float)
    t_end = log_duration(log)
    t_ext = np.append(t, t_end)
    q_ext = np.vstack([log.q, np.asarray(log.q_final, float)[None, :]])
    times = np.asarray(times, float)
    q = np.column_stack([np.interp(times, t_ext, q_ext[:, j]) for j in range(q_ext.shape[1])])
    q_d = np.column_stack([np.interp(times, t, log.q_d[:, j]) for j in range(log.q_d.shape[1])])
    return q, q_d


# --------------------------------------------------------------------------- camera
def _camera_axes(azimuth: float, elevation: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Forward, right and up unit vectors of a MuJoCo free camera (angles in degrees)."""
    az, el = np.deg2rad(azimuth), np.deg2rad(elevation)
    fwd = np.array([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)])
    up = np.array([-np.sin(el) * np.cos(az), -np.sin(el) * np.sin(az), np.cos(el)])
    right = np.cross(fwd, up)
    return fwd, right, up


def pose_points(model: mujoco.MjModel, poses: np.ndarray) -> np.ndarray:
    """World positions [m] of the bounding-box corners of the arm's visible geoms over ``poses``.

    Only geoms that move count (the fixed pedestal may be cropped at the bottom of the
    frame, which lets the links fill more of it).

    Args:
        model: the model.
        poses: joint positions [rad], (P, 6).

    Returns:
        Points (P * G * 8, 3) for the G moving geoms of the visible groups (0-2).
    """
    data = mujoco.MjData(model)
    keep = [
        i
        for i in range(model.ngeom)
        if model.geom_type[i] != mujoco.mjtGeom.mjGEOM_PLANE
        and model.geom_group[i] < 3
        and model.body_weldid[model.geom_bodyid[i]] != 0
    ]
    signs = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)], float)
    aabb = model.geom_aabb[keep]  # local centre (3) and half-sizes (3) per geom
    local = aabb[:, None, :3] + signs[None, :, :] * aabb[:, None, 3:]  # (G, 8, 3)
    pts = []
    for q in np.atleast_2d(poses):
        data.qpos[:] = q
        mujoco.mj_kinematics(model, data)
        R = data.geom_xmat[keep].reshape(-1, 3, 3)
        pts.append((np.einsum("gij,gkj->gki", R, local) + data.geom_xpos[keep][:, None, :]).reshape(-1, 3))
    return np.vstack(pts)


def fit_camera(
    model: mujoco.MjModel,
    poses: np.ndarray,
    *,
    width: int = 640,
    height: int = 480,
    azimuth: float | None = None,
    elevation: float = DEFAULT_ELEVATION,
    margin: float = 0.05,
    top_reserve: float = OVERLAY_TOP,
) -> mujoco.MjvCamera:
    """A free camera that keeps the whole arm in frame for every pose in ``poses``.

    Args:
        model: the model (its ``vis.global_.fovy`` is the camera's vertical field of view).
        poses: joint positions [rad] the view must hold, (P, 6): actual and desired.
        width, height: image size [px] (the aspect ratio matters).
        azimuth: camera azimuth [deg]; default: :data:`AZIMUTH_OFFSET` from the circular
            mean of joint 1 over ``poses``, a three-quarter view of the arm's plane.
        elevation: camera elevation [deg], negative looks down.
        margin: fraction of the half-image kept free at the edges [-].
        top_reserve: fraction of the image height at the top kept free (for the overlay).

    Returns:
        A ``mjCAMERA_FREE`` camera.
    """
    poses = np.atleast_2d(np.asarray(poses, float))
    if azimuth is None:
        heading = np.degrees(np.arctan2(np.mean(np.sin(poses[:, 0])), np.mean(np.cos(poses[:, 0]))))
        azimuth = float(heading + AZIMUTH_OFFSET)
    pts = pose_points(model, poses)
    rad = np.zeros(len(pts))
    fwd, right, up = _camera_axes(azimuth, elevation)
    if not 0 <= top_reserve < 0.8:
        raise ParameterError(f"top_reserve must lie in [0, 0.8), got {top_reserve!r}")
    tan_full = np.tan(np.deg2rad(model.vis.global_.fovy) / 2)
    # Vertical window in normalised image coordinates: [-tan_full, tan_full - 2 tan_full top_reserve].
    lo, hi = -tan_full, tan_full * (1 - 2 * top_reserve)
    tan_v = 0.5 * (hi - lo) * (1 - margin)
    tan_h = tan_full * width / height * (1 - margin)
    centre_v = 0.5 * (hi + lo)
    ch, cv = np.cos(np.arctan(tan_h)), np.cos(np.arctan(tan_v))
    lookat = 0.5 * (pts.min(axis=0) + pts.max(axis=0))
    dist = 1.0
    for _ in range(5):  # centre the projected extent, then fit the distance; a few passes converge
        v = pts - lookat
        x, y, z = v @ right, v @ up, v @ fwd
        # A sphere of radius r at depth D + z stays inside a frustum of half-angle a when
        # |x| + r / cos(a) <= tan(a) (D + z); take the smallest D that holds for all.
        dist = float(max(np.max((np.abs(x) + rad / ch) / tan_h - z), np.max((np.abs(y) + rad / cv) / tan_v - z)))
        depth = dist + z
        u_lo, u_hi = np.min((x - rad) / depth), np.max((x + rad) / depth)
        w_lo, w_hi = np.min((y - rad) / depth), np.max((y + rad) / depth)
        lookat = lookat + right * 0.5 * (u_lo + u_hi) * dist + up * 0.5 * (w_lo + w_hi) * dist
    # Move the (centred) content into the window below the overlay band.
    lookat = lookat - up * centre_v * dist
    cam = mujoco.MjvCamera()
    cam.type = mujoco.mjtCamera.mjCAMERA_FREE
    cam.lookat[:] = lookat
    cam.distance = dist
    cam.azimuth = azimuth
    cam.elevation = elevation
    return cam


# --------------------------------------------------------------------------- overlay
@lru_cache(maxsize=16)
def _font(size: int, bold: bool = False) -> ImageFont.ImageFont | ImageFont.FreeTypeFont:
    """DejaVu Sans from matplotlib's bundled fonts (always installed with it)."""
    import matplotlib

    name = "DejaVuSans-Bold.ttf" if bold else "DejaVuSans.ttf"
    path = Path(matplotlib.get_data_path()) / "fonts" / "ttf" / name
    try:
        return ImageFont.truetype(str(path), size)
    except OSError:  # pragma: no cover - matplotlib without its fonts
        return ImageFont.load_default(size)


def draw_overlay(
    img: np.ndarray,
    lines: Sequence[tuple[str, tuple[int, int, int], bool]],
    *,
    footer: str | None = None,
    footer_swatch: tuple[int, int, int] | None = None,
) -> np.ndarray:
    """Draw text lines on a darkened box in the image's top-left corner.

    Args:
        img: RGB image (H, W, 3), uint8.
        lines: ``(text, rgb, bold)`` per line; the first line is drawn larger.
        footer: optional small text in the bottom-left corner.
        footer_swatch: colour of a small square drawn before the footer.

    Returns:
        A new image with the overlay.
    """
    h, w = img.shape[:2]
    base = max(7, round(min(h * 0.036, w * 0.028)))  # 17 px at 640 x 480
    pil = Image.fromarray(img)
    draw = ImageDraw.Draw(pil)
    pad = max(3, base // 3)
    fonts = [_font(round(base * 1.25) if i == 0 else base, bold) for i, (_, _, bold) in enumerate(lines)]
    boxes = [draw.textbbox((0, 0), text, font=f) for (text, _, _), f in zip(lines, fonts, strict=True)]
    heights = [max(b[3], round(f.size * 1.15)) for b, f in zip(boxes, fonts, strict=True)]
    box_w = min(w, max((b[2] for b in boxes), default=0) + 2 * pad)
    box_h = min(h, sum(heights) + 2 * pad)
    out = np.asarray(pil).copy()
    out[:box_h, :box_w] = (out[:box_h, :box_w] * 0.35).astype(np.uint8)
    pil = Image.fromarray(out)
    draw = ImageDraw.Draw(pil)
    y = pad
    for (text, rgb, _), f, lh in zip(lines, fonts, heights, strict=True):
        draw.text((pad, y), text, fill=rgb, font=f)
        y += lh
    if footer:
        f = _font(max(6, round(base * 0.8)))
        fb = draw.textbbox((0, 0), footer, font=f)
        sw = f.size if footer_swatch is not None else 0
        fw, fh = fb[2] + sw + (pad if sw else 0) + 2 * pad, round(f.size * 1.2) + 2 * pad
        y0 = h - fh
        arr = np.asarray(pil).copy()
        arr[y0:, :fw] = (arr[y0:, :fw] * 0.35).astype(np.uint8)
        pil = Image.fromarray(arr)
        draw = ImageDraw.Draw(pil)
        x = pad
        if footer_swatch is not None:
            draw.rectangle(
                [x, y0 + pad + 1, x + sw - 2, y0 + pad + sw - 1], fill=footer_swatch, outline=(255, 255, 255)
            )
            x += sw + pad
        draw.text((x, y0 + pad), footer, fill=(235, 235, 235), font=f)
    return np.asarray(pil)


def outside_limits(q: np.ndarray) -> np.ndarray:
    """Boolean mask (6,) of joints whose position [rad] is outside the Table 1 range."""
    q = np.asarray(q, float)
    return (q < PAPER.q_min) | (q > PAPER.q_max)


def overlay_lines(
    label: str, t: float | None, q: np.ndarray, q_d: np.ndarray | None, *, note: str | None = None
) -> list[tuple[str, tuple[int, int, int], bool]]:
    """The overlay text of one frame: name, time, largest joint error, joints off limits.

    Args:
        label: the controller's name.
        t: simulation time [s] (omitted when None).
        q, q_d: actual and desired joint positions [rad].
        note: an extra line (e.g. that the run ended early).
    """
    white, grey, red, amber = (255, 255, 255), (220, 220, 220), (255, 90, 80), (255, 200, 90)
    lines: list[tuple[str, tuple[int, int, int], bool]] = [(label, white, True)]
    if t is not None:
        lines.append((f"t = {t:5.2f} s", grey, False))
    if q_d is not None:
        err = np.abs(np.asarray(q_d) - np.asarray(q))
        j = int(np.argmax(err))
        lines.append((f"max |q_d - q| = {err[j]:.3f} rad ({np.degrees(err[j]):.1f}\u00b0) at j{j + 1}", grey, False))
    bad = np.flatnonzero(outside_limits(q))
    if bad.size:
        lines.append(("outside Table 1 limit: " + ", ".join(f"j{i + 1}" for i in bad), red, True))
    if note:
        lines.append((note, amber, False))
    return lines


# --------------------------------------------------------------------------- renderer
class FrameRenderer:
    """Renders frames of the arm at a pose, with the desired-pose ghost and the overlay.

    Args:
        model: the IRp-6 model (not modified: a copy is rendered, with an off-screen buffer
            large enough for the image and the chosen shadow-map size).
        width, height: image size [px].
        camera: see :data:`CameraSpec`; ``None``/``"auto"`` uses :meth:`fit` (or a fit to
            the model's rest pose until :meth:`fit` is called).
        shadows: draw shadows (off by default: barely visible with the scene's lights,
            and 3x slower on a CPU renderer).
        reflection: draw the floor's reflection (doubles the geometry pass).
        shadowsize: shadow map size [px] when ``shadows``.

    Raises:
        RenderError: if no OpenGL context can be created.
        ParameterError: on a non-positive size or an unknown camera.
    """

    def __init__(
        self,
        model: mujoco.MjModel,
        width: int = 640,
        height: int = 480,
        *,
        camera: CameraSpec = None,
        shadows: bool = False,
        reflection: bool = False,
        shadowsize: int = 2048,
    ) -> None:
        if int(width) < 8 or int(height) < 8:
            raise ParameterError(f"image size must be at least 8 x 8 px, got {width} x {height}")
        self.width, self.height = int(width), int(height)
        m = model.__copy__()
        m.vis.global_.offwidth = max(m.vis.global_.offwidth, self.width)
        m.vis.global_.offheight = max(m.vis.global_.offheight, self.height)
        m.vis.quality.shadowsize = int(shadowsize)
        self.model = m
        self.data = mujoco.MjData(m)
        self.ghost_data = mujoco.MjData(m)
        self.option = mujoco.MjvOption()
        self.perturb = mujoco.MjvPerturb()
        self.shadows, self.reflection = shadows, reflection
        # Link body of each joint (the geoms tinted when that joint is off its limit).
        self._joint_body = np.array([m.jnt_bodyid[j] for j in range(m.njnt)])
        self._geom_joint = np.full(m.ngeom, -1)
        for g in range(m.ngeom):
            hits = np.flatnonzero(self._joint_body == m.geom_bodyid[g])
            if hits.size:
                self._geom_joint[g] = int(hits[0])
        self.camera = self._resolve_camera(camera)
        self._renderer = make_renderer(m, self.width, self.height)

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
        """Fit the free camera to ``poses`` [rad] (P, 6); kwargs go to :func:`fit_camera`."""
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
        ghost: bool = True,
        overlay: bool = True,
        highlight: bool = True,
    ) -> np.ndarray:
        """Render the arm at ``q`` [rad] with a ghost at ``q_d`` [rad].

        Args:
            q: actual joint positions [rad], (6,).
            q_d: desired joint positions [rad], (6,); no ghost or error line when None.
            label: controller name for the overlay.
            t: simulation time [s] for the overlay.
            note: an extra overlay line.
            ghost: draw the translucent desired pose.
            overlay: draw the text overlay (needs ``label``).
            highlight: tint the links of joints outside their Table 1 limit red.

        Returns:
            RGB image (height, width, 3), uint8.
        """
        m, d, scn = self.model, self.data, self._renderer.scene
        d.qpos[:] = q
        mujoco.mj_kinematics(m, d)
        self._renderer.update_scene(d, self.camera, self.option)
        scn.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = self.shadows
        scn.flags[mujoco.mjtRndFlag.mjRND_REFLECTION] = self.reflection
        n_actual = scn.ngeom
        if highlight:
            bad = outside_limits(q)
            if bad.any():
                for i in range(n_actual):
                    g = scn.geoms[i]
                    if g.objtype == mujoco.mjtObj.mjOBJ_GEOM and g.objid >= 0:
                        j = self._geom_joint[g.objid]
                        if j >= 0 and j < NJ and bad[j]:
                            g.rgba[:] = LIMIT_RGBA
        img = self._renderer.render()
        if ghost and q_d is not None:
            img = self._composite_ghost(img, q_d, n_actual)
        if overlay and label is not None:
            swatch = tuple(int(255 * c) for c in GHOST_RGB) if ghost and q_d is not None else None
            img = draw_overlay(
                img,
                overlay_lines(label, t, q, q_d, note=note),
                footer="translucent: desired pose q_d" if swatch else None,
                footer_swatch=swatch,
            )
        return img

    def _composite_ghost(self, img: np.ndarray, q_d: np.ndarray, n_actual: int) -> np.ndarray:
        """Render the moving geoms at ``q_d`` alone and blend them over ``img``.

        The scene still holds the actual geoms (camera and lights set); they are
        compacted in place into ghost copies. A geom whose desired placement matches its
        actual one (within :data:`GHOST_POS_TOL`, :data:`GHOST_ROT_TOL`) gets no copy,
        so the ghost appears only where the poses differ.
        """
        m, d, gd, scn = self.model, self.data, self.ghost_data, self._renderer.scene
        gd.qpos[:] = q_d
        mujoco.mj_kinematics(m, gd)
        rgba = np.array([*GHOST_RGB, 1.0], dtype=np.float32)
        k = 0
        for i in range(n_actual):
            g = scn.geoms[i]
            if g.objtype != mujoco.mjtObj.mjOBJ_GEOM or g.category != mujoco.mjtCatBit.mjCAT_DYNAMIC:
                continue
            gid = g.objid
            pos, mat = gd.geom_xpos[gid], gd.geom_xmat[gid]
            if (
                np.linalg.norm(pos - d.geom_xpos[gid]) < GHOST_POS_TOL
                and np.max(np.abs(mat - d.geom_xmat[gid])) < GHOST_ROT_TOL
            ):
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
            ghost = self._renderer.render()  # black background where no ghost geom is
        finally:
            scn.flags[:] = saved  # the flags outlive mjv_updateScene: restore the skybox
        mask = ghost.max(axis=2) > 0
        out = img.copy()
        out[mask] = (out[mask] * (1 - GHOST_ALPHA) + ghost[mask] * GHOST_ALPHA).astype(np.uint8)
        return out

    def close(self) -> None:
        """Free the GL context."""
        self._renderer.close()

    def __enter__(self) -> FrameRenderer:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


# --------------------------------------------------------------------------- benchmark
def render_fps(
    model: mujoco.MjModel,
    width: int = 640,
    height: int = 480,
    n: int = 60,
    *,
    ghost: bool = True,
    overlay: bool = True,
    **renderer_kwargs: bool | int,
) -> float:
    """Measure rendering throughput of the video pipeline [frames/s].

    Renders ``n`` frames of a moving pose (after two warm-up frames) with the same
    settings as the videos: ghost, limit highlight and overlay, encoder not included.

    Args:
        model: the IRp-6 model.
        width, height: image size [px].
        n: frames timed.
        ghost, overlay: include the ghost and the text overlay.
        renderer_kwargs: passed to :class:`FrameRenderer` (``shadows``, ``reflection`` ...).

    Returns:
        Frames per second (wall clock).
    """
    if n < 1:
        raise ParameterError(f"n must be a positive number of frames, got {n!r}")
    with FrameRenderer(model, width, height, **renderer_kwargs) as fr:
        s = np.linspace(0, 2 * np.pi, n + 2)
        amp = np.array([0.8, 0.6, 0.3, 1.0, 1.0, 1.0])
        poses = amp * np.sin(s)[:, None]
        fr.fit(np.vstack([poses, poses + 0.2]))
        for k in range(2):
            fr.render(poses[k], poses[k] + 0.2, label="bench", t=0.0, ghost=ghost, overlay=overlay)
        t0 = time.perf_counter()
        for k in range(2, n + 2):
            fr.render(poses[k], poses[k] + 0.2, label="bench", t=k / 30, ghost=ghost, overlay=overlay)
        return n / (time.perf_counter() - t0)

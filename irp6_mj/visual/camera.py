"""The camera of the off-screen frames: a free camera fitted to a set of poses.

The default camera is fitted to the poses it must show: a free camera at a fixed
elevation whose distance and look-at point keep the whole arm (the fixed pedestal and
every moving link of every pose, actual and desired) in frame, so the arm is as large
as the motion allows; the top of the image is kept free for the overlay
(:data:`OVERLAY_TOP`). The videos fit one camera to every run of a scenario
(:func:`irp6_mj.visual.video.scenario_camera`), so all of them share it; the camera
is never placed below the floor. :func:`camera_record` describes a camera as plain data.
"""

from __future__ import annotations

import mujoco
import numpy as np

from irp6_mj.errors import ParameterError
from irp6_mj.visual.floor import floor_height, moving_geoms

OVERLAY_TOP = 0.2
"""Fraction of the image height at the top that the fitted camera keeps free for the overlay."""
DEFAULT_ELEVATION = -18.0
"""Elevation [deg] of the fitted camera (negative: looking down)."""
EYE_CLEARANCE = 0.05
"""Least height [m] of the fitted camera's eye above the floor."""
AZIMUTH_OFFSET = 125.0
"""Fitted camera's azimuth [deg] relative to the arm's mean heading (joint 1 angle)."""

CameraSpec = str | int | mujoco.MjvCamera | None
"""``None`` or ``"auto"``: camera fitted to the motion; a model camera's name or id; or
a ready :class:`mujoco.MjvCamera`."""


def camera_axes(azimuth: float, elevation: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Forward, right and up unit vectors of a MuJoCo free camera.

    Args:
        azimuth: camera azimuth [deg].
        elevation: camera elevation [deg], negative looks down.

    Returns:
        ``(forward, right, up)``, each (3,) in world coordinates [-].
    """
    az, el = np.deg2rad(azimuth), np.deg2rad(elevation)
    fwd = np.array([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)])
    up = np.array([-np.sin(el) * np.cos(az), -np.sin(el) * np.sin(az), np.cos(el)])
    right = np.cross(fwd, up)
    return fwd, right, up


RIM_POINTS = 16
"""Points on each end circle of a cylinder in :func:`pose_spheres`."""


def _geom_spheres(model: mujoco.MjModel, g: int) -> tuple[np.ndarray, np.ndarray]:
    """Spheres in the geom's own frame that cover geom ``g``: centres (N, 3) [m], radii (N,) [m].

    Capsules and spheres are covered exactly (spheres along the axis, spaced by a
    quarter radius), cylinders by points on their end circles, boxes by their corners,
    anything else by its bounding box's corners.
    """
    size, kind = model.geom_size[g], model.geom_type[g]
    signs = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)], float)
    if kind == mujoco.mjtGeom.mjGEOM_SPHERE:
        return np.zeros((1, 3)), np.array([size[0]])
    if kind == mujoco.mjtGeom.mjGEOM_CAPSULE:
        r, h = size[0], size[1]
        z = np.linspace(-h, h, max(2, int(np.ceil(8 * h / r)) + 1))
        return np.column_stack([np.zeros_like(z), np.zeros_like(z), z]), np.full(z.size, r)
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
        poses: joint positions [rad], (P, 6).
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


def camera_record(cam: mujoco.MjvCamera) -> dict[str, object]:
    """A camera as plain data (JSON-ready): its type and, for a free camera, its placement.

    Args:
        cam: the camera.

    Returns:
        ``{"type": "free", "lookat": [x, y, z] [m], "distance": [m], "azimuth": [deg],
        "elevation": [deg]}``, or ``{"type": "fixed", "camera_id": id}`` for a model camera.
    """
    if cam.type == mujoco.mjtCamera.mjCAMERA_FIXED:
        return {"type": "fixed", "camera_id": int(cam.fixedcamid)}
    return {
        "type": "free",
        "lookat": [float(v) for v in cam.lookat],
        "distance": float(cam.distance),
        "azimuth": float(cam.azimuth),
        "elevation": float(cam.elevation),
    }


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

    Raises:
        ParameterError: on a bad ``top_reserve``, or if the eye would lie less than
            :data:`EYE_CLEARANCE` above the floor (it would look from below it).
    """
    poses = np.atleast_2d(np.asarray(poses, float))
    if azimuth is None:
        heading = np.degrees(np.arctan2(np.mean(np.sin(poses[:, 0])), np.mean(np.cos(poses[:, 0]))))
        azimuth = float(heading + AZIMUTH_OFFSET)
    pts, rad = pose_spheres(model, poses)
    fwd, right, up = camera_axes(azimuth, elevation)
    if not 0 <= top_reserve < 0.8:
        raise ParameterError(f"top_reserve must lie in [0, 0.8), got {top_reserve!r}")
    tan_full = np.tan(np.deg2rad(model.vis.global_.fovy) / 2)
    # Vertical window in normalised image coordinates: [-tan_full, tan_full - 2 tan_full top_reserve].
    lo, hi = -tan_full, tan_full * (1 - 2 * top_reserve)
    tan_v = 0.5 * (hi - lo) * (1 - margin)
    tan_h = tan_full * width / height * (1 - margin)
    centre_v = 0.5 * (hi + lo)
    ch, cv = np.cos(np.arctan(tan_h)), np.cos(np.arctan(tan_v))
    lookat = 0.5 * ((pts - rad[:, None]).min(axis=0) + (pts + rad[:, None]).max(axis=0))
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
    floor = floor_height(model)
    eye_z = float(lookat[2] - dist * fwd[2])
    if floor is not None and eye_z < floor + EYE_CLEARANCE:
        raise ParameterError(
            f"a camera at elevation {elevation} deg would sit at z = {eye_z:.3f} m, "
            f"not above the floor (z = {floor:g} m); use a negative elevation"
        )
    cam = mujoco.MjvCamera()
    cam.type = mujoco.mjtCamera.mjCAMERA_FREE
    cam.lookat[:] = lookat
    cam.distance = dist
    cam.azimuth = azimuth
    cam.elevation = elevation
    return cam

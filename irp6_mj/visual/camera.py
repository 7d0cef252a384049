"""The camera of the off-screen frames: a free camera fitted to a set of poses.

The default camera is fitted to the poses it must show: a free camera at a fixed
elevation whose distance and look-at point keep every moving link of every pose (the
links' swept volume, actual and desired) in frame, so the arm is as large as the motion
allows; the fixed pedestal may be cropped. The overlay's header and footer bands
(:func:`irp6_mj.visual.overlay.overlay_layout`) are kept free of the arm. The videos fit
one camera to every run of a scenario (:func:`irp6_mj.visual.clip.scenario_camera`), so
all of them share it; the camera is never placed below the floor.
:func:`camera_record` describes a camera as plain data.
The spheres that cover the links come from :mod:`irp6_mj.visual.spheres`.
"""

from __future__ import annotations

import mujoco
import numpy as np

from irp6_mj.errors import ParameterError
from irp6_mj.visual.floor import floor_height, moving_geoms
from irp6_mj.visual.joints import ArmJoints
from irp6_mj.visual.overlay import overlay_layout
from irp6_mj.visual.spheres import pose_spheres

DEFAULT_ELEVATION = -20.0
"""Elevation [deg] of the fitted camera (negative: looking down)."""
MAX_RESERVE = 0.5
"""Largest share of the image height [-] the default reserves take (tiny frames)."""
EYE_CLEARANCE = 0.05
"""Least height [m] of the fitted camera's eye above the floor."""
AZIMUTH_OFFSET = 110.0
"""Fitted camera's middle azimuth [deg] relative to the arm's mean heading (joint 1 angle)."""
AZIMUTH_SEARCH = (-30.0, -15.0, 0.0, 15.0, 30.0)
"""Azimuths [deg] about :data:`AZIMUTH_OFFSET` tried by :func:`fit_camera`; the one that
shows the arm largest wins (the first of equals)."""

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


def _fit_view(
    pts: np.ndarray, rad: np.ndarray, azimuth: float, elevation: float, window: tuple[float, float, float]
) -> tuple[float, np.ndarray, float]:
    """Look-at point and smallest distance that keep every sphere inside ``window``.

    ``window`` = (half-width, bottom, top) in normalised image coordinates (x / depth,
    y / depth), the top above and the bottom below the optical axis. A sphere of radius r
    lies inside the window's edge plane of slope s when its distance to the plane,
    (s depth - y) / sqrt(1 + s^2), is at least r; each such condition bounds the
    distance D from below (depth = D + z). The look-at point is moved sideways until the
    content is centred in the window, and the distance taken for the final look-at point,
    so nothing is cut off.

    Returns:
        ``(azimuth, lookat (3,) [m], distance [m])``.
    """
    fwd, right, up = camera_axes(azimuth, elevation)
    sh, s_lo, s_hi = window
    k_h, k_lo, k_hi = (np.sqrt(1 + s * s) for s in (sh, s_lo, s_hi))
    # Camera coordinates of the centres about the world origin (written out: a BLAS call
    # on an (N, 3) array is many times slower).
    px, py, pz = pts[:, 0], pts[:, 1], pts[:, 2]
    cx, cy, cz = (px * a[0] + py * a[1] + pz * a[2] for a in (right, up, fwd))

    def distance(lookat: np.ndarray) -> tuple[float, np.ndarray, np.ndarray, np.ndarray]:
        x, y, z = cx - lookat @ right, cy - lookat @ up, cz - lookat @ fwd
        need = max(
            np.max((np.abs(x) + rad * k_h) / sh - z),
            np.max((y + rad * k_hi) / s_hi - z),
            np.max((rad * k_lo - y) / -s_lo - z),
        )
        return float(need), x, y, z

    lookat = 0.5 * ((pts - rad[:, None]).min(axis=0) + (pts + rad[:, None]).max(axis=0))
    for _ in range(6):  # centre the projected content in the window; a few passes converge
        dist, x, y, z = distance(lookat)
        depth = dist + z
        u_mid = 0.5 * (np.min((x - rad) / depth) + np.max((x + rad) / depth))
        w_mid = 0.5 * (np.min((y - rad) / depth) + np.max((y + rad) / depth))
        lookat = lookat + right * u_mid * dist + up * (w_mid - 0.5 * (s_lo + s_hi)) * dist
    return azimuth, lookat, distance(lookat)[0]


def arm_heading(model: mujoco.MjModel, poses: np.ndarray) -> float:
    """The direction [deg] the arm faces over ``poses`` (P, n): the circular mean of joint 1
    where it turns about the vertical (a base that swivels, as most arms'), its sign the
    axis's; 0 for an arm whose first joint does not (a slide, a tilted or horizontal axis).
    """
    if model.njnt == 0 or int(model.jnt_type[0]) != int(mujoco.mjtJoint.mjJNT_HINGE):
        return 0.0
    data = mujoco.MjData(model)
    mujoco.mj_kinematics(model, data)
    axis_z = float(data.xaxis[0][2])
    if abs(axis_z) < 0.999:
        return 0.0
    q1 = np.sign(axis_z) * poses[:, 0]
    return float(np.degrees(np.arctan2(np.mean(np.sin(q1)), np.mean(np.cos(q1)))))


def check_visible(model: mujoco.MjModel, what: str = "the arm") -> None:
    """Refuse a model with nothing to film: no visible geom (groups 0-2) on a moving body.

    Raises:
        ParameterError: naming ``what`` (checked before a run, so a video fails before any work).
    """
    if not moving_geoms(model):
        raise ParameterError(f"{what} has no visible geom on its moving links (only inertials?); expected geoms in "
                             "groups 0-2 to film")  # fmt: skip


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


def overlay_reserve(model: mujoco.MjModel, width: int, height: int) -> tuple[float, float]:
    """Fractions of the image height [-] that the overlay's header and footer take on a
    ``width`` x ``height`` [px] frame of ``model``'s arm (one gauge per joint)."""
    lay = overlay_layout(width, height, ArmJoints.from_model(model).n)
    return lay.top / height, lay.bottom / height


def fit_camera(
    model: mujoco.MjModel,
    poses: np.ndarray,
    *,
    width: int = 480,
    height: int = 360,
    azimuth: float | None = None,
    elevation: float = DEFAULT_ELEVATION,
    margin: float = 0.03,
    top_reserve: float | None = None,
    bottom_reserve: float | None = None,
    static: bool = False,
) -> mujoco.MjvCamera:
    """A free camera that keeps every moving link in frame for every pose in ``poses``.

    Args:
        model: the model (its ``vis.global_.fovy`` is the camera's vertical field of view).
        poses: joint positions [rad] the view must hold, (P, n): actual and desired.
        width, height: image size [px] (the aspect ratio matters).
        azimuth: camera azimuth [deg]; default: :data:`AZIMUTH_OFFSET` from the arm's
            heading over ``poses`` (:func:`arm_heading`), a three-quarter view of its plane.
        elevation: camera elevation [deg], negative looks down.
        margin: fraction of the window kept free at its edges [-].
        top_reserve, bottom_reserve: fractions of the image height at the top and the
            bottom kept free of the arm; default the overlay's bands (:func:`overlay_reserve`).
        static: hold the fixed geoms (the pedestal) in frame too.

    Returns:
        A ``mjCAMERA_FREE`` camera.

    Raises:
        ParameterError: on bad reserves, or if the eye would lie less than
            :data:`EYE_CLEARANCE` above the floor (it would look from below it).
    """
    poses = np.atleast_2d(np.asarray(poses, float))
    poses = np.unique(poses, axis=0)  # the runs of a scenario share their reference; each pose counts once
    band_top, band_bottom = overlay_reserve(model, width, height)
    if band_top + band_bottom > MAX_RESERVE:  # a frame too small for legible bands: the arm comes first
        band_top, band_bottom = (MAX_RESERVE * b / (band_top + band_bottom) for b in (band_top, band_bottom))
    top = band_top if top_reserve is None else float(top_reserve)
    bottom = band_bottom if bottom_reserve is None else float(bottom_reserve)
    if not (0 <= top < 0.5 and 0 <= bottom < 0.5 and top + bottom < 0.8):
        raise ParameterError(
            f"top_reserve and bottom_reserve must lie in [0, 0.5) with a sum below 0.8, got {top!r} and {bottom!r}"
        )
    pts, rad = pose_spheres(model, poses, static=static)
    if pts.shape[0] == 0:
        raise ParameterError("the model has no visible geom to frame")
    tan_full = np.tan(np.deg2rad(model.vis.global_.fovy) / 2)
    # The window between the footer and the header bands, in normalised image coordinates
    # (x / depth, y / depth), shrunk by the margin about its centre.
    lo, hi = tan_full * (2 * bottom - 1), tan_full * (1 - 2 * top)
    half_v, centre_v = 0.5 * (hi - lo) * (1 - margin), 0.5 * (hi + lo)
    window = (tan_full * width / height * (1 - margin), centre_v - half_v, centre_v + half_v)
    if azimuth is None:
        heading = arm_heading(model, poses)
        fits = [_fit_view(pts, rad, heading + AZIMUTH_OFFSET + da, elevation, window) for da in AZIMUTH_SEARCH]
        azimuth, lookat, dist = min(fits, key=lambda f: f[2])
    else:
        azimuth, lookat, dist = _fit_view(pts, rad, float(azimuth), elevation, window)
    fwd = camera_axes(azimuth, elevation)[0]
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

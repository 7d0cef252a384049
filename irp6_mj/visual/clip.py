"""The frames of a clip of runs, before they are encoded (:mod:`irp6_mj.visual.video`).

Frames are taken by simulation time: frame i shows t_i = i / fps [s] (:func:`frame_times`,
:func:`clip_times`), with each run's joint positions linearly interpolated between control
samples (:meth:`irp6_mj.simulation.run_log.RunLog.sample`). Every run's frame is drawn once
per time (:func:`panel_frames`), with one camera fitted to all the runs
(:func:`scenario_camera`) and the controller's overlay name (:func:`display_name`); the
side-by-side frame puts the runs' panels left to right (:func:`compose_panels`).
"""

from __future__ import annotations

from collections.abc import Iterator, Mapping, Sequence

import mujoco
import numpy as np

from irp6_mj.errors import ParameterError
from irp6_mj.simulation.run_log import RunLog
from irp6_mj.visual.camera import fit_camera
from irp6_mj.visual.renderer import FrameRenderer

DISPLAY_NAMES = {
    "ctc-pd": "CTC-PD",
    "computed-torque": "Computed torque",
    "mpc": "Linear MPC",
    "hybrid": "Hybrid (CTC-PD j1-3, MPC j4-6)",
}
"""Overlay names of the controllers; other labels are shown as given. The hybrid's split
is the IRp-6's (j1-3 and j4-6); on another arm it is named ``Hybrid`` alone."""
FRAME_WIDTH = 480
"""Default width [px] of a video frame or side-by-side panel."""
FRAME_HEIGHT = 360
"""Default height [px] of a video frame or side-by-side panel."""
SEPARATOR_PX = 2
"""Width [px] of the white line drawn over the left edge of every side-by-side panel but the first."""


def display_name(label: str, irp6: bool = True) -> str:
    """Overlay name of a controller (``"ctc-pd"`` -> ``"CTC-PD"``); unknown labels unchanged;
    ``irp6`` False: the name on another arm (the hybrid without the IRp-6's split)."""
    if label == "hybrid" and not irp6:
        return "Hybrid"
    return DISPLAY_NAMES.get(label, label)


def frame_times(duration: float, fps: float) -> np.ndarray:
    """Times [s] of the frames of a ``duration`` [s] clip at ``fps``: i / fps, round(duration fps) of them."""
    n = int(round(duration * fps))
    return np.arange(n) / fps


def clip_times(logs: Mapping[str, RunLog], fps: float, duration: float | None = None) -> np.ndarray:
    """Frame times [s] of a clip of ``logs``: ``duration`` [s], default the longest log's.

    Raises:
        ParameterError: on no logs, a bad duration, or a clip without frames.
    """
    if not logs:
        raise ParameterError("a video needs at least one log")
    T = max(log.duration for log in logs.values()) if duration is None else float(duration)
    if not (np.isfinite(T) and T > 0):
        raise ParameterError(f"duration must be a positive number of seconds, got {duration!r}")
    times = frame_times(T, fps)
    if times.size == 0:
        raise ParameterError(f"a {T} s clip at {fps} fps has no frames")
    return times


def scenario_camera(
    model: mujoco.MjModel,
    logs: Mapping[str, RunLog],
    *,
    fps: float = 30,
    width: int = FRAME_WIDTH,
    height: int = FRAME_HEIGHT,
    duration: float | None = None,
) -> mujoco.MjvCamera:
    """One free camera for every video of a scenario, fitted to all of ``logs`` at once.

    The camera holds, at every frame time, every moving link of the actual and the
    desired pose of every run (the pedestal may be cropped), so each single video and
    every side-by-side panel can use it.

    Args:
        model: the arm's model.
        logs: the scenario's runs (one per controller).
        fps: frame rate [1/s] of the frame times sampled.
        width, height: size of one frame or panel [px].
        duration: clip length [s]; default the longest log's.

    Returns:
        A ``mjCAMERA_FREE`` camera (:func:`irp6_mj.visual.camera.fit_camera`).
    """
    times = clip_times(logs, fps, duration)
    poses = np.vstack([np.vstack(log.sample(times)) for log in logs.values()])
    return fit_camera(model, poses, width=width, height=height)


def compose_panels(panels: Sequence[np.ndarray]) -> np.ndarray:
    """The side-by-side frame: ``panels`` left to right, a thin white line between them.

    Args:
        panels: frames of one size, (H, W, 3) uint8 each.

    Returns:
        (H, len(panels) W, 3) uint8; the first :data:`SEPARATOR_PX` columns of every
        panel but the first are white.
    """
    if len(panels) == 1:
        return panels[0]
    out = np.hstack(panels)
    w = panels[0].shape[1]
    for k in range(1, len(panels)):
        out[:, k * w : k * w + SEPARATOR_PX] = 255
    return out


def _note(log_end: float, t: float) -> str | None:
    return f"run ended at t = {log_end:.2f} s" if t > log_end + 1e-9 else None


def panel_frames(fr: FrameRenderer, logs: Mapping[str, RunLog], times: np.ndarray) -> Iterator[dict[str, np.ndarray]]:
    """Each run's frame at each of ``times`` [s], drawn once: ``{label: (H, W, 3) uint8}`` per time.

    A run shorter than the clip holds its last pose, with a note in its overlay; each
    run's goal is its reference's last sample.
    """
    samples = {name: log.sample(times) for name, log in logs.items()}
    irp6 = fr.joints.source == "Table 1"
    goals = {name: np.asarray(log.q_d[-1], float) for name, log in logs.items()}
    for i, t in enumerate(times):
        yield {
            name: fr.render(
                q[i],
                q_d[i],
                label=display_name(name, irp6),
                t=float(t),
                note=_note(logs[name].duration, t),
                goal=goals[name],
            )  # fmt: skip
            for name, (q, q_d) in samples.items()
        }

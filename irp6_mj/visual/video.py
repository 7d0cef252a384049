"""MP4 videos of closed-loop runs: one controller, or several side by side on one time base.

Frames are taken by simulation time: frame i shows t_i = i / fps, with the joint
positions linearly interpolated between control samples (:meth:`irp6_mj.simulation.closed_loop.RunLog.sample`),
so a run of duration T gives round(T fps) frames. The frames are drawn by
:class:`~irp6_mj.visual.renderer.FrameRenderer` and encoded by :mod:`irp6_mj.visual.mp4`
(H.264, written atomically).
"""

from __future__ import annotations

from collections.abc import Iterator, Mapping
from pathlib import Path

import mujoco
import numpy as np

from irp6_mj.errors import ParameterError
from irp6_mj.simulation.closed_loop import RunLog
from irp6_mj.visual.camera import CameraSpec
from irp6_mj.visual.mp4 import DEFAULT_CRF, VideoInfo, check_video_args, write_mp4
from irp6_mj.visual.renderer import FrameRenderer

DISPLAY_NAMES = {
    "ctc-pd": "CTC-PD",
    "computed-torque": "Computed torque",
    "mpc": "Linear MPC",
    "hybrid": "Hybrid (CTC-PD j1-3, MPC j4-6)",
}
"""Overlay names of the controllers; other labels are shown as given."""


def display_name(label: str) -> str:
    """Overlay name of a controller (``"ctc-pd"`` -> ``"CTC-PD"``); unknown labels unchanged."""
    return DISPLAY_NAMES.get(label, label)


def frame_times(duration: float, fps: float) -> np.ndarray:
    """Times [s] of the frames of a ``duration`` [s] clip at ``fps``: i / fps, round(duration fps) of them."""
    n = int(round(duration * fps))
    return np.arange(n) / fps


def _note(log_end: float, t: float) -> str | None:
    return f"run ended at t = {log_end:.2f} s" if t > log_end + 1e-9 else None


def render_run(
    model: mujoco.MjModel,
    log: RunLog,
    path: str | Path,
    *,
    label: str,
    fps: float = 30,
    width: int = 640,
    height: int = 480,
    camera: CameraSpec = None,
    progress: bool | None = None,
    duration: float | None = None,
    crf: int = DEFAULT_CRF,
    shadows: bool = False,
) -> VideoInfo:
    """Render one run as an mp4: the arm, the desired-pose ghost, limits and an overlay.

    Args:
        model: the IRp-6 model (e.g. :func:`irp6_mj.model.mjcf.load_model`).
        log: the run's log (:class:`irp6_mj.simulation.closed_loop.RunLog`).
        path: output ``.mp4`` file (written atomically).
        label: controller name for the overlay (``"ctc-pd"`` etc. get their display names).
        fps: frame rate [1/s]; the clip has round(duration * fps) frames.
        width, height: frame size [px], even.
        camera: ``None``/``"auto"`` (free camera fitted to the whole run), a model camera
            name (``"front"``, ``"side"``) or an :class:`mujoco.MjvCamera`.
        progress: show a tqdm bar (default: when stderr is a terminal).
        duration: clip length [s]; default the log's duration (K samples at Ts).
        crf: x264 constant-rate factor.
        shadows: render shadows (slower).

    Returns:
        What was written.

    Raises:
        RenderError: if no OpenGL context can be created.
        ParameterError: on a bad size, frame rate or an empty log.
    """
    return render_compare(
        model, {label: log}, path, fps=fps, width=width, height=height, camera=camera,
        progress=progress, duration=duration, crf=crf, shadows=shadows,
    )  # fmt: skip


def render_compare(
    model: mujoco.MjModel,
    logs: Mapping[str, RunLog],
    path: str | Path,
    *,
    fps: float = 30,
    width: int = 640,
    height: int = 480,
    camera: CameraSpec = None,
    progress: bool | None = None,
    duration: float | None = None,
    crf: int = DEFAULT_CRF,
    shadows: bool = False,
) -> VideoInfo:
    """Render several runs side by side (one labelled panel each) on one time base.

    The panels share one camera, fitted to all runs, and one clock; a run shorter than
    the clip (e.g. one that diverged) holds its last pose, with a note in its panel.

    Args:
        model: the IRp-6 model.
        logs: panel label (controller name, e.g. ``"ctc-pd"``, ``"mpc"``, ``"hybrid"``)
            -> log, in panel order, left to right.
        path: output ``.mp4`` file (written atomically).
        fps: frame rate [1/s].
        width, height: size of one panel [px], even; the video is
            ``len(logs) * width`` x ``height``.
        camera: as in :func:`render_run`.
        progress: show a tqdm bar (default: when stderr is a terminal).
        duration: clip length [s]; default the longest log's duration.
        crf: x264 constant-rate factor.
        shadows: render shadows (slower).

    Returns:
        What was written.

    Raises:
        RenderError: if no OpenGL context can be created.
        ParameterError: on no logs, a bad size or frame rate.
    """
    if not logs:
        raise ParameterError("render_compare needs at least one log")
    check_video_args(fps, width * len(logs), height)
    check_video_args(fps, width, height)
    ends = {name: log.duration for name, log in logs.items()}
    T = max(ends.values()) if duration is None else float(duration)
    if not (np.isfinite(T) and T > 0):
        raise ParameterError(f"duration must be a positive number of seconds, got {duration!r}")
    times = frame_times(T, fps)
    if times.size == 0:
        raise ParameterError(f"a {T} s clip at {fps} fps has no frames")
    samples = {name: log.sample(times) for name, log in logs.items()}
    with FrameRenderer(model, width, height, camera=camera, shadows=shadows) as fr:
        if camera is None or (isinstance(camera, str) and camera == "auto"):
            fr.fit(np.vstack([np.vstack(s) for s in samples.values()]))

        def frames() -> Iterator[np.ndarray]:
            for i, t in enumerate(times):
                panels = []
                for name, (q, q_d) in samples.items():
                    img = fr.render(q[i], q_d[i], label=display_name(name), t=float(t), note=_note(ends[name], t))
                    if panels:
                        img = img.copy()
                        img[:, :2] = 255  # thin white separator between panels
                    panels.append(img)
                yield panels[0] if len(panels) == 1 else np.hstack(panels)

        return write_mp4(path, frames(), fps, crf=crf, total=len(times), progress=progress)

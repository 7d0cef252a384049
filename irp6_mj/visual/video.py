"""MP4 videos of closed-loop runs: one controller, or several side by side on one time base.

Frames are taken by simulation time: frame i shows t_i = i / fps, with the joint
positions linearly interpolated between control samples (:meth:`irp6_mj.simulation.run_log.RunLog.sample`),
so a run of duration T gives round(T fps) frames. The frames are drawn by
:class:`~irp6_mj.visual.renderer.FrameRenderer` and encoded by :mod:`irp6_mj.visual.mp4`
(H.264, written atomically).

:func:`render_videos` draws each run's frame once and feeds it both to that run's own
video and, as a panel, to the side-by-side video (:func:`compose_panels`); every
encoder runs in its own ffmpeg process, fed through a pipe as the frames are drawn, so
no clip is held in memory (a separate encoding thread gains nothing where rendering
already keeps every core busy). All the videos share one camera (:func:`scenario_camera`), fitted to every
run's actual and desired poses. The joints shown (names, ranges, the red tint of a joint
outside its range) are the run's own (:func:`~irp6_mj.visual.joints.limits_of`), so a video
of any arm has one gauge per joint and no limit where a joint has no range.
"""

from __future__ import annotations

import os
from collections.abc import Iterator, Mapping, Sequence
from contextlib import ExitStack
from pathlib import Path

import mujoco
import numpy as np

from irp6_mj.errors import ParameterError
from irp6_mj.model.limits import ArmLimits
from irp6_mj.simulation.run_log import RunLog
from irp6_mj.visual.camera import CameraSpec, camera_record, fit_camera
from irp6_mj.visual.joints import ArmJoints, limits_of
from irp6_mj.visual.mp4 import DEFAULT_CRF, MIN_PANEL_SIZE, VideoInfo, check_video_args, mp4_writer, progress_bar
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


def render_videos(
    model: mujoco.MjModel,
    logs: Mapping[str, RunLog],
    paths: Mapping[str, str | Path],
    *,
    compare_path: str | Path | None = None,
    fps: float = 30,
    width: int = FRAME_WIDTH,
    height: int = FRAME_HEIGHT,
    camera: CameraSpec = None,
    progress: bool | None = None,
    duration: float | None = None,
    crf: int = DEFAULT_CRF,
    shadows: bool = False,
    limits: ArmLimits | None = None,
) -> list[VideoInfo]:
    """Render every run once into its own video and, composed, into a side-by-side one.

    Each frame of each run is drawn once; it goes to that run's video (when ``paths``
    names one) and, as a panel, to ``compare_path`` (:func:`compose_panels`, panels in
    the order of ``logs``). All videos share one clock and one camera.

    Args:
        model: the arm's model (the IRp-6's, or a converted arm's ``Robot.plant``).
        logs: label (controller name, e.g. ``"ctc-pd"``) -> log, in panel order.
        paths: label -> output ``.mp4`` of that run alone (written atomically); may
            name only some of ``logs``, or none.
        compare_path: output ``.mp4`` of the side-by-side video
            (``len(logs) * width`` x ``height``), or None for none.
        fps: frame rate [1/s].
        width, height: size of one frame or panel [px], even.
        camera: ``None``/``"auto"``: :func:`scenario_camera` of ``logs``; else a model
            camera's name or id, or an :class:`mujoco.MjvCamera` (used as given).
        progress: show progress on stderr: True a bar on a terminal, else a line per
            tenth of the frames; None (default) a bar on a terminal only; False none.
        duration: clip length [s]; default the longest log's duration.
        crf: x264 constant-rate factor.
        shadows: render shadows (slower).
        limits: the arm's joints (names, ranges); default the first log's (``RunLog.limits``).

    Returns:
        What was written: the single videos in the order of ``logs``, then the side-by-side.

    Raises:
        RenderError: if no OpenGL context can be created.
        ParameterError: on no logs, no output, a label of ``paths`` not in ``logs``, a
            bad size, frame rate or duration.
    """
    unknown = sorted(set(paths) - set(logs))
    if unknown:
        raise ParameterError(f"no log for the video(s) {unknown}")
    if not paths and compare_path is None:
        raise ParameterError("render_videos needs at least one output")
    times = clip_times(logs, fps, duration)
    check_video_args(fps, width, height, minimum=MIN_PANEL_SIZE)
    if compare_path is not None:
        check_video_args(fps, width * len(logs), height)
    if camera is None or (isinstance(camera, str) and camera == "auto"):
        camera = scenario_camera(model, logs, fps=fps, width=width, height=height, duration=duration)
    outputs = [(name, Path(paths[name]), width) for name in logs if name in paths]
    if compare_path is not None:
        outputs.append((None, Path(compare_path), width * len(logs)))
    names = ", ".join(p.name for _, p, _ in outputs)
    arm = limits_of(next(iter(logs.values())), limits)
    if any(log.q.shape[1:] != (arm.n,) for log in logs.values()):
        raise ParameterError(f"every log must have {arm.n} joints ({', '.join(arm.names)}), got "
                             f"{sorted({log.q.shape[1:] for log in logs.values()})}")  # fmt: skip
    joints = ArmJoints.from_limits(arm, model)
    with FrameRenderer(model, width, height, camera=camera, shadows=shadows, joints=joints) as fr, ExitStack() as stack:
        record = camera_record(fr.camera)
        writers = [stack.enter_context(mp4_writer(p, w, height, fps, crf=crf)) for _, p, w in outputs]
        bar = stack.enter_context(progress_bar(len(times), f"videos {names}", progress))
        for panels in panel_frames(fr, logs, times):
            for (name, _, _), write in zip(outputs, writers, strict=True):
                write(panels[name] if name is not None else compose_panels(list(panels.values())))
            bar.update(1)
    return [VideoInfo(p, len(times), float(fps), w, height, os.path.getsize(p), camera=record) for _, p, w in outputs]


def render_run(
    model: mujoco.MjModel,
    log: RunLog,
    path: str | Path,
    *,
    label: str,
    fps: float = 30,
    width: int = FRAME_WIDTH,
    height: int = FRAME_HEIGHT,
    camera: CameraSpec = None,
    progress: bool | None = None,
    duration: float | None = None,
    crf: int = DEFAULT_CRF,
    shadows: bool = False,
    limits: ArmLimits | None = None,
) -> VideoInfo:
    """Render one run as an mp4: the arm, the desired-pose ghost, limits and an overlay.

    Args:
        model: the arm's model (e.g. :func:`irp6_mj.model.mjcf.load_model`, or ``Robot.plant``).
        log: the run's log (:class:`irp6_mj.simulation.run_log.RunLog`).
        path: output ``.mp4`` file (written atomically).
        label: controller name for the overlay (``"ctc-pd"`` etc. get their display names).
        fps: frame rate [1/s]; the clip has round(duration * fps) frames.
        width, height: frame size [px], even.
        camera: ``None``/``"auto"`` (free camera fitted to the whole run), a model camera
            name (``"front"``, ``"side"``) or an :class:`mujoco.MjvCamera` (e.g. the
            :func:`scenario_camera` shared by a scenario's videos).
        progress: show a tqdm bar (default: when stderr is a terminal).
        duration: clip length [s]; default the log's duration (K samples at Ts).
        crf: x264 constant-rate factor.
        shadows: render shadows (slower).
        limits: the arm's joints; default the log's (``RunLog.limits``).

    Returns:
        What was written.

    Raises:
        RenderError: if no OpenGL context can be created.
        ParameterError: on a bad size, frame rate or an empty log.
    """
    (info,) = render_videos(
        model, {label: log}, {label: path}, fps=fps, width=width, height=height, camera=camera,
        progress=progress, duration=duration, crf=crf, shadows=shadows, limits=limits,
    )  # fmt: skip
    return info


def render_compare(
    model: mujoco.MjModel,
    logs: Mapping[str, RunLog],
    path: str | Path,
    *,
    fps: float = 30,
    width: int = FRAME_WIDTH,
    height: int = FRAME_HEIGHT,
    camera: CameraSpec = None,
    progress: bool | None = None,
    duration: float | None = None,
    crf: int = DEFAULT_CRF,
    shadows: bool = False,
    limits: ArmLimits | None = None,
) -> VideoInfo:
    """Render several runs side by side (one labelled panel each) on one time base.

    The panels share one camera, fitted to all runs (:func:`scenario_camera`), and one
    clock; a run shorter than the clip (e.g. one that diverged) holds its last pose, with
    a note in its panel. To write the single videos too, draw each frame once with
    :func:`render_videos`.

    Args:
        model: the arm's model (the IRp-6's, or a converted arm's ``Robot.plant``).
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
        limits: the arm's joints; default the log's (``RunLog.limits``).

    Returns:
        What was written.

    Raises:
        RenderError: if no OpenGL context can be created.
        ParameterError: on no logs, a bad size or frame rate.
    """
    if not logs:
        raise ParameterError("render_compare needs at least one log")
    (info,) = render_videos(
        model, logs, {}, compare_path=path, fps=fps, width=width, height=height, camera=camera,
        progress=progress, duration=duration, crf=crf, shadows=shadows, limits=limits,
    )  # fmt: skip
    return info

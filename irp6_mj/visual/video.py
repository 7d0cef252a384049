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

The frame times, the shared camera and the panels of a clip are :mod:`irp6_mj.visual.clip`'s
(re-exported here).
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from contextlib import ExitStack
from pathlib import Path

import mujoco

from irp6_mj.errors import ParameterError
from irp6_mj.model.limits import ArmLimits
from irp6_mj.simulation.run_log import RunLog
from irp6_mj.visual.camera import CameraSpec, camera_record
from irp6_mj.visual.clip import (  # noqa: F401 (DISPLAY_NAMES, SEPARATOR_PX, display_name, frame_times: re-exported with the videos)
    DISPLAY_NAMES,
    FRAME_HEIGHT,
    FRAME_WIDTH,
    SEPARATOR_PX,
    clip_times,
    compose_panels,
    display_name,
    frame_times,
    panel_frames,
    scenario_camera,
)
from irp6_mj.visual.joints import ArmJoints, limits_of
from irp6_mj.visual.mp4 import DEFAULT_CRF, MIN_PANEL_SIZE, VideoInfo, check_video_args, mp4_writer, progress_bar
from irp6_mj.visual.renderer import FrameRenderer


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

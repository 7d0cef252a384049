"""MP4 videos of closed-loop runs: one controller, or several side by side on one time base.

Frames are taken by simulation time: frame i shows t_i = i / fps, with the joint
positions linearly interpolated between control samples (:meth:`irp6_mj.simulation.closed_loop.RunLog.sample`),
so a run of duration T gives round(T fps) frames. Encoding is H.264 (libx264, yuv420p,
constant quality CRF with a peak-rate cap) through the ffmpeg binary that
``imageio-ffmpeg`` ships; no system ffmpeg is needed. Files are written to a temporary
name and renamed when complete.
"""

from __future__ import annotations

import os
import sys
from collections.abc import Callable, Iterable, Iterator, Mapping
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

import imageio_ffmpeg
import mujoco
import numpy as np
from tqdm import tqdm

from irp6_mj.errors import ParameterError
from irp6_mj.io import atomic_path
from irp6_mj.simulation.closed_loop import RunLog
from irp6_mj.visual.camera import CameraSpec
from irp6_mj.visual.renderer import FrameRenderer

DEFAULT_CRF = 23
"""x264 constant-rate factor (0 lossless ... 51 worst); 23 is x264's default."""
MAXRATE_PER_PIXEL = 6e6 / (640 * 480)
"""Peak bit rate [bit/s] per pixel of the frame: 6 Mbit/s at 640x480, so a 3 s clip
stays under about 2.3 MB even in the worst case (typical clips are far smaller)."""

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


@dataclass(frozen=True)
class VideoInfo:
    """What was written.

    Attributes:
        path: the mp4 file.
        n_frames: frames written.
        fps: frame rate [1/s].
        width, height: frame size [px].
        size_bytes: file size [B].
    """

    path: Path
    n_frames: int
    fps: float
    width: int
    height: int
    size_bytes: int

    @property
    def duration(self) -> float:
        """Video length [s]."""
        return self.n_frames / self.fps

    @property
    def bitrate(self) -> float:
        """Mean bit rate [bit/s]."""
        return 8 * self.size_bytes / self.duration if self.n_frames else 0.0


def frame_times(duration: float, fps: float) -> np.ndarray:
    """Times [s] of the frames of a ``duration`` [s] clip at ``fps``: i / fps, round(duration fps) of them."""
    n = int(round(duration * fps))
    return np.arange(n) / fps


def _check_video_args(fps: float, width: int, height: int) -> None:
    if not (np.isfinite(fps) and 1 <= fps <= 240):
        raise ParameterError(f"fps must be a number in [1, 240], got {fps!r}")
    for name, v in (("width", width), ("height", height)):
        if int(v) != v or v < 16 or v % 2:
            raise ParameterError(f"{name} must be an even number of pixels >= 16 (H.264 yuv420p), got {v!r}")


def progress_bar(total: int, desc: str, enabled: bool | None = None) -> tqdm:
    """A tqdm bar on stderr, shown when ``enabled`` (default: when stderr is a terminal)."""
    if enabled is None:
        enabled = sys.stderr.isatty()
    return tqdm(total=total, desc=desc, unit="frame", disable=not enabled, leave=False, file=sys.stderr)


@contextmanager
def mp4_writer(
    path: str | Path, width: int, height: int, fps: float, *, crf: int = DEFAULT_CRF
) -> Iterator[Callable[[np.ndarray], None]]:
    """Open an H.264 mp4 for writing; yields ``write(frame)`` for RGB uint8 (height, width, 3) frames.

    The file appears at ``path`` only when the block exits normally.

    Args:
        path: output file.
        width, height: frame size [px], even.
        fps: frame rate [1/s].
        crf: x264 constant-rate factor (quality; lower is better and larger).

    Raises:
        ParameterError: on a bad size, frame rate or frame shape.
    """
    _check_video_args(fps, width, height)
    if not 0 <= crf <= 51:
        raise ParameterError(f"crf must lie in [0, 51], got {crf!r}")
    maxrate = int(MAXRATE_PER_PIXEL * width * height)
    with atomic_path(path) as tmp:
        gen = imageio_ffmpeg.write_frames(
            tmp,
            (width, height),
            pix_fmt_in="rgb24",
            pix_fmt_out="yuv420p",
            fps=fps,
            quality=None,
            codec="libx264",
            macro_block_size=2,
            ffmpeg_log_level="error",
            output_params=(
                f"-crf {crf} -preset medium -maxrate {maxrate} -bufsize {2 * maxrate} -movflags +faststart -f mp4"
            ).split(),
        )
        gen.send(None)

        def write(frame: np.ndarray) -> None:
            if frame.shape != (height, width, 3) or frame.dtype != np.uint8:
                raise ParameterError(f"frame must be uint8 ({height}, {width}, 3), got {frame.dtype} {frame.shape}")
            gen.send(np.ascontiguousarray(frame))

        try:
            yield write
        finally:
            gen.close()  # flushes and waits for ffmpeg (or stops it on an exception)


def write_mp4(
    path: str | Path,
    frames: Iterable[np.ndarray],
    fps: float,
    *,
    crf: int = DEFAULT_CRF,
    total: int | None = None,
    progress: bool | None = None,
) -> VideoInfo:
    """Encode RGB uint8 frames (all the same even size) as an H.264 mp4, atomically.

    Args:
        path: output file.
        frames: the frames, (H, W, 3) uint8 each; may be a lazy generator.
        fps: frame rate [1/s].
        crf: x264 constant-rate factor.
        total: number of frames, for the progress bar.
        progress: show a progress bar (default: when stderr is a terminal).

    Returns:
        What was written.
    """
    it = iter(frames)
    try:
        first = next(it)
    except StopIteration:
        raise ParameterError("no frames to write; the clip must last at least one frame") from None
    h, w = first.shape[:2]
    n = 0
    with progress_bar(total or 0, f"video {Path(path).name}", progress) as bar:
        with mp4_writer(path, w, h, fps, crf=crf) as write:
            for frame in _chain(first, it):
                write(frame)
                n += 1
                bar.update(1)
    return VideoInfo(Path(path), n, float(fps), w, h, os.path.getsize(path))


def _chain(first: np.ndarray, rest: Iterator[np.ndarray]) -> Iterator[np.ndarray]:
    yield first
    yield from rest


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
    _check_video_args(fps, width * len(logs), height)
    _check_video_args(fps, width, height)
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

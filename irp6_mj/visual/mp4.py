"""H.264 mp4 encoding of RGB frames, written atomically.

Encoding is H.264 (libx264, yuv420p, constant quality CRF with a peak-rate cap) through
the ffmpeg binary that ``imageio-ffmpeg`` ships; no system ffmpeg is needed. Files are
written to a temporary name and renamed when complete. :class:`VideoInfo` says what
was written.
"""

from __future__ import annotations

import os
import sys
from collections.abc import Callable, Iterable, Iterator, Mapping
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

import imageio_ffmpeg
import numpy as np
from tqdm import tqdm

from irp6_mj.errors import ParameterError
from irp6_mj.io import atomic_path

DEFAULT_CRF = 23
"""x264 constant-rate factor (0 lossless ... 51 worst); 23 is x264's default."""
MAXRATE_PER_PIXEL = 6e6 / (640 * 480)
"""Peak bit rate [bit/s] per pixel of the frame: 6 Mbit/s at 640x480, so a 3 s clip
stays under about 2.3 MB even in the worst case (typical clips are far smaller)."""


@dataclass(frozen=True)
class VideoInfo:
    """What was written.

    Attributes:
        path: the mp4 file.
        n_frames: frames written.
        fps: frame rate [1/s].
        width, height: frame size [px].
        size_bytes: file size [B].
        camera: the camera the frames were drawn with
            (:func:`irp6_mj.visual.camera.camera_record`), when known.
    """

    path: Path
    n_frames: int
    fps: float
    width: int
    height: int
    size_bytes: int
    camera: Mapping[str, object] | None = None

    @property
    def duration(self) -> float:
        """Video length [s]."""
        return self.n_frames / self.fps

    @property
    def bitrate(self) -> float:
        """Mean bit rate [bit/s]."""
        return 8 * self.size_bytes / self.duration if self.n_frames else 0.0


MAX_FRAME_SIZE = 4096
"""Largest frame width or height [px] (the off-screen framebuffer of a typical GL driver)."""


MIN_PANEL_SIZE = 64
"""Smallest width and height [px] of a rendered panel: room for the overlay's header and gauges."""


def check_video_args(fps: float, width: int, height: int, minimum: int = 16) -> None:
    """Check a frame rate and a frame size for an H.264 (yuv420p) mp4.

    Args:
        fps: frame rate [1/s], in [1, 240].
        width, height: frame size [px], even, in [``minimum``, :data:`MAX_FRAME_SIZE`].
        minimum: smallest size [px]: 16 for H.264 itself, :data:`MIN_PANEL_SIZE` for a
            rendered panel with its overlay.

    Raises:
        ParameterError: on a frame rate or size outside these bounds.
    """
    if not (np.isfinite(fps) and 1 <= fps <= 240):
        raise ParameterError(f"fps must be a number in [1, 240], got {fps!r}")
    for name, v in (("width", width), ("height", height)):
        if int(v) != v or v < minimum or v % 2 or v > MAX_FRAME_SIZE:
            raise ParameterError(f"{name} must be an even number of pixels in [{minimum}, {MAX_FRAME_SIZE}] (H.264 yuv420p), "
                                 f"got {v!r}")  # fmt: skip


PROGRESS_STEP = 0.1
"""Share of the frames [-] between two progress lines where stderr is not a terminal."""


class ProgressLines:
    """Progress as plain lines on stderr (a log or a pipe, where a bar would not show): one
    line each :data:`PROGRESS_STEP` of ``total``, e.g. ``irp6: videos a.mp4: 54/180 frames (30 %)``.
    Used as tqdm is: :meth:`update`, and as a context manager."""

    def __init__(self, total: int, desc: str) -> None:
        self.total, self.desc, self.n, self._next = int(total), desc, 0, PROGRESS_STEP

    def update(self, n: int = 1) -> None:
        self.n += n
        if self.total > 0 and self.n / self.total >= self._next - 1e-9:
            share = self.n / self.total
            print(f"irp6: {self.desc}: {self.n}/{self.total} frames ({100 * share:.0f} %)", file=sys.stderr, flush=True)
            while self._next <= share + 1e-9:
                self._next += PROGRESS_STEP

    def close(self) -> None:
        pass

    def __enter__(self) -> ProgressLines:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def progress_bar(total: int, desc: str, enabled: bool | None = None) -> tqdm | ProgressLines:
    """Progress on stderr: a tqdm bar on a terminal, :class:`ProgressLines` elsewhere.

    Args:
        total: frames to come.
        desc: what is made.
        enabled: True: always shown (a bar on a terminal, lines elsewhere); False: never;
            None (default): a bar on a terminal, nothing elsewhere.
    """
    tty = sys.stderr.isatty()
    if enabled and not tty:
        return ProgressLines(total, desc)
    return tqdm(total=total, desc=desc, unit="frame", disable=not (tty if enabled is None else enabled),
                leave=False, file=sys.stderr)  # fmt: skip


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
    check_video_args(fps, width, height)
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

"""Rendering throughput of the video pipeline (the benchmark's ``render_fps``)."""

from __future__ import annotations

import time

import mujoco
import numpy as np

from irp6_mj.errors import ParameterError
from irp6_mj.visual.renderer import FrameRenderer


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
        renderer_kwargs: passed to :class:`~irp6_mj.visual.renderer.FrameRenderer` (``shadows``, ``reflection`` ...).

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

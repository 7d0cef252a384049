"""The text overlay of a frame (drawn with PIL): controller, time, largest error, limits.

The overlay is a darkened box in the image's top-left corner with the controller's
name, the simulation time, the largest joint error and the joints outside their Table 1
limits (:func:`outside_limits`), plus an optional footer in the bottom-left corner.
Text is set in DejaVu Sans from matplotlib's bundled fonts.
"""

from __future__ import annotations

from collections.abc import Sequence
from functools import lru_cache
from pathlib import Path

import numpy as np
from PIL import Image, ImageDraw, ImageFont

from irp6_mj.model.params import limit_violation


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
    pad = max(3, base // 3)
    fonts = [_font(round(base * 1.25) if i == 0 else base, bold) for i, (_, _, bold) in enumerate(lines)]
    boxes = [f.getbbox(text) for (text, _, _), f in zip(lines, fonts, strict=True)]
    heights = [max(b[3], round(f.size * 1.15)) for b, f in zip(boxes, fonts, strict=True)]
    box_w = min(w, max((b[2] for b in boxes), default=0) + 2 * pad)
    box_h = min(h, sum(heights) + 2 * pad)
    out = img.copy()
    # Only the two boxes are drawn on (as PIL images of their own): the rest of the frame is untouched.
    head = Image.fromarray((out[:box_h, :box_w] * 0.35).astype(np.uint8))
    draw = ImageDraw.Draw(head)
    y = pad
    for (text, rgb, _), f, lh in zip(lines, fonts, heights, strict=True):
        draw.text((pad, y), text, fill=rgb, font=f)
        y += lh
    out[:box_h, :box_w] = np.asarray(head)
    if footer:
        f = _font(max(6, round(base * 0.8)))
        fb = f.getbbox(footer)
        sw = f.size if footer_swatch is not None else 0
        fw, fh = fb[2] + sw + (pad if sw else 0) + 2 * pad, round(f.size * 1.2) + 2 * pad
        y0 = max(0, h - fh)
        foot = Image.fromarray((out[y0:, :fw] * 0.35).astype(np.uint8))
        draw = ImageDraw.Draw(foot)
        top = h - fh - y0  # 0 unless the footer is taller than the image
        x = pad
        if footer_swatch is not None:
            draw.rectangle(
                [x, top + pad + 1, x + sw - 2, top + pad + sw - 1], fill=footer_swatch, outline=(255, 255, 255)
            )
            x += sw + pad
        draw.text((x, top + pad), footer, fill=(235, 235, 235), font=f)
        out[y0:, : foot.width] = np.asarray(foot)
    return out


TINT_TOL = 1e-3
"""Excess over a Table 1 limit [rad] below which a link is not tinted red (an MPC that
keeps its limits to the solver's accuracy rests on them)."""


def outside_limits(q: np.ndarray, tol: float = TINT_TOL) -> np.ndarray:
    """Boolean mask (6,) of joints more than ``tol`` [rad] outside their Table 1 range."""
    return limit_violation(q) > tol


def overlay_lines(
    label: str, t: float | None, q: np.ndarray, q_d: np.ndarray | None, *, note: str | None = None
) -> list[tuple[str, tuple[int, int, int], bool]]:
    """The overlay text of one frame: name, time, largest joint error, joints off limits.

    Args:
        label: the controller's name.
        t: simulation time [s] (omitted when None).
        q, q_d: actual and desired joint positions [rad].
        note: an extra line (e.g. that the run ended early).

    Returns:
        ``(text, rgb, bold)`` per line, for :func:`draw_overlay`.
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

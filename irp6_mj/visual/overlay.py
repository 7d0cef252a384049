"""The overlay of a frame (drawn with PIL): what a viewer needs to read the picture.

Two darkened bands, the same in the videos and in the interactive viewer:

- the header (top, full width): the controller's name and the simulation time; the
  tracking error, named (the largest ``|q_d - q|`` over the joints, and where) next to
  the ghost's legend; and the limits' status (:func:`limit_status`): the joints outside
  their range in red, and a joint whose goal lies beyond its range labelled as such,
  "held at the limit" (green) where the controller keeps it there;
- the footer (bottom, full width): one gauge per joint (:mod:`irp6_mj.visual.gauges`).

Sizes follow the frame (:func:`overlay_layout`), so the bands are the same share of any
frame; the camera keeps them free of the arm (:func:`irp6_mj.visual.camera.fit_camera`).
Text is set in DejaVu Sans from matplotlib's bundled fonts.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import numpy as np
from PIL import Image, ImageDraw, ImageFont

from irp6_mj.model.limits import IRP6_LIMITS, ArmLimits
from irp6_mj.model.params import limit_violation
from irp6_mj.visual.gauges import AMBER_RGB, HELD_RGB, OUT_RGB, draw_gauges, gauges_height
from irp6_mj.visual.joints import TINT_TOL, ArmJoints

WHITE, GREY = (255, 255, 255), (215, 215, 215)
DIM = 0.35
"""Brightness kept under the bands [-]."""
REF_UNIT = 17
"""Body text size [px] at the reference frame of 480 x 360 px; sizes scale with the frame."""


@lru_cache(maxsize=32)
def font(size: int, bold: bool = False) -> ImageFont.FreeTypeFont:
    """DejaVu Sans (bold) of ``size`` [px] from matplotlib's bundled fonts (always installed with it)."""
    import matplotlib

    name = "DejaVuSans-Bold.ttf" if bold else "DejaVuSans.ttf"
    return ImageFont.truetype(str(Path(matplotlib.get_data_path()) / "fonts" / "ttf" / name), size)


@dataclass(frozen=True)
class OverlayLayout:
    """Sizes of the overlay on a ``width`` x ``height`` frame [px].

    Attributes:
        width, height: the frame.
        unit: body text size; the title is 1.6, the gauges' labels 0.85 of it.
        top, bottom: heights of the header and footer bands.
    """

    width: int
    height: int
    unit: int
    top: int
    bottom: int

    @property
    def pad(self) -> int:
        return max(2, round(0.3 * self.unit))

    @property
    def line(self) -> int:
        return round(1.25 * self.unit)

    @property
    def title(self) -> int:
        return round(1.6 * self.unit)

    @property
    def small(self) -> int:
        return max(6, round(0.85 * self.unit))


def overlay_layout(width: int, height: int, n_joints: int, *, gauges: bool = True) -> OverlayLayout:
    """The overlay's sizes on a ``width`` x ``height`` [px] frame for ``n_joints`` gauges."""
    unit = max(6, round(REF_UNIT * min(height / 360, width / 480)))
    pad, line, title = max(2, round(0.3 * unit)), round(1.25 * unit), round(1.6 * unit)
    top = 2 * pad + round(1.15 * title) + 2 * line
    bottom = 2 * pad + gauges_height(n_joints, max(6, round(0.85 * unit))) if gauges else 0
    return OverlayLayout(int(width), int(height), unit, top, bottom)


Segment = tuple[str, tuple[int, int, int]]


@dataclass(frozen=True)
class FrameText:
    """The words of one frame's header.

    Attributes:
        title: the controller's name (bold).
        subtitle: smaller words after the title (e.g. the hybrid's split), or "".
        time: the simulation time, or "".
        error: the tracking error line, or "".
        status: coloured segments of the limits' line (:func:`limit_status`), then the note.
    """

    title: str
    subtitle: str = ""
    time: str = ""
    error: str = ""
    status: tuple[Segment, ...] = ()


def joint_status(joints: ArmJoints, q: np.ndarray, goal: np.ndarray | None = None) -> np.ndarray:
    """Per joint (n,): 1 outside its range, 2 goal beyond its range and q held at the limit,
    3 goal beyond its range (q inside it, not yet at the limit), else 0."""
    out = joints.outside(q)
    beyond = joints.outside(goal) if goal is not None else np.zeros(joints.n, bool)
    held = beyond & ~out & joints.at_limit(q)
    return np.select([out, held, beyond & ~out], [1, 2, 3], 0)


def _names(joints: ArmJoints, mask: np.ndarray) -> str:
    return ", ".join(joints.names[i] for i in np.flatnonzero(mask))


def limit_status(joints: ArmJoints, q: np.ndarray, goal: np.ndarray | None = None) -> tuple[Segment, ...]:
    """The limits' line: joints outside their range (red, their goal's side noted), joints whose
    goal lies beyond their range held at the limit (green) or on their way (amber)."""
    st = joint_status(joints, q, goal)
    beyond = joints.outside(goal) if goal is not None else np.zeros(joints.n, bool)
    out: list[Segment] = []
    if np.any(st == 1):
        text = f"outside {joints.limit_words}: {_names(joints, st == 1)}"
        also = (st == 1) & beyond
        if also.any():
            text += (
                " (goal beyond it)" if np.array_equal(also, st == 1) else f" ({_names(joints, also)}: goal beyond it)"
            )
        out.append((text, OUT_RGB))
    if np.any(st == 2):
        out.append((f"{_names(joints, st == 2)} goal beyond {joints.range_words}: held at the limit", HELD_RGB))
    if np.any(st == 3):
        out.append((f"{_names(joints, st == 3)} goal beyond {joints.range_words}", AMBER_RGB))
    return tuple(out)


def frame_text(
    joints: ArmJoints,
    label: str,
    t: float | None,
    q: np.ndarray,
    q_d: np.ndarray | None,
    *,
    goal: np.ndarray | None = None,
    note: str | None = None,
) -> FrameText:
    """The header of one frame.

    Args:
        joints: names and ranges.
        label: the controller's name; a part in parentheses becomes the subtitle.
        t: simulation time [s] (omitted when None).
        q, q_d: actual and reference joint positions, (n,) (no error line without q_d).
        goal: where the reference ends (the run's goal), to label goals beyond a range.
        note: an extra segment (e.g. that the run ended early), amber.
    """
    title, _, sub = label.partition(" (")
    err = ""
    if q_d is not None:
        e = np.abs(np.asarray(q_d, float) - np.asarray(q, float))
        j = int(np.argmax(e))
        value = f"{np.degrees(e[j]):.1f}\u00b0" if joints.angular[j] else f"{1e3 * e[j]:.0f} mm"
        err = f"worst joint error |q_d \u2212 q|: {value} ({joints.names[j]})"
    status = limit_status(joints, q, goal) + (((note, AMBER_RGB),) if note else ())
    return FrameText(title, sub.rstrip(")"), "" if t is None else f"t = {t:5.2f} s", err, status)


def _shrunk(text: str, size: int, width: float, bold: bool = False) -> ImageFont.FreeTypeFont:
    """The font of ``size`` [px], made smaller (to 70 %) until ``text`` fits ``width`` [px]."""
    f = font(size, bold)
    while f.getlength(text) > width and f.size > max(6, 0.7 * size):
        f = font(f.size - 1, bold)
    return f


def draw_header(
    draw: ImageDraw.ImageDraw, lay: OverlayLayout, text: FrameText, legend: tuple[int, int, int] | None
) -> None:
    """Draw the header's words into a band of ``lay.width`` x ``lay.top`` [px] at (0, 0) of ``draw``."""
    pad, w = lay.pad, lay.width
    body = font(lay.unit)
    tw = body.getlength(text.time) if text.time else 0
    title_f = _shrunk(text.title, lay.title, w - 2 * pad - tw - lay.unit, bold=True)
    draw.text((pad, pad), text.title, fill=WHITE, font=title_f)
    x = pad + title_f.getlength(text.title) + 0.4 * lay.unit
    if text.subtitle:
        sub_f = _shrunk(text.subtitle, lay.unit, w - x - tw - 2 * pad)
        draw.text((x, pad + title_f.size - sub_f.size), text.subtitle, fill=GREY, font=sub_f)
    if text.time:
        draw.text((w - pad - tw, pad + title_f.size - body.size), text.time, fill=GREY, font=body)
    y = pad + round(1.15 * lay.title)
    lw = 0.0
    if legend is not None:  # the ghost's legend, right-aligned on the error line
        small = font(lay.small)
        words = "ghost: desired q_d"
        lw = small.size + 0.4 * lay.unit + small.getlength(words)
        lx = w - pad - lw
        s = small.size
        draw.rectangle([lx, y + 0.15 * s, lx + s - 1, y + 1.15 * s - 1], fill=legend, outline=WHITE)
        draw.text((lx + s + 0.4 * lay.unit, y + 0.1 * s), words, fill=GREY, font=small)
    if text.error:
        draw.text((pad, y), text.error, fill=GREY, font=_shrunk(text.error, lay.unit, w - 2 * pad - lw - pad))
    y += lay.line
    if text.status:
        sep = "  \u00b7  "
        whole = sep.join(s for s, _ in text.status)
        f = _shrunk(whole, lay.unit, w - 2 * pad, bold=True)
        x = pad
        for k, (s, rgb) in enumerate(text.status):
            if k:
                draw.text((x, y), sep, fill=GREY, font=f)
                x += f.getlength(sep)
            draw.text((x, y), s, fill=rgb, font=f)
            x += f.getlength(s)


def _band(img: np.ndarray, rows: slice) -> Image.Image:
    return Image.fromarray((img[rows] * DIM).astype(np.uint8))


def draw_overlay(
    img: np.ndarray,
    text: FrameText,
    joints: ArmJoints | None = None,
    q: np.ndarray | None = None,
    q_d: np.ndarray | None = None,
    *,
    status: np.ndarray | None = None,
    legend: tuple[int, int, int] | None = None,
) -> np.ndarray:
    """Draw the header and (given ``joints`` and ``q``) the gauges' footer on ``img``.

    Args:
        img: RGB image (H, W, 3), uint8.
        text: the header's words (:func:`frame_text`).
        joints, q, q_d: the gauges' joints and positions; no footer without them.
        status: per-joint status for the gauges' labels (:func:`joint_status`).
        legend: colour of the ghost, to show its legend; None for none.

    Returns:
        A new image; only the two bands differ from ``img``.
    """
    h, w = img.shape[:2]
    gauges = joints is not None and q is not None
    lay = overlay_layout(w, h, joints.n if joints is not None else 0, gauges=gauges)
    out = img.copy()
    top = min(h, lay.top)
    head = _band(out, slice(0, top))
    draw_header(ImageDraw.Draw(head), lay, text, legend)
    out[:top] = np.asarray(head)
    if gauges:
        y0 = max(top, h - lay.bottom)
        foot = _band(out, slice(y0, h))
        draw_gauges(ImageDraw.Draw(foot), (0, lay.pad, w, h - y0 - lay.pad), joints, q, q_d,
                    label_font=font(lay.small), status=status, ref_rgb=legend or (90, 205, 255))  # fmt: skip
        out[y0:] = np.asarray(foot)
    return out


def overlay_card(
    width: int,
    height: int,
    text: FrameText,
    joints: ArmJoints,
    q: np.ndarray,
    q_d: np.ndarray | None,
    *,
    status: np.ndarray | None = None,
    legend: tuple[int, int, int] | None = None,
) -> np.ndarray:
    """The overlay's two bands stacked on a dark card, sized as on a ``width`` x ``height``
    [px] frame (the interactive viewer shows it over its window).

    Returns:
        RGB image (top + bottom, width, 3), uint8.
    """
    lay = overlay_layout(width, height, joints.n)
    card = np.full((lay.top + lay.bottom, lay.width, 3), 40, np.uint8)
    head = Image.fromarray(card[: lay.top].copy())
    draw_header(ImageDraw.Draw(head), lay, text, legend)
    foot = Image.fromarray(card[lay.top :].copy())
    draw_gauges(ImageDraw.Draw(foot), (0, lay.pad, lay.width, lay.bottom - lay.pad), joints, q, q_d,
                label_font=font(lay.small), status=status, ref_rgb=legend or (90, 205, 255))  # fmt: skip
    return np.vstack([np.asarray(head), np.asarray(foot)])


def outside_limits(q: np.ndarray, tol: float = TINT_TOL, limits: ArmLimits = IRP6_LIMITS) -> np.ndarray:
    """Boolean mask (n,) of an arm's joints more than ``tol`` [rad] outside their range
    (default the IRp-6's Table 1); a joint without a range is never outside."""
    return limit_violation(q, limits.q_min, limits.q_max) > tol

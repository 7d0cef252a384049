"""Per-joint gauges: where each joint stands within its range, drawn with PIL.

One cell per joint, side by side (in rows of at most :data:`PER_ROW`): the joint's name
and position above a bar. The bar spans the joint's range with a margin beyond each
limit (dark red); white ticks mark the limits; a blue tick (the ghost's colour) is the
reference q_d; the marker is the actual q, white inside the range and red beyond a
limit. Positions beyond the drawn margin sit on its edge. A joint without a range is
drawn over [-pi, pi] without limit marks.
"""

from __future__ import annotations

import numpy as np
from PIL import ImageDraw, ImageFont

from irp6_mj.visual.joints import ArmJoints

PER_ROW = 8
"""Most gauges in one row."""
MARGIN = 0.18
"""Margin drawn beyond each limit, as a fraction of the range [-]."""
TRACK_RGB = (120, 120, 120)
BEYOND_RGB = (120, 28, 24)
LIMIT_RGB = (255, 255, 255)
Q_RGB = (255, 255, 255)
OUT_RGB = (255, 70, 60)
HELD_RGB = (120, 230, 120)
AMBER_RGB = (255, 200, 90)
LABEL_RGB = (225, 225, 225)


def gauge_rows(n: int) -> int:
    """Rows of gauges for ``n`` joints."""
    return max(1, -(-n // PER_ROW))


def gauge_domain(lower: float, upper: float) -> tuple[float, float]:
    """The interval a gauge draws: the range widened by :data:`MARGIN` each side ([-pi, pi] without one)."""
    if not (np.isfinite(lower) and np.isfinite(upper)):
        return -np.pi, np.pi
    pad = MARGIN * (upper - lower)
    return lower - pad, upper + pad


def _fit(font: ImageFont.FreeTypeFont, text: str, width: float) -> str:
    """``text`` cut (with an ellipsis) to fit ``width`` [px] in ``font``."""
    if font.getlength(text) <= width:
        return text
    while len(text) > 1 and font.getlength(text + "\u2026") > width:
        text = text[:-1]
    return text + "\u2026"


def _label(font: ImageFont.FreeTypeFont, joints: ArmJoints, j: int, value: float, width: float) -> str:
    """Gauge ``j``'s label fitted to ``width`` [px]: ``name value``, else the short name
    (:attr:`~irp6_mj.visual.joints.ArmJoints.short_names`) with the value, else the short
    name alone, else that cut with an ellipsis."""
    v = joint_value(joints, j, value)
    short = joints.short_names[j]
    for text in (f"{joints.names[j]} {v}", f"{short} {v}", short):
        if font.getlength(text) <= width:
            return text
    return _fit(font, short, width)


def joint_value(joints: ArmJoints, j: int, value: float) -> str:
    """A joint position as text: degrees for a hinge, millimetres for a slide."""
    return f"{round(np.degrees(value)) + 0:d}\u00b0" if joints.angular[j] else f"{round(1e3 * value) + 0:d} mm"


def draw_gauges(
    draw: ImageDraw.ImageDraw,
    box: tuple[int, int, int, int],
    joints: ArmJoints,
    q: np.ndarray,
    q_d: np.ndarray | None,
    *,
    label_font: ImageFont.FreeTypeFont,
    status: np.ndarray | None = None,
    ref_rgb: tuple[int, int, int] = (90, 205, 255),
) -> None:
    """Draw one gauge per joint into ``box`` = (x0, y0, x1, y1) [px] of ``draw``'s image.

    Args:
        draw: where to draw.
        box: the gauges' rectangle.
        joints: names and ranges.
        q: actual positions, (n,).
        q_d: reference positions, (n,), or None for no reference tick.
        label_font: font of the names and values.
        status: per joint 0 plain, 1 outside its range (red), 2 goal beyond its range but
            held at the limit (green), 3 goal beyond its range (amber); default from ``q``.
        ref_rgb: colour of the reference tick.
    """
    x0, y0, x1, y1 = box
    n = joints.n
    rows = gauge_rows(n)
    per_row = -(-n // rows)
    cw, rh = (x1 - x0) / per_row, (y1 - y0) / rows
    outside = joints.outside(q)
    if status is None:
        status = outside.astype(int)
    colours = {0: LABEL_RGB, 1: OUT_RGB, 2: HELD_RGB, 3: AMBER_RGB}
    fs = label_font.size
    bar_h = max(3, round(0.55 * fs))
    tick = max(2, round(0.25 * fs))
    for j in range(n):
        r, c = divmod(j, per_row)
        cx0, cy0 = x0 + c * cw, y0 + r * rh
        m = max(3.0, 0.09 * cw)
        bx0, bx1 = cx0 + m, cx0 + cw - m
        text = _label(label_font, joints, j, float(q[j]), bx1 - bx0)
        draw.text((bx0, cy0), text, fill=colours[int(status[j])], font=label_font)
        by0 = cy0 + round(1.2 * fs) + tick
        by1 = by0 + bar_h
        lo, hi = float(joints.lower[j]), float(joints.upper[j])
        d_lo, d_hi = gauge_domain(lo, hi)

        def px(v: float, d_lo: float = d_lo, d_hi: float = d_hi, bx0: float = bx0, bx1: float = bx1) -> float:
            return bx0 + (min(max(v, d_lo), d_hi) - d_lo) / (d_hi - d_lo) * (bx1 - bx0)

        if np.isfinite(lo) and np.isfinite(hi):
            draw.rectangle([bx0, by0, bx1, by1], fill=BEYOND_RGB)
            draw.rectangle([px(lo), by0, px(hi), by1], fill=TRACK_RGB)
            for v in (lo, hi):
                draw.rectangle([px(v) - 1, by0 - tick, px(v) + 1, by1 + tick], fill=LIMIT_RGB)
        else:
            draw.rectangle([bx0, by0, bx1, by1], fill=TRACK_RGB)
        if q_d is not None:
            xr = px(float(q_d[j]))
            draw.rectangle([xr - 1.5, by0 - tick, xr + 1.5, by1 + tick], fill=ref_rgb)
        xq = px(float(q[j]))
        col = OUT_RGB if outside[j] else Q_RGB
        half = max(3.0, 0.7 * bar_h)
        draw.polygon([(xq - half, by0 - tick - half), (xq + half, by0 - tick - half), (xq, by0 + 0.5 * bar_h)],
                     fill=col, outline=(0, 0, 0))  # fmt: skip
        draw.rectangle([xq - 1, by0, xq + 1, by1], fill=col)


def gauges_height(n: int, font_size: int) -> int:
    """Height [px] of the gauges of ``n`` joints with labels of ``font_size`` [px]."""
    fs = font_size
    return gauge_rows(n) * (round(1.2 * fs) + 2 * max(2, round(0.25 * fs)) + max(3, round(0.55 * fs)) + 2)

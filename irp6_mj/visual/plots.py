"""Figures of closed-loop runs (PNG, matplotlib's Agg backend), laid out as the paper's.

The paper's Figures 3-6 show, per controller, (a) joint positions against the desired
trajectory, (b) joint torques and (c) position errors. :func:`plot_run` draws those
three columns for the arm's joints (one row per joint, named), with the position limits
shaded on (a) and the torque limits on (b); :func:`plot_compare` draws the same grid with
one line per controller. The joints, their names and limits are the run's
(``RunLog.limits``, :func:`~irp6_mj.visual.joints.limits_of`): the IRp-6's Table 1 and
eq. 5, or any arm's own ranges and torque limits; a joint without a range has no limit
line and no shading. Files are written to a temporary name and renamed.

Figures are drawn on matplotlib's Agg canvas directly (no :mod:`matplotlib.pyplot`), so
this works headless and leaves the user's pyplot backend (e.g. a notebook's) alone.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from matplotlib.layout_engine import TightLayoutEngine

from irp6_mj.errors import ParameterError
from irp6_mj.io import atomic_path
from irp6_mj.model.limits import ArmLimits
from irp6_mj.simulation.run_log import RunLog
from irp6_mj.visual.joints import ArmJoints, limits_of

DPI = 110
"""Resolution of the PNGs [dots per inch]."""
CONTROLLER_COLORS = {"ctc-pd": "tab:blue", "mpc": "tab:orange", "hybrid": "tab:green", "computed-torque": "tab:purple"}
"""Line colour of each controller in :func:`plot_compare`."""


ROW_HEIGHT_IN = 2.0
"""Height of one joint's row [in]."""


def _check_log(log: RunLog, limits: ArmLimits, name: str = "log") -> None:
    if len(log.t) < 2:
        raise ParameterError(f"{name} needs at least 2 samples to be plotted, got {len(log.t)}")
    if np.shape(log.q)[1:] != (limits.n,):
        raise ParameterError(f"{name} has joint vectors of shape {np.shape(log.q)[1:]}; expected ({limits.n},), "
                             f"one per joint {list(limits.names)}")  # fmt: skip


def _words(limits: ArmLimits) -> tuple[str, str]:
    """The legend's names of the position and torque limits: the paper's for the IRp-6."""
    paper = ArmJoints.from_limits(limits).source == "Table 1"
    return ("Table 1 limit", "eq. 5 limit") if paper else ("joint range", "torque limit")


def _grid(title: str | None, limits: ArmLimits) -> tuple[Figure, np.ndarray]:
    n = limits.n
    fig = Figure(figsize=(13, max(4.0, ROW_HEIGHT_IN * n)))
    FigureCanvasAgg(fig)
    axes = fig.subplots(n, 3, sharex=True, squeeze=False)
    for j in range(n):
        axes[j, 0].set_ylabel(limits.names[j])
    axes[0, 0].set_title("(a) position q [rad]")
    axes[0, 1].set_title("(b) torque \u03c4 [N m]")
    axes[0, 2].set_title("(c) error q_d \u2212 q [rad]")
    for ax in axes[-1]:
        ax.set_xlabel("t [s]")
    for ax in axes.flat:
        ax.grid(True, alpha=0.3)
        ax.tick_params(labelsize=8)
    if title:
        fig.suptitle(title)
    return fig, axes


def _data_range(ax) -> tuple[float, float]:
    ys = [np.asarray(line.get_ydata(), float) for line in ax.get_lines()]
    ys = [y[np.isfinite(y)] for y in ys if y.size]
    ys = [y for y in ys if y.size]
    if not ys:
        return 0.0, 0.0
    return float(min(y.min() for y in ys)), float(max(y.max() for y in ys))


def _limits(axes: np.ndarray, t0: float, t1: float, limits: ArmLimits) -> None:
    """Draw each joint's range on the position column (outside shaded) and its torque limit
    on the torques.

    A position axis shows both limits of a joint with a range (none without); the torque
    axes show +-1.15 times the limit, widened (up to 3 times) to show a commanded torque
    beyond it.
    """
    q_words, tau_words = _words(limits)
    first = int(np.flatnonzero(limits.limited)[0]) if limits.limited.any() else -1
    for j in range(limits.n):
        ax = axes[j, 0]
        lo, hi = _data_range(ax)
        if limits.limited[j]:
            q_lo, q_hi = float(limits.q_min[j]), float(limits.q_max[j])
            lo, hi = min(lo, q_lo), max(hi, q_hi)
        pad = 0.06 * (hi - lo) if hi > lo else 0.1
        lo, hi = lo - pad, hi + pad
        if limits.limited[j]:
            ax.axhline(q_lo, color="tab:red", lw=0.8, ls="--")
            ax.axhline(q_hi, color="tab:red", lw=0.8, ls="--", label=q_words if j == first else None)
            ax.axhspan(lo, q_lo, color="tab:red", alpha=0.08, lw=0)
            ax.axhspan(q_hi, hi, color="tab:red", alpha=0.08, lw=0)
        ax.set_ylim(lo, hi)
        ax.set_xlim(t0, t1)
        tl = float(limits.torque_limit[j])
        axt = axes[j, 1]
        t_lo, t_hi = _data_range(axt)
        reach = min(max(abs(t_lo), abs(t_hi), 1.1 * tl) * 1.05, 3 * tl)
        axt.axhline(tl, color="tab:red", lw=0.8, ls="--", label=tau_words if j == 0 else None)
        axt.axhline(-tl, color="tab:red", lw=0.8, ls="--")
        axt.set_ylim(-reach, reach)


def _save(fig: Figure, path: str | Path) -> Path:
    """Lay ``fig`` out tightly and write it as a PNG, atomically.

    The tight layout is computed once, by a :class:`~matplotlib.layout_engine.TightLayoutEngine`
    executed here rather than installed (``Figure.tight_layout`` leaves a place-holder engine
    behind, which makes ``savefig`` draw the whole figure once more before the real draw).
    """
    TightLayoutEngine().execute(fig)
    path = Path(path)
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png", dpi=DPI)
    return path


def plot_run(log: RunLog, path: str | Path, *, title: str | None = None, limits: ArmLimits | None = None) -> Path:
    """Figure of one run: positions vs desired, torques vs limits, position errors.

    An n x 3 grid (one row per joint, named): (a) q and q_d [rad] with the joint's range,
    (b) applied torque tau and, where it differs, the commanded tau_cmd [N m] with the
    torque limit, (c) q_d - q [rad].

    Args:
        log: the run's log.
        path: output PNG (written atomically).
        title: figure title.
        limits: the arm's joints and limits; default the log's (``RunLog.limits``).

    Returns:
        The path written.

    Raises:
        ParameterError: if the log has fewer than 2 samples or not the arm's joints.
    """
    arm = limits_of(log, limits)
    _check_log(log, arm)
    fig, axes = _grid(title, arm)
    t = log.t
    clipped = np.any(np.abs(log.tau_cmd - log.tau) > 1e-6, axis=0)
    for j in range(arm.n):
        axes[j, 0].plot(t, log.q_d[:, j], color="k", ls="--", lw=1.0, label="desired q_d" if j == 0 else None)
        axes[j, 0].plot(t, log.q[:, j], color="tab:blue", lw=1.3, label="actual q" if j == 0 else None)
        if clipped[j]:
            axes[j, 1].plot(t, log.tau_cmd[:, j], color="tab:gray", lw=0.8, alpha=0.7, label="commanded")
        axes[j, 1].plot(t, log.tau[:, j], color="tab:blue", lw=1.2, label="applied" if j == 0 or clipped[j] else None)
        axes[j, 2].plot(t, log.q_d[:, j] - log.q[:, j], color="tab:blue", lw=1.2)
        axes[j, 2].axhline(0, color="k", lw=0.5)
    _limits(axes, float(t[0]), float(t[-1]), arm)
    axes[0, 0].legend(fontsize=7, loc="best")
    for j in range(arm.n):
        if clipped[j] or j == 0:
            axes[j, 1].legend(fontsize=7, loc="best")
    return _save(fig, path)


def plot_compare(logs: Mapping[str, RunLog], path: str | Path, *, title: str | None = None,
                 limits: ArmLimits | None = None) -> Path:  # fmt: skip
    """Figure comparing controllers: one line per controller in the same n x 3 grid.

    (a) q [rad] of each controller with the desired q_d (black, dashed, from the first
    log) and the joints' ranges, (b) applied torque [N m] with the torque limits,
    (c) position error q_d - q [rad].

    Args:
        logs: controller name -> log (e.g. ``{"ctc-pd": ..., "mpc": ..., "hybrid": ...}``).
        path: output PNG (written atomically).
        title: figure title (default: the controllers' names).
        limits: the arm's joints and limits; default the first log's (``RunLog.limits``).

    Returns:
        The path written.

    Raises:
        ParameterError: if no logs are given, one has fewer than 2 samples or not the arm's joints.
    """
    if not logs:
        raise ParameterError("plot_compare needs at least one log")
    first = next(iter(logs.values()))
    arm = limits_of(first, limits)
    for name, log in logs.items():
        _check_log(log, arm, f"log {name!r}")
    fig, axes = _grid(title or " vs ".join(logs), arm)
    t0 = min(float(log.t[0]) for log in logs.values())
    t1 = max(float(log.t[-1]) for log in logs.values())
    for j in range(arm.n):
        axes[j, 0].plot(first.t, first.q_d[:, j], color="k", ls="--", lw=1.0, label="desired q_d" if j == 0 else None)
    for k, (name, log) in enumerate(logs.items()):
        color = CONTROLLER_COLORS.get(name, f"C{k}")
        for j in range(arm.n):
            lab = name if j == 0 else None
            axes[j, 0].plot(log.t, log.q[:, j], color=color, lw=1.2, label=lab)
            axes[j, 1].plot(log.t, log.tau[:, j], color=color, lw=1.1, label=lab)
            axes[j, 2].plot(log.t, log.q_d[:, j] - log.q[:, j], color=color, lw=1.1, label=lab)
    for j in range(arm.n):
        axes[j, 2].axhline(0, color="k", lw=0.5)
    _limits(axes, t0, t1, arm)
    axes[0, 0].legend(fontsize=7, loc="best")
    axes[0, 2].legend(fontsize=7, loc="best")
    return _save(fig, path)

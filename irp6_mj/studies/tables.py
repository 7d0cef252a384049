"""The tables of runs' metrics: the console comparison, and the markdown tables of
REPRODUCTION.md, each rendered from metrics dicts (the content of ``metrics.json`` /
``compare.json``)."""

from __future__ import annotations

from typing import Any

import numpy as np


def fmt(x: float, digits: int = 4) -> str:
    """``x`` to ``digits`` significant digits; a magnitude below the round-off floor as
    ``< 1e-12`` (:func:`irp6_mj.studies.ensemble.below_floor_text`)."""
    from irp6_mj.studies.ensemble import below_floor_text

    return below_floor_text(x, digits)


def rms_over(values: list[float], joints: range | list[int]) -> float:
    """Root mean square of per-joint ``values`` over ``joints``."""
    v = np.asarray(values, dtype=float)[list(joints)]
    return float(np.sqrt(np.mean(v**2)))


def comparison_table(rows: list[dict[str, Any]]) -> str:
    """A plain-text table of the main metrics, one row per run (units in the header).

    The limit column is the largest violation of Table 1 (the arm's ranges) after each
    joint first lies inside its range (what the controller does, not what the start pose
    brings); ``-`` where no joint entered. The two RMS columns split the joints as the
    hybrid's default does: all but the last min(3, n - 1), and those (j1-3, j4-6 on the
    IRp-6); the torque column divides by each run's ``torque_limit_nm`` (eq. 5 where a
    record has none).
    """
    from irp6_mj.model.params import PAPER

    n = len(rows[0]["rms_error_rad"]) if rows else 6
    split = n - min(3, n - 1)

    def joints(a: int, b: int) -> str:
        return f"j{a}" if a == b else f"j{a}-{b}"

    head = (
        f"{'controller':<16}{'status':<9}{'RMS err ' + joints(1, split):>14}{'RMS err ' + joints(split + 1, n):>14}"
        f"{'max|tau|/lim':>13}"
        f"{'sat':>7}{'viol after entry':>18}{'ctrl median':>13}{'p99':>10}{'QP fb':>6}"
    )
    units = (
        f"{'':<16}{'':<9}{'[rad]':>14}{'[rad]':>14}{'[-]':>13}{'[%]':>7}{'[rad]':>18}{'[us]':>13}{'[us]':>10}{'':>6}"
    )
    lines = [head, units, "-" * len(head)]
    for m in rows:
        rms = np.array(m["rms_error_rad"])
        tau = np.max(np.array(m["max_abs_torque_nm"]) / np.asarray(m.get("torque_limit_nm", PAPER.torque_limit)))
        sat = 100 * float(np.mean(m["saturation_fraction"]))
        entered = [v for v in m["limit_violation_after_entry_rad"] if v is not None]
        viol = f"{max(entered):.4g}" if entered else "-"
        lines.append(
            f"{m['controller']:<16}{m['status']:<9}{np.sqrt(np.mean(rms[:split] ** 2)):>14.4g}"
            f"{np.sqrt(np.mean(rms[split:] ** 2)):>14.4g}{tau:>13.3f}{sat:>7.1f}{viol:>18}"
            f"{m['controller_time_us']['median']:>13.1f}{m['controller_time_us']['p99']:>10.1f}{m['qp_fallbacks']:>6d}"
        )
    return "\n".join(lines)


def per_joint_table(res: dict[str, dict[str, Any]]) -> str:
    """Markdown table of the main per-joint metrics of every controller."""
    keys = [("rms_error_rad", "RMS error [rad]", 4), ("max_error_rad", "max error [rad]", 4),
            ("final_error_rad", "final error [rad]", 3), ("overshoot_rad", "overshoot [rad]", 3),
            ("max_abs_torque_nm", "max abs torque [N m]", 4), ("saturation_fraction", "saturated share", 3),
            ("limit_violation_max_rad", "max limit violation [rad]", 3),
            ("limit_violation_time_s", "time outside limits [s]", 3)]  # fmt: skip
    out = ["| controller | metric | j1 | j2 | j3 | j4 | j5 | j6 |", "|---|---|---|---|---|---|---|---|"]
    for name, m in res.items():
        for key, label, digits in keys:
            out.append(f"| {name} | {label} | " + " | ".join(fmt(v, digits) for v in m[key]) + " |")
    return "\n".join(out)


def summary_table(res: dict[str, dict[str, Any]]) -> str:
    """Markdown version of :func:`comparison_table` with QP statistics."""
    out = ["| controller | status | RMS error j1-3 [rad] | RMS error j4-6 [rad] | saturated share (mean) | "
           "controller time median / p99 [us] | QP solver | QP iterations median / max | QP fallbacks |",
           "|---|---|---|---|---|---|---|---|---|"]  # fmt: skip
    for name, m in res.items():
        it = m.get("qp_iterations")
        its = f"{it['median']:.3g} / {it['max']:.3g}" if it else "-"
        out.append(
            f"| {name} | {m['status']} | {rms_over(m['rms_error_rad'], range(3)):.4g} | "
            f"{rms_over(m['rms_error_rad'], range(3, 6)):.4g} | {np.mean(m['saturation_fraction']):.3g} | "
            f"{m['controller_time_us']['median']:.3g} / {m['controller_time_us']['p99']:.3g} | "
            f"{m.get('qp_solver') or '-'} | {its} | {m['qp_fallbacks']} |"
        )
    return "\n".join(out)


def md_rows(rows: list[tuple[str, ...]], header: tuple[str, ...]) -> str:
    """A markdown table of string rows under ``header``."""
    out = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    out += ["| " + " | ".join(r) + " |" for r in rows]
    return "\n".join(out)

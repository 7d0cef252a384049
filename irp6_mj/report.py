"""Comparison tables and the reproduction report (REPRODUCTION.md), from fresh runs."""

from __future__ import annotations

from typing import Any

import numpy as np


def _fmt(x: float, digits: int = 4) -> str:
    return f"{x:.{digits}g}"


def comparison_table(rows: list[dict[str, Any]]) -> str:
    """A plain-text table of the main metrics, one row per run."""
    head = (
        f"{'controller':<16}{'status':<9}{'rms err j1-3':>13}{'rms err j4-6':>13}{'max |tau|/lim':>14}"
        f"{'sat %':>7}{'limit viol':>11}{'ctrl us med':>12}{'p99':>9}{'QP fb':>6}"
    )
    lines = [head, "-" * len(head)]
    from irp6_mj.params import PAPER

    for m in rows:
        rms = np.array(m["rms_error_rad"])
        tau = np.max(np.array(m["max_abs_torque_nm"]) / PAPER.torque_limit)
        sat = 100 * float(np.mean(m["saturation_fraction"]))
        viol = float(np.max(m["limit_violation_max_rad"]))
        lines.append(
            f"{m['controller']:<16}{m['status']:<9}{np.sqrt(np.mean(rms[:3] ** 2)):>13.4g}"
            f"{np.sqrt(np.mean(rms[3:] ** 2)):>13.4g}{tau:>14.3f}{sat:>7.1f}{viol:>11.4g}"
            f"{m['controller_time_us']['median']:>12.1f}{m['controller_time_us']['p99']:>9.1f}{m['qp_fallbacks']:>6d}"
        )
    return "\n".join(lines)

"""Per-level summaries of a study's runs and the mismatch each controller tolerates."""

from __future__ import annotations

from typing import Any

import numpy as np

from irp6_mj.model.params import PAPER
from irp6_mj.studies.robustness.spec import AXES, AXIS_NOMINAL, TOL_EXCESS_RAD, TOL_RMS_ABS, TOL_RMS_FACTOR


def _scalars(m: dict[str, Any]) -> dict[str, float]:
    rms = np.asarray(m["rms_error_rad"], float)
    return {
        "rms_error_rad": float(np.sqrt(np.mean(rms**2))),
        "max_error_rad": float(np.max(m["max_error_rad"])),
        "max_torque_ratio": float(np.max(np.asarray(m["max_abs_torque_nm"]) / PAPER.torque_limit)),
        "rms_torque_ratio": float(m["rms_torque_ratio"]),
        "saturation_pct": float(100.0 * np.mean(m["saturation_fraction"])),
        "limit_excess_rad": float(m["limit_excess_rad"]),
    }


def summarise(points: list[dict[str, Any]], runs: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """One row per (controller, axis, level): seeds pooled (mean error, worst of the rest)."""
    groups: dict[tuple, list[dict[str, Any]]] = {}
    for p in points:
        groups.setdefault((p["controller"], p["axis"], p["level"]), []).append(runs[p["task"]]["metrics"])
    rows = []
    for (ctrl, axis, level), ms in groups.items():
        sc = [_scalars(m) for m in ms]
        ok = sum(m["status"] == "ok" for m in ms)
        row = {
            "controller": ctrl,
            "axis": axis,
            "level": level,
            "runs": len(ms),
            "ok": ok,
            "status": "ok" if ok == len(ms) else f"diverged {len(ms) - ok}/{len(ms)}",
            "rms_error_rad": float(np.mean([s["rms_error_rad"] for s in sc])),
            "rms_error_rad_worst": float(np.max([s["rms_error_rad"] for s in sc])),
            "max_error_rad": float(np.max([s["max_error_rad"] for s in sc])),
            "max_torque_ratio": float(np.max([s["max_torque_ratio"] for s in sc])),
            "rms_torque_ratio": float(np.mean([s["rms_torque_ratio"] for s in sc])),
            "saturation_pct": float(np.mean([s["saturation_pct"] for s in sc])),
            "limit_excess_rad": float(np.max([s["limit_excess_rad"] for s in sc])),
            "qp_fallbacks": int(sum(m["qp_fallbacks"] for m in ms)),
        }
        reasons = sorted({m["diverged_reason"] for m in ms if m.get("diverged_reason")})
        if reasons:
            row["diverged_reasons"] = reasons
        rows.append(row)
    return rows


def tolerance(summary: list[dict[str, Any]]) -> dict[str, dict[str, Any]]:
    """For each controller, the mismatch it tolerates on each axis (see ``tolerance_rule``)."""
    out: dict[str, dict[str, Any]] = {}
    by = {(r["controller"], r["axis"], r["level"]): r for r in summary}
    for ctrl in dict.fromkeys(r["controller"] for r in summary):
        nom = by[(ctrl, "nominal", None)]
        if nom["status"] != "ok":
            out[ctrl] = {"nominal": "diverged"}
            continue

        def good(r: dict[str, Any], nom: dict[str, Any] = nom) -> bool:
            return (
                r["status"] == "ok"
                and r["rms_error_rad_worst"] <= TOL_RMS_FACTOR * nom["rms_error_rad"] + TOL_RMS_ABS
                and r["limit_excess_rad"] <= TOL_RMS_FACTOR * nom["limit_excess_rad"] + TOL_EXCESS_RAD
            )

        res: dict[str, Any] = {}
        for axis in AXES:
            x0 = AXIS_NOMINAL[axis]
            levels = sorted(lv for (c, a, lv) in by if c == ctrl and a == axis)
            bounds = []
            for side in (-1, 1):
                edge = x0
                for lv in sorted((lv for lv in levels if side * (lv - x0) > 0), key=lambda v: abs(v - x0)):
                    if not good(by[(ctrl, axis, lv)]):
                        break
                    edge = lv
                bounds.append(edge)
            first_bad = {}
            for side, edge in zip((-1, 1), bounds, strict=True):
                beyond = [lv for lv in levels if side * (lv - edge) > 0]
                if beyond:
                    first_bad["below" if side < 0 else "above"] = min(beyond, key=lambda v: abs(v - edge))
            res[axis] = {
                "tolerated": bounds if axis == "friction" else bounds[1],
                "untested_or_failed_beyond": first_bad,
            }
        out[ctrl] = res
    return out

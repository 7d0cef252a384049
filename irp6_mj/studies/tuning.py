"""Systematic PD-gain search with the paper's criterion: closest tracking without overshoot.

The paper tuned every controller "by trial and error" for "as close as possible position
tracking without any overshooting". This module makes that search reproducible: a
coordinate search, joint by joint, over (kp, damping ratio) on a fixed grid, each
candidate judged by a full closed-loop run of the whole arm. For joint i the candidate's
score is ``rms_i + OVERSHOOT_WEIGHT * max(0, overshoot_i - OVERSHOOT_TOL)``; it is
admissible when the run stays ok and joint i does not overshoot its goal by more than
:data:`OVERSHOOT_TOL`. A joint whose move needs more torque than eq. 5 cannot avoid
overshooting after saturation; the penalty then picks its least-overshooting gains.
The grid keeps the sampled loop well inside its stability region (kp Ts^2 <= 0.64 and
kv Ts <= 1 at Ts = 0.01 s); the paper's hybrid kp3 = 20000 (kp Ts^2 = 2) lies outside it
(Reading 19). Two sweeps over the joints; the result is written as JSON and loaded as the
``tuned`` parameter set. The result is written as JSON and
loaded as the ``tuned`` parameter set.
"""

from __future__ import annotations

from dataclasses import replace
from typing import Any

import numpy as np

from irp6_mj.control.params import ControllerSet, PdGains
from irp6_mj.control.sets import parameter_set
from irp6_mj.simulation.runner import run

OVERSHOOT_TOL = 1e-3
"""Largest overshoot past the goal counted as "no overshoot" [rad]."""
KP_GRID = 100.0 * 2.0 ** (np.arange(13) / 2)
"""Proportional gains tried per joint [1/s^2]."""
ZETA_GRID = np.array([0.7, 0.85, 1.0, 1.2, 1.5])
"""Damping ratios tried per joint; kv = 2 zeta sqrt(kp) [1/s]."""
OVERSHOOT_WEIGHT = 10.0
"""Penalty per radian of overshoot beyond the tolerance, in units of summed RMS error [-]."""
KV_TS_MAX = 1.0
"""Largest kv * Ts tried [-]."""


def _gains_of(params: ControllerSet, controller: str) -> PdGains:
    return params.ctc_pd if controller == "ctc-pd" else params.hybrid.gains


def _with_gains(params: ControllerSet, controller: str, gains: PdGains) -> ControllerSet:
    if controller == "ctc-pd":
        return replace(params, ctc_pd=gains)
    return replace(params, hybrid=replace(params.hybrid, gains=gains))


def _score(metrics: dict[str, Any], j: int) -> float:
    """Score of joint ``j`` in one run; lower is better, inf for a diverged run."""
    if metrics["status"] != "ok":
        return np.inf
    excess = max(0.0, metrics["overshoot_rad"][j] - OVERSHOOT_TOL)
    return metrics["rms_error_rad"][j] + OVERSHOOT_WEIGHT * excess


def tune_pd(controller: str, scenario: str = "paper", base: ControllerSet | None = None, sweeps: int = 2,
            progress: bool = False) -> tuple[PdGains, dict[str, Any]]:  # fmt: skip
    """Coordinate search of the PD gains of ``controller`` (``ctc-pd`` or ``hybrid``).

    Returns:
        The best gains and a record of the search (runs, final score).
    """
    params = base or parameter_set("paper")
    gains = _gains_of(params, controller)
    kp, kv = np.array(gains.kp, float), np.array(gains.kv, float)
    joints = list(range(6)) if controller == "ctc-pd" else list(params.hybrid.pd_joints)
    runs = 0

    def evaluate(kp_: np.ndarray, kv_: np.ndarray) -> dict[str, Any]:
        nonlocal runs
        runs += 1
        return run(controller, scenario, _with_gains(params, controller, PdGains(kp=kp_, kv=kv_))).metrics

    for sweep in range(sweeps):
        for i in range(len(kp)):
            best = _score(evaluate(kp, kv), joints[i])
            for kp_i in KP_GRID:
                for zeta in ZETA_GRID:
                    if 2 * zeta * np.sqrt(kp_i) * params.Ts > KV_TS_MAX:
                        continue
                    trial_kp, trial_kv = kp.copy(), kv.copy()
                    trial_kp[i], trial_kv[i] = kp_i, 2 * zeta * np.sqrt(kp_i)
                    s = _score(evaluate(trial_kp, trial_kv), joints[i])
                    if s < best:
                        best, kp, kv = s, trial_kp, trial_kv
            if progress:
                print(f"{controller} sweep {sweep + 1} of {sweeps}, joint {joints[i] + 1}: kp={kp[i]:.4g} "
                      f"kv={kv[i]:.4g} score={best:.4g}")  # fmt: skip
    final = evaluate(kp, kv)
    record = {
        "runs": runs,
        "admissible": [bool(final["overshoot_rad"][j] <= OVERSHOOT_TOL) for j in joints],
        "rms_error_rad": [final["rms_error_rad"][j] for j in joints],
        "overshoot_rad": [final["overshoot_rad"][j] for j in joints],
    }
    return PdGains(kp=tuple(float(x) for x in kp), kv=tuple(float(x) for x in kv)), record


def tune_all(scenario: str = "paper", progress: bool = False) -> dict[str, Any]:
    """Tune CTC-PD and the hybrid's PD gains; returns the JSON-ready record."""
    out: dict[str, Any] = {"scenario": scenario, "criterion": (
        f"per joint i: min rms_i + {OVERSHOOT_WEIGHT} * max(0, overshoot_i - {OVERSHOOT_TOL} rad)"),
        "kp_grid": KP_GRID.tolist(), "zeta_grid": ZETA_GRID.tolist()}  # fmt: skip
    for controller in ("ctc-pd", "hybrid"):
        gains, record = tune_pd(controller, scenario, progress=progress)
        out[controller] = {"kp": list(gains.kp), "kv": list(gains.kv), "search": record}
    return out

"""The constrained linear MPC of eq. 8-13, one concept per module.

* :mod:`~irp6_mj.control.mpc.model`: the prediction model (eq. 8-9, 13): exact
  zero-order hold, condensed prediction, fixed or varying over the horizon;
* :mod:`~irp6_mj.control.mpc.linearisation`: where the model is linearised
  (``"initial"``, ``"current"``, ``"predicted"``);
* :mod:`~irp6_mj.control.mpc.condensed`: the condensed QP of eq. 10-13 as a record
  (:class:`CondensedQp`), and the reference trajectory;
* :mod:`~irp6_mj.control.mpc.soft_limits`: output limits kept whenever they can be
  (two-stage solve), or the fixed-penalty form; its QPs in :mod:`~irp6_mj.control.mpc.slack_qps`;
* :mod:`~irp6_mj.control.mpc.estimator`: the input-disturbance estimate;
* :mod:`~irp6_mj.control.mpc.backends`: the QP solvers (DAQP, OSQP) behind one
  interface;
* :mod:`~irp6_mj.control.mpc.core`: one MPC on a joint subset (state, reference,
  fallback, diagnostics);
* :mod:`~irp6_mj.control.mpc.plain`: the plain engine that builds the QP every step;
* :mod:`~irp6_mj.control.mpc.fast`: the fast engine of the fixed model, and its row-set
  QPs (:mod:`~irp6_mj.control.mpc.row_sets`);
* :mod:`~irp6_mj.control.mpc.varying`: the fast engine of a model evaluated every
  step (structured matrices, the last active set tried first);
* :mod:`~irp6_mj.control.mpc.controller`: the ``mpc`` controller, and the members every
  controller that drives one of these engines shares (:class:`MpcBackedController`).
"""

from __future__ import annotations

from irp6_mj.control.mpc.backends import (
    BACKENDS,
    DaqpBackend,
    OsqpBackend,
    QpBackend,
    QpSolution,
    kkt_residuals,
    make_backend,
)
from irp6_mj.control.mpc.condensed import CondensedQp, build_condensed_qp, reference_trajectory, smoothing_factor
from irp6_mj.control.mpc.controller import MpcBackedController, MpcController, build_mpc
from irp6_mj.control.mpc.core import INJECTED_FAILURE, LinearMpc, MpcDiagnostics
from irp6_mj.control.mpc.estimator import disturbance_update, rest_disturbance
from irp6_mj.control.mpc.fast import FastMpc
from irp6_mj.control.mpc.linearisation import LINEARISATIONS, HorizonModel, Linearisation
from irp6_mj.control.mpc.model import KnownTorque, increment_response, prediction_matrices, rollout, zoh
from irp6_mj.control.mpc.plain import PlainMpc
from irp6_mj.control.mpc.soft_limits import (
    SoftSolution,
    solve_exact,
    solve_least_violation,
    solve_penalty,
)
from irp6_mj.control.mpc.varying import VaryingMpc

__all__ = [
    "KnownTorque",
    "BACKENDS",
    "INJECTED_FAILURE",
    "LINEARISATIONS",
    "CondensedQp",
    "DaqpBackend",
    "FastMpc",
    "HorizonModel",
    "Linearisation",
    "LinearMpc",
    "MpcBackedController",
    "MpcController",
    "MpcDiagnostics",
    "OsqpBackend",
    "PlainMpc",
    "QpBackend",
    "QpSolution",
    "SoftSolution",
    "VaryingMpc",
    "build_condensed_qp",
    "build_mpc",
    "disturbance_update",
    "increment_response",
    "kkt_residuals",
    "make_backend",
    "prediction_matrices",
    "reference_trajectory",
    "rest_disturbance",
    "rollout",
    "smoothing_factor",
    "solve_exact",
    "solve_least_violation",
    "solve_penalty",
    "zoh",
]

"""The constrained linear MPC of eq. 8-13, one concept per module.

* :mod:`~irp6_mj.control.mpc.problem`: the problem, defined once: one parametric QP and
  the builder that sums its terms (:class:`MpcProblem`); the terms of eq. 12 (tracking,
  increments, slack cost; increment, input and output bounds) in
  :mod:`~irp6_mj.control.mpc.terms`, each returning its part;
* :mod:`~irp6_mj.control.mpc.model`: the prediction (eq. 8-9, 13) of a model constant
  on segments of the horizon;
* :mod:`~irp6_mj.control.mpc.linearisation`: where the model is linearised
  (``"initial"``, ``"current"``, ``"predicted"``);
* :mod:`~irp6_mj.control.mpc.condensed`: one step's QP as a record (:class:`CondensedQp`),
  and the reference trajectory;
* :mod:`~irp6_mj.control.mpc.soft_limits`: output limits kept whenever they can be
  (two-stage solve), or the fixed-penalty form; its QPs in :mod:`~irp6_mj.control.mpc.slack_qps`;
* :mod:`~irp6_mj.control.mpc.estimator`: the input-disturbance estimate;
* :mod:`~irp6_mj.control.mpc.backends`: the QP solvers behind one interface, and the
  registry of those installed (:func:`available_solvers`);
* :mod:`~irp6_mj.control.mpc.core`: one MPC on a joint subset (state, reference,
  fallback), its records (diagnostics, reference) in :mod:`~irp6_mj.control.mpc.records`;
* :mod:`~irp6_mj.control.mpc.fixed`: the engine of the fixed model, precomputed from
  the problem's parametric QP (:mod:`~irp6_mj.control.mpc.fixed_maps`); its row sets in
  :mod:`~irp6_mj.control.mpc.row_sets`;
* :mod:`~irp6_mj.control.mpc.varying`: the engine of a model evaluated every step,
  the problem's QP built each step (compiled parts in :mod:`~irp6_mj.control.mpc.kernels` and
  :mod:`~irp6_mj.control.mpc.horizon_kernels`);
* :mod:`~irp6_mj.control.mpc.active_set`: the working-set step both engines take before
  a solver (compiled), accepted on the full QP's KKT conditions;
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
    available_solvers,
    make_backend,
)
from irp6_mj.control.mpc.condensed import CondensedQp, reference_trajectory, smoothing_factor
from irp6_mj.control.mpc.controller import MpcBackedController, MpcController, build_mpc
from irp6_mj.control.mpc.core import LinearMpc, ProblemSpec
from irp6_mj.control.mpc.estimator import disturbance_update, rest_disturbance
from irp6_mj.control.mpc.fixed import FixedModelMpc
from irp6_mj.control.mpc.linearisation import LINEARISATIONS, HorizonModel, Linearisation
from irp6_mj.control.mpc.model import KnownTorque, SegmentedHorizon
from irp6_mj.control.mpc.problem import MpcProblem, ParametricQp, Part, Prediction, Rows
from irp6_mj.control.mpc.records import HARD_INFEASIBLE, INJECTED_FAILURE, MpcDiagnostics
from irp6_mj.control.mpc.soft_limits import (
    SoftSolution,
    solve_exact,
    solve_least_violation,
    solve_penalty,
)
from irp6_mj.control.mpc.terms import (
    IncrementBounds,
    IncrementCost,
    InputBounds,
    OutputBounds,
    SlackCost,
    Tracking,
    default_problem,
)
from irp6_mj.control.mpc.varying import VaryingModelMpc

__all__ = [
    "CondensedQp",
    "DaqpBackend",
    "FixedModelMpc",
    "HARD_INFEASIBLE",
    "HorizonModel",
    "INJECTED_FAILURE",
    "IncrementBounds",
    "IncrementCost",
    "InputBounds",
    "KnownTorque",
    "LINEARISATIONS",
    "LinearMpc",
    "Linearisation",
    "MpcBackedController",
    "MpcController",
    "MpcDiagnostics",
    "MpcProblem",
    "OsqpBackend",
    "OutputBounds",
    "ParametricQp",
    "Part",
    "Prediction",
    "ProblemSpec",
    "QpBackend",
    "QpSolution",
    "Rows",
    "BACKENDS",
    "SegmentedHorizon",
    "SlackCost",
    "SoftSolution",
    "Tracking",
    "VaryingModelMpc",
    "available_solvers",
    "build_mpc",
    "default_problem",
    "disturbance_update",
    "make_backend",
    "reference_trajectory",
    "rest_disturbance",
    "smoothing_factor",
    "solve_exact",
    "solve_least_violation",
    "solve_penalty",
]

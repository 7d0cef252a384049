"""The records an MPC keeps beside its state: what it saw over a run
(:class:`MpcDiagnostics`), the reference it tracks (:class:`Reference`), and the status
texts of the steps it fails on purpose or by its problem's definition."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

INJECTED_FAILURE = "injected failure"
"""Status text recorded for a solve failed on purpose (``LinearMpc.inject``)."""

HARD_INFEASIBLE = "hard output limits"
"""How the status of a step begins whose hard QP found no plan when the output rows may not
give way (``OutputBounds(soft=False)``): the MPC falls back. The reason follows in brackets:
the solver's status, or ``out of reach`` where no increment within its bounds can bring a
joint back (the QP is infeasible before any solve)."""


@dataclass
class MpcDiagnostics:
    """What the MPC saw over a run.

    Attributes:
        max_slack: largest planned violation of each joint's limits [rad], (n,): nonzero
            only at steps whose hard QP was infeasible (or, with ``"penalty"``, where the
            penalty let the plan cross).
        least_violation_steps: steps whose hard QP was infeasible (stages 1-2 ran).
        max_multiplier_ratio: ``"penalty"`` only: the largest sum of a joint's output-bound
            multipliers over ``slack_penalty`` at zero slack (the penalty is exact while
            it stays below 1), (n,).
        backend_solves: QPs handed to a backend, row sets and least-violation stages alike
            (a step may need several).
        row_sets: QP backends set up (row sets and stages; each is kept and warm-started);
            a run's count (from ``reset_diagnostics``) leaves out those the engine set up
            when it was built.
    """

    max_slack: np.ndarray
    max_multiplier_ratio: np.ndarray
    least_violation_steps: int = 0
    backend_solves: int = 0
    row_sets: int = 0


@dataclass
class Reference:
    """An MPC's reference of every joint (:attr:`LinearMpc.reference`).

    Attributes:
        q: desired positions at steps 0 .. T + Np [rad], (T + Np + 1, nv), the last one held.
        qd: desired velocities [rad/s], (T + Np + 1, nv), zero beyond T.
        T: samples given.
    """

    q: np.ndarray
    qd: np.ndarray
    T: int = field(default=1)

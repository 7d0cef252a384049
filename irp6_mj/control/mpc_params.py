"""The MPC's parameter record: what is solved (:class:`MpcProblemParams`) and how
(:class:`MpcStrategy`), as one flat :class:`MpcParams` (a parameter file's ``[mpc]``
section), validated on construction like every record of :mod:`~irp6_mj.control.params`,
which re-exports it.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from irp6_mj.errors import ParameterError
from irp6_mj.validation import WEIGHT_MAX, WEIGHT_WHY, parameter_vector

LINEARISATIONS = ("initial", "current", "predicted")
"""Where the MPC's model is linearised (:mod:`irp6_mj.control.mpc.linearisation`)."""

SOFT_LIMITS = ("exact", "penalty", "hard")
"""How the MPC treats its output limits (``MpcParams.soft_limits``;
:mod:`irp6_mj.control.mpc.soft_limits`)."""
REFERENCES = ("desired", "clipped")
"""What the MPC's tracking cost follows (``MpcParams.reference``): ``"clipped"`` (the
default), q_d projected onto Table 1 and the reference trajectory started from the
measured positions projected onto it; ``"desired"``, q_d as the trajectory gives it and
the reference trajectory started where the joints stand (the paper's)."""
DEFAULT_VIOLATION_TOL = 1e-5
"""Default of ``MpcParams.violation_tol`` [rad]: above the accuracy of the least-violation
stage (:data:`irp6_mj.control.mpc.soft_limits.SLACK_TOL`)."""

MAX_HORIZON = 400
"""Largest prediction horizon Np [steps] (4 s at Ts = 10 ms; the condensed QP is dense)."""


@dataclass(frozen=True)
class MpcProblemParams:
    """What the MPC solves (:attr:`MpcParams.problem`): horizons, weights, the reference
    filter, the increment bound and the soft rows' form and cost (the terms of
    :mod:`irp6_mj.control.mpc.problem`). Fields as :class:`MpcParams`'s."""

    Np: int
    Nu: int
    psi: Any
    lam: Any
    T_ref: float
    du_max: Any
    soft_limits: str
    slack_penalty: float
    slack_quadratic: float
    reference: str


@dataclass(frozen=True)
class MpcStrategy:
    """How the MPC solves it (:attr:`MpcParams.strategy`): the model's linearisation, the
    disturbance estimator, the solver and its tolerance. Fields as :class:`MpcParams`'s."""

    linearisation: str
    linearisation_points: int
    disturbance_gain: float
    violation_tol: float
    solver: str


@dataclass(frozen=True)
class MpcParams:
    """Linear MPC tuning (eq. 10-13): the problem (:attr:`problem`) and the strategy
    (:attr:`strategy`), one flat record so a parameter file keeps one ``[mpc]`` section.

    Attributes:
        Np: prediction horizon [steps], 1 <= Np <= :data:`MAX_HORIZON`.
        Nu: control horizon [steps], 1 <= Nu <= Np.
        psi: output tracking weights [1/rad^2], > 0, one per MPC joint.
        lam: input-increment weights [1/(N m)^2], >= 0, one per MPC joint.
        T_ref: reference-trajectory time constant [s], >= 0 (0: track q_d directly).
        du_max: input-increment bound per step [N m], > 0, one per MPC joint (not in
            the paper; default ``None``: the torque limits of eq. 5, so a full reversal
            takes two steps). The MPC uses ``min(du_max, torque_rate_limit x Ts)`` with
            the arm's torque-rate limit (``dynamics.limits``; none on the IRp-6).
        soft_limits: ``"exact"`` (default): the Table 1 limits hold in the plan whenever
            a plan can keep them, otherwise the joints cross them by the least possible
            total (:mod:`irp6_mj.control.mpc.soft_limits`); ``"penalty"``: the classic
            soft constraint with a fixed linear penalty ``slack_penalty``, exact only while
            the limit multipliers stay below it; ``"hard"``: hard rows
            (``OutputBounds(soft=False)``), so a step whose QP has no plan that keeps
            them fails (status :data:`~irp6_mj.control.mpc.records.HARD_INFEASIBLE`) and
            the MPC falls back to its last plan, shifted (from a start outside Table 1,
            the paper's, every step does).
        slack_penalty: linear penalty on each joint's largest violation over the horizon
            [1/rad], > 0; with ``"exact"`` it only shapes the plan within the least
            violation, when no plan keeps the limits.
        slack_quadratic: quadratic penalty on the slacks [1/rad^2], >= 0 (as
            ``slack_penalty``); the QP uses at least
            :data:`~irp6_mj.control.mpc.slack_qps.SLACK_CURVATURE` times the tracking
            Hessian's mean diagonal (half of it), so that 0 solves too.
        violation_tol: ``"exact"`` only: when no plan keeps the limits, how much more than
            its least violation each joint that lies outside its range now and has not been
            inside it since the run began may take [rad],
            >= 1e-5 (the default: ten times the least-violation stage's accuracy). A joint
            inside its range that must cross gets at most the default: a larger tolerance
            there is a budget for crossing that the tracking spends in full.
        reference: what the tracking cost follows (:data:`REFERENCES`): ``"clipped"``
            (default) each MPC joint's q_d projected onto its Table 1 range and the
            reference trajectory started from its measured position projected onto it,
            so a goal beyond the range does not press the plan against the limit rows
            and a joint outside is led back from its limit; ``"desired"`` (the paper's)
            q_d as given, started where the joint stands (docs/reading-the-paper.md,
            Reading 24).
        disturbance_gain: gain g of the input-disturbance estimator in [0, 1]: d += g x
            (one-step residual torque); 1 is dead-beat, 0 disables offset-free tracking.
        linearisation: where M, N, G, F of the prediction model are taken: ``"initial"``
            (the paper's, once at q0 = qd0 = 0), ``"current"`` (at the measured state each
            step, held over the horizon) or ``"predicted"`` (along the previous plan's
            predicted trajectory, varying over the horizon).
        linearisation_points: ``"predicted"`` only: horizon steps at which the terms are
            evaluated (evenly spaced, each held until the next), >= 1; more than Np means
            every step.
        solver: QP backend, ``"active-set"`` (default, DAQP) or ``"osqp"``.
    """

    Np: int = 40
    Nu: int = 6
    psi: Any = (600.0, 600.0, 700.0, 1000.0, 1000.0, 2000.0)
    lam: Any = (1e-6, 10e-6, 30e-6, 200e-6, 100e-6, 100e-6)
    T_ref: float = 1.0
    du_max: Any = None
    soft_limits: str = "exact"
    slack_penalty: float = 1e5
    slack_quadratic: float = 1e3
    violation_tol: float = DEFAULT_VIOLATION_TOL
    reference: str = "clipped"
    disturbance_gain: float = 1.0
    linearisation: str = "initial"
    linearisation_points: int = 4
    solver: str = "active-set"

    @property
    def problem(self) -> MpcProblemParams:
        """The fields that say what is solved."""
        return MpcProblemParams(**{k: getattr(self, k) for k in MpcProblemParams.__dataclass_fields__})

    @property
    def strategy(self) -> MpcStrategy:
        """The fields that say how it is solved."""
        return MpcStrategy(**{k: getattr(self, k) for k in MpcStrategy.__dataclass_fields__})

    @classmethod
    def of(cls, problem: MpcProblemParams, strategy: MpcStrategy) -> MpcParams:
        """The record of a problem and a strategy."""
        return cls(**problem.__dict__, **strategy.__dict__)

    def validated(self, joints: tuple[int, ...], prefix: str = "mpc") -> MpcParams:
        n = len(joints)
        for key, hi in (("Np", MAX_HORIZON), ("Nu", MAX_HORIZON), ("linearisation_points", MAX_HORIZON)):
            v = getattr(self, key)
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or not 1 <= v <= hi:
                raise ParameterError(f"{prefix}.{key} must be an integer in [1, {hi}], got {v!r}")
        if self.Nu > self.Np:
            raise ParameterError(f"{prefix}.Nu must be <= {prefix}.Np, got Nu={self.Nu}, Np={self.Np}")
        out = replace(
            self,
            Np=int(self.Np),
            Nu=int(self.Nu),
            # More points than horizon steps mean every step.
            linearisation_points=min(int(self.linearisation_points), int(self.Np)),
            psi=parameter_vector(f"{prefix}.psi", self.psi, n, positive=True, hi=WEIGHT_MAX, why_hi=WEIGHT_WHY),
            lam=parameter_vector(f"{prefix}.lam", self.lam, n, nonneg=True, hi=WEIGHT_MAX, why_hi=WEIGHT_WHY),
            # None stays None: the default is the torque limit of whichever joints the MPC
            # controls, so a later change of the hybrid's split needs no new du_max.
            du_max=None if self.du_max is None else parameter_vector(f"{prefix}.du_max", self.du_max, n, positive=True),
        )
        for key, lo, hi in (
            ("T_ref", 0.0, np.inf),
            ("slack_penalty", 1e-12, np.inf),
            ("slack_quadratic", 0.0, np.inf),
            ("violation_tol", DEFAULT_VIOLATION_TOL, np.inf),
            ("disturbance_gain", 0.0, 1.0),
        ):
            v = getattr(self, key)
            if not isinstance(v, (int, float)) or isinstance(v, bool) or not (lo <= v <= hi) or not np.isfinite(v):
                allowed = f"a finite number >= {lo:g}" if hi == np.inf else f"a number in [{lo:g}, {hi:g}]"
                raise ParameterError(f"{prefix}.{key} must be {allowed}, got {v!r}")
        from irp6_mj.control.mpc.backends import BACKENDS  # the solver registry (a leaf module)

        for key, allowed in (("solver", tuple(BACKENDS)), ("linearisation", LINEARISATIONS),
                             ("soft_limits", SOFT_LIMITS), ("reference", REFERENCES)):  # fmt: skip
            v = getattr(self, key)
            if v not in allowed:
                raise ParameterError(f"{prefix}.{key} must be one of {list(allowed)}, got {v!r}")
        return out

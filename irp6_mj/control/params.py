"""Controller parameter records: one frozen dataclass per controller, and the set of all four.

Each controller takes one frozen dataclass; every field is validated on construction so
a bad value fails before any simulation starts, with a message naming the key, the value
and what is allowed.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from irp6_mj.errors import ParameterError
from irp6_mj.model.params import JOINT_NAMES
from irp6_mj.validation import WEIGHT_MAX, WEIGHT_WHY, check_real, parameter_vector

IRP6_JOINTS: tuple[str, ...] = JOINT_NAMES
"""The IRp-6's joint names, j1..j6 (those of ``models/irp6.xml`` and
:data:`~irp6_mj.model.limits.IRP6_LIMITS`): the joints of :class:`ControllerSet`'s default.
Spelled here so that parsing a command line does not load MuJoCo."""

TS_MIN, TS_MAX = 1e-3, 20e-3
"""Allowed control period [s] (the paper's c2d range, Reading 14)."""


def check_ts(Ts: float) -> float:
    """Validate a control period [s]."""
    return check_real("Ts", Ts, TS_MIN, TS_MAX, "[0.001, 0.02] s")


@dataclass(frozen=True)
class PdGains:
    """Diagonal PD gains of eq. 7 / eq. 14.

    Attributes:
        kp: proportional gains [1/s^2], one per controlled joint.
        kv: derivative gains [1/s], one per controlled joint.
    """

    kp: np.ndarray
    kv: np.ndarray

    def validated(self, n: int, prefix: str) -> PdGains:
        return PdGains(
            kp=parameter_vector(f"{prefix}.kp", self.kp, n, nonneg=True),
            kv=parameter_vector(f"{prefix}.kv", self.kv, n, nonneg=True),
        )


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
COUPLINGS = ("estimated", "predicted")
"""How the hybrid's MPC sees its coupling to the PD joints (:class:`HybridParams`)."""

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
            the MPC falls back to its last plan, shifted.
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


@dataclass(frozen=True)
class HybridParams:
    """Hybrid controller of eq. 14 (Reading 19).

    Attributes:
        pd_joints: joints under CTC-PD, 0-based indices or joint names (a validated
            record holds sorted indices); the others are under MPC.
        gains: PD gains of the CTC-PD joints.
        mpc: MPC tuning for the remaining joints.
        coupling: how the MPC sees the torque the PD joints' motion exerts on its joints
            (:data:`COUPLINGS`, Reading 25): ``"estimated"`` (the paper's: its disturbance
            estimate absorbs it) or ``"predicted"`` (the hybrid rolls the PD joints'
            control law forward over the horizon and hands the MPC the coupling torque,
            :mod:`~irp6_mj.control.coupling`).
    """

    pd_joints: tuple[int | str, ...] = (0, 1, 2)
    gains: PdGains = field(default_factory=lambda: PdGains(kp=(1700.0, 1700.0, 20000.0), kv=(48.0, 48.0, 56.0)))
    mpc: MpcParams = field(default_factory=lambda: MpcParams(psi=(800.0, 700.0, 1000.0), lam=(100e-6, 200e-6, 500e-6)))
    coupling: str = "estimated"

    def mpc_joints(self, n: int = len(IRP6_JOINTS)) -> tuple[int, ...]:
        """The joints under the MPC on an arm of ``n`` joints (default the IRp-6's six): those
        not in :attr:`pd_joints` (indices, as :meth:`validated` leaves them)."""
        return tuple(j for j in range(n) if j not in self.pd_joints)

    def validated(self, joints: tuple[str, ...] | int = IRP6_JOINTS) -> HybridParams:
        """A checked copy for the arm whose joints are ``joints`` (names, root to tip, or
        their number): ``pd_joints`` may name joints or give 0-based indices; the copy
        holds sorted indices, and :meth:`mpc_joints` the rest.

        Raises:
            ParameterError: naming the key, the value and what is allowed.
        """
        names = tuple(f"joint {i}" for i in range(joints)) if isinstance(joints, int) else tuple(joints)
        n = len(names)
        expected = (f"distinct joint indices 0..{n - 1} or names {list(names)}, leaving at least one joint to "
                    "each controller")  # fmt: skip
        items = [self.pd_joints] if isinstance(self.pd_joints, (str, int)) else self.pd_joints
        try:
            pd = tuple(sorted(names.index(j) if isinstance(j, str) else int(j) for j in items))
        except (TypeError, ValueError):
            raise ParameterError(f"hybrid.pd_joints must be {expected}, got {self.pd_joints!r}") from None
        if any(isinstance(j, bool) for j in items):
            raise ParameterError(f"hybrid.pd_joints must be {expected}, got {self.pd_joints!r}")
        if len(set(pd)) != len(pd) or any(j < 0 or j >= n for j in pd) or not (0 < len(pd) < n):
            raise ParameterError(f"hybrid.pd_joints must be {expected}, got {self.pd_joints!r}")
        if self.coupling not in COUPLINGS:
            raise ParameterError(f"hybrid.coupling must be one of {list(COUPLINGS)}, got {self.coupling!r}")
        out = replace(self, pd_joints=pd)
        return replace(
            out,
            gains=self.gains.validated(len(pd), "hybrid.gains"),
            mpc=self.mpc.validated(out.mpc_joints(n), "hybrid.mpc"),
        )


PAPER_CTC_GAINS = PdGains(kp=(1300.0, 1350.0, 1550.0, 1100.0, 1100.0, 1300.0), kv=(27.0, 24.0, 25.0, 22.0, 24.0, 25.0))
"""CTC-PD gains of the paper (Reading 12)."""


CONTROLLER_SECTIONS = {"ctc-pd": "ctc_pd", "computed-torque": "computed_torque", "mpc": "mpc", "hybrid": "hybrid"}
"""Controller name -> its field of :class:`ControllerSet` (also the section of a TOML
parameter file and of a ``--set`` key)."""


@dataclass(frozen=True)
class ControllerSet:
    """One parameter set for every controller, plus the control period.

    The default is the paper's set for the IRp-6; the set of any other arm comes from
    :func:`irp6_mj.control.defaults.default_parameters`.

    Attributes:
        Ts: control period [s] in [0.001, 0.02].
        ctc_pd: gains of eq. 7.
        computed_torque: gains of the full computed-torque baseline.
        mpc: linear MPC tuning.
        hybrid: hybrid tuning.
        joints: the names of the arm's joints, root to tip (default the IRp-6's j1..j6):
            every per-joint vector of the set has one entry per joint (the MPC's and the
            hybrid's per MPC or PD joint), and the hybrid's split may name them.
    """

    Ts: float = 0.01
    ctc_pd: PdGains = PAPER_CTC_GAINS
    computed_torque: PdGains = PAPER_CTC_GAINS
    mpc: MpcParams = field(default_factory=MpcParams)
    hybrid: HybridParams = field(default_factory=HybridParams)
    joints: tuple[str, ...] = IRP6_JOINTS

    @property
    def n(self) -> int:
        """Number of joints."""
        return len(self.joints)

    def section(self, controller: str) -> PdGains | MpcParams | HybridParams:
        """The parameters of ``controller`` (a name of :data:`CONTROLLER_SECTIONS`)."""
        return getattr(self, CONTROLLER_SECTIONS[controller])

    def validated(self) -> ControllerSet:
        """A checked copy, every vector sized by :attr:`joints`.

        Raises:
            ParameterError: naming the key, the value and what is allowed.
        """
        joints = self.joints
        if (isinstance(joints, str) or not isinstance(joints, (list, tuple)) or not joints
                or not all(isinstance(j, str) and j for j in joints) or len(set(joints)) != len(joints)):  # fmt: skip
            raise ParameterError(f"joints must be a list of distinct joint names, got {joints!r}")
        joints = tuple(joints)
        n = len(joints)
        return ControllerSet(
            Ts=check_ts(self.Ts),
            ctc_pd=self.ctc_pd.validated(n, "ctc-pd"),
            computed_torque=self.computed_torque.validated(n, "computed-torque"),
            mpc=self.mpc.validated(tuple(range(n)), "mpc"),
            hybrid=self.hybrid.validated(joints),
            joints=joints,
        )

"""Controller parameter records: one frozen dataclass per controller, and the set of all four.

Each controller takes one frozen dataclass; every field is validated on construction so
a bad value fails before any simulation starts, with a message naming the key, the value
and what is allowed.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from irp6_mj.control.mpc_params import (  # noqa: F401 (re-exported: the records of every controller here)
    DEFAULT_VIOLATION_TOL,
    LINEARISATIONS,
    MAX_HORIZON,
    REFERENCES,
    SOFT_LIMITS,
    MpcParams,
    MpcProblemParams,
    MpcStrategy,
)
from irp6_mj.errors import ParameterError
from irp6_mj.model.params import JOINT_NAMES
from irp6_mj.validation import check_real, parameter_vector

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


COUPLINGS = ("estimated", "predicted")
"""How the hybrid's MPC sees its coupling to the PD joints (:class:`HybridParams`)."""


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

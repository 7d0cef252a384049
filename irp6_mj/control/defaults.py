"""The default parameter set of an arm: the paper's for the IRp-6, derived from the model
for any other arm.

An arm that is not the IRp-6 gets nothing copied from the paper's per-joint numbers:

* **PD gains** (CTC-PD, computed torque, the hybrid's PD joints) from a natural frequency
  and a damping ratio, the same on every joint (the gains act on the error after M scales
  it, so they are accelerations per error and need no per-joint scaling):

  .. math:: k_p = \\omega_n^2, \\qquad k_v = 2 \\zeta \\omega_n

  with :data:`OMEGA_N` = 20 rad/s and :data:`ZETA` = 1 (critically damped; at
  Ts = 10 ms a period of 2 pi / 20 = 0.31 s is 31 control steps).
* **MPC weights**: psi uniform, :data:`PSI`, the geometric mean of the paper's psi; the
  increment weights scaled by the torque limits, so that an increment of the same share of
  its limit costs the same on every joint, as the paper's weights do on the average:

  .. math:: \\lambda_j = c\\, \\psi / \\tau_{max,j}^2, \\qquad
            c = \\operatorname{geomean}_j\\big(\\lambda^{paper}_j \\tau^{paper\\,2}_{max,j} / \\psi^{paper}_j\\big)

  (:data:`LAMBDA_SHARE`, from the paper's MPC and eq. 5). Horizons, T_ref, the
  disturbance gain, the soft limits and the solver are the paper's MPC's (they are not
  per joint). The linearisation is :data:`LINEARISATION`, ``"current"``: the paper's
  ``"initial"`` takes M, N, G, F once at q = 0, a pose that means nothing on another arm
  (it lies outside the Panda's joint 4 range); taken at the measured state each step, the
  model holds wherever the arm goes.
* **Hybrid split**: the last min(3, n - 1) joints (the wrist, as in the paper) under the
  MPC, CTC-PD on the rest; ``pd_joints`` (names or indices) gives another split, with the
  gains and weights above for its joints (what ``--set hybrid.pd_joints=...`` builds on).
* Ts = 10 ms, the paper's.

The set is written whole into every run's ``params.toml``, so a run repeats from its folder.
"""

from __future__ import annotations

from dataclasses import replace
from typing import Any

import numpy as np

from irp6_mj.control.params import ControllerSet, HybridParams, MpcParams, PdGains
from irp6_mj.model.dynamics import MujocoDynamics
from irp6_mj.model.limits import IRP6_LIMITS, ArmLimits
from irp6_mj.model.params import PAPER
from irp6_mj.model.robots import Robot

OMEGA_N = 20.0
"""Natural frequency of the derived PD gains [rad/s]."""
ZETA = 1.0
"""Damping ratio of the derived PD gains."""
LINEARISATION = "current"
"""The derived MPC's (and the hybrid's MPC's) linearisation."""
WRIST_JOINTS = 3
"""Joints at the tip the hybrid's default split puts under the MPC (at most n - 1)."""


def _geomean(x: np.ndarray) -> float:
    return float(np.exp(np.mean(np.log(np.asarray(x, float)))))


PSI = _geomean(MpcParams().psi)
"""Uniform output weight of the derived MPC [1/rad^2]: the geometric mean of the paper's."""
LAMBDA_SHARE = _geomean(np.asarray(MpcParams().lam) * PAPER.torque_limit**2 / np.asarray(MpcParams().psi))
"""c of the module: the paper's increment weight times its torque limit squared, per unit of
output weight, geometric mean over the six joints."""


def _limits_of(arm: Robot | MujocoDynamics | ArmLimits) -> ArmLimits:
    return arm if isinstance(arm, ArmLimits) else arm.limits


def is_irp6(arm: Robot | MujocoDynamics | ArmLimits) -> bool:
    """Whether ``arm`` is the IRp-6: a :class:`Robot` says so; limits are the IRp-6's when
    they equal eq. 5 and Table 1 joint by joint (names included)."""
    if isinstance(arm, Robot):
        return arm.is_irp6
    lim = _limits_of(arm)
    return lim.names == IRP6_LIMITS.names and all(
        np.array_equal(getattr(lim, k), getattr(IRP6_LIMITS, k)) for k in ("torque_limit", "q_min", "q_max")
    )


def pd_gains(n: int, omega_n: float = OMEGA_N, zeta: float = ZETA) -> PdGains:
    """Diagonal PD gains kp = omega_n^2 [1/s^2], kv = 2 zeta omega_n [1/s] on ``n`` joints."""
    return PdGains(kp=np.full(n, omega_n**2), kv=np.full(n, 2.0 * zeta * omega_n))


def mpc_weights(torque_limit: np.ndarray, base: MpcParams) -> MpcParams:
    """``base`` with psi = :data:`PSI`, lam_j = c psi / tau_max_j^2 for joints whose
    torque limits [N m] are ``torque_limit``, and :data:`LINEARISATION`."""
    tau = np.asarray(torque_limit, float)
    return replace(base, psi=np.full(tau.size, PSI), lam=LAMBDA_SHARE * PSI / tau**2, linearisation=LINEARISATION)


def default_split(n: int) -> tuple[int, ...]:
    """The hybrid's default CTC-PD joints: all but the last min(3, n - 1)."""
    return tuple(range(n - min(WRIST_JOINTS, n - 1)))


def default_parameters(arm: Robot | MujocoDynamics | ArmLimits, pd_joints: Any = None) -> ControllerSet:
    """The validated default set of ``arm``: the paper's for the IRp-6, else the module's,
    with the hybrid's CTC-PD joints ``pd_joints`` (names or 0-based indices; None: the
    default split). On the IRp-6 ``pd_joints`` is ignored (the paper's split and gains).

    Raises:
        ParameterError: for an arm of one joint (the hybrid needs two), or a bad split.
    """
    if is_irp6(arm):
        return ControllerSet().validated()
    lim = _limits_of(arm)
    n = lim.n
    if pd_joints is None:
        pd = default_split(n)
    else:  # the split checked and made indices, with placeholder gains of every size
        probe = HybridParams(pd_joints=pd_joints, gains=PdGains(kp=0.0, kv=0.0), mpc=MpcParams(psi=1.0, lam=0.0))
        pd = probe.validated(lim.names).pd_joints
    wrist = [j for j in range(n) if j not in pd]
    paper_hybrid = HybridParams()
    hybrid = HybridParams(pd_joints=pd, gains=pd_gains(len(pd)),
                          mpc=mpc_weights(lim.torque_limit[wrist], paper_hybrid.mpc),
                          coupling=paper_hybrid.coupling)  # fmt: skip
    return ControllerSet(Ts=ControllerSet().Ts, ctc_pd=pd_gains(n), computed_torque=pd_gains(n),
                         mpc=mpc_weights(lim.torque_limit, MpcParams()), hybrid=hybrid, joints=lim.names).validated()  # fmt: skip

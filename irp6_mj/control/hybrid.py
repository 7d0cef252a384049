"""Hybrid controller of eq. 14: CTC-PD on some joints, linear MPC on the rest.

tau = [u_pd; u_mpc] with

* u_pd = M0[pd, pd] (Kp e + Kv e_dot) + (N0 + G0 + F0)[pd], the CTC-PD of eq. 7 with the
  matching block of M0 and entries of N0, G0, F0 (no desired-acceleration feedforward);
* u_mpc from the linear MPC of :mod:`irp6_mj.control.mpc` on its own sub-model
  (the M[mpc, mpc] block, (N + G + F)[mpc], linearised as ``mpc.linearisation`` says).
  The coupling to the PD joints is not in that model: with ``hybrid.coupling =
  "estimated"`` (the paper's) the MPC's input-disturbance estimate absorbs it; with
  ``"predicted"`` the hybrid predicts it from the PD joints' control law and hands it
  to the MPC as a known torque (:mod:`~irp6_mj.control.coupling`).

The default split is the paper's: CTC-PD on joints 1-3 (0-based 0, 1, 2), MPC on the
wrist 4-6, with the paper's gains and weights (:class:`~irp6_mj.control.params.HybridParams`,
kp3 = 20000 as published). The split is ``HybridParams.pd_joints``.

The PD torque is not clipped here (the plant saturates it, eq. 5, and the closed loop
logs it); the MPC's torque respects eq. 5 by construction.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from irp6_mj.control.coupling import CouplingPredictor
from irp6_mj.control.mpc import LinearMpc, MpcBackedController, ProblemSpec, build_mpc
from irp6_mj.control.params import HybridParams, MpcParams, PdGains
from irp6_mj.control.reference import TrajectoryPoint
from irp6_mj.model.dynamics import MujocoDynamics


class HybridController(MpcBackedController):
    """CTC-PD on ``params.pd_joints``, linear MPC on the other joints (eq. 14).

    Args:
        dynamics: the dynamics-terms function (read once, for M0, N0, G0, F0 at q0 = 0).
        Ts: control period [s].
        params: split, PD gains and MPC tuning (validated here).
        problem: the MPC's problem, or a function of its default one
            (:class:`~irp6_mj.control.mpc.core.LinearMpc`).

    Fault injection: :meth:`inject_qp_failure` (the MPC's solves only). Parameter changes
    between steps: :meth:`set_params`, :meth:`set_gains`, :meth:`set_mpc_params`.
    """

    name = "hybrid"

    def __init__(self, dynamics: MujocoDynamics, Ts: float, params: HybridParams, problem: ProblemSpec = None) -> None:
        super().__init__(dynamics, Ts)
        self.problem_of = problem
        lin = self.linearisation()
        self.M0 = lin.M
        self.bias0 = lin.N + lin.G + lin.F
        self.mpc: LinearMpc | None = None
        self.params: HybridParams | None = None
        self._ref_q: np.ndarray | None = None
        self._ref_qd: np.ndarray | None = None
        self._n = dynamics.limits.n
        self._tau = np.zeros(self._n)
        self._coupling: CouplingPredictor | None = None
        self.set_params(params)

    # ------------------------------------------------------------------ parameters
    def set_params(self, params: HybridParams) -> None:
        """Replace split, gains and MPC tuning (validated as at construction).

        May be called between steps. With the same split the MPC keeps its previous
        input, disturbance estimate and statistics; with a new split its inputs start from
        the last total torque and its disturbance estimate from the rest assumption
        (with the dead-beat gain, g = 1, one step of estimation corrects it).

        Raises:
            ParameterError: if a value is out of range (the controller is unchanged).
        """
        params = params.validated(self.dynamics.limits.names)
        old, old_mpc = self.params, self.mpc
        pd = np.array(params.pd_joints, dtype=int)
        mp = np.array(params.mpc_joints(self._n), dtype=int)
        predicted = params.coupling == "predicted"
        mpc = build_mpc(self.dynamics, self.Ts, params.mpc, mp, known_torque=predicted, problem=self.problem_of)
        if old_mpc is not None and old.pd_joints != params.pd_joints:
            # The MPC's joint set changes: its inputs start from the last total torque.
            u_full = self._tau.copy()
            u_full[old_mpc.joints] = old_mpc.u_prev
            mpc.reset_state(u_full[mp], old_mpc.qd_prev)
            mpc.stats, mpc.inject = old_mpc.stats, old_mpc.inject
            mpc.take_entry_from(old_mpc)  # the joints it kept keep their record of entering their range
        elif old_mpc is not None:
            mpc.carry_state_from(old_mpc)
        self._pd, self._mp = pd, mp
        self.mpc = mpc
        self._coupling = (CouplingPredictor(self.dynamics, pd, mp, self.Ts, params.mpc.Np,
                                              self.dynamics.limits.torque_limit)
                          if predicted else None)  # fmt: skip
        self.params = params
        if self._ref_q is not None:
            mpc.set_reference(self._ref_q, self._ref_qd)
        self._set_gains(params.gains)

    def set_gains(self, gains: PdGains) -> None:
        """Replace the PD gains (validated: one non-negative kp, kv per PD joint)."""
        self.params = replace(self.params, gains=gains).validated(self.dynamics.limits.names)
        self._set_gains(self.params.gains)

    def set_mpc_params(self, mpc: MpcParams) -> None:
        """Replace the MPC tuning (validated for the MPC joints) and rebuild its QP."""
        self.set_params(replace(self.params, mpc=mpc))

    def _set_gains(self, gains: PdGains) -> None:
        pd = self._pd
        kp, kv = np.asarray(gains.kp, float), np.asarray(gains.kv, float)
        M0pd = self.M0[np.ix_(pd, pd)]
        self._kp, self._kv, self._M0pd = kp, kv, M0pd
        # u_pd = uff_k - Kq q - Kqd qd,  uff_k = M0pd (kp q_d + kv qd_d) + bias0_pd.
        self._Kq = np.zeros((pd.size, self._n))
        self._Kq[:, pd] = M0pd * kp
        self._Kqd = np.zeros((pd.size, self._n))
        self._Kqd[:, pd] = M0pd * kv
        self._bias_pd = self.bias0[pd]
        self._load_feedforward()

    def _load_feedforward(self) -> None:
        if self._ref_q is None:
            self._uff = self._bias_pd[None, :].copy()
            return
        pd = self._pd
        uff = (self._ref_q[:, pd] * self._kp + self._ref_qd[:, pd] * self._kv) @ self._M0pd.T + self._bias_pd
        self._uff = np.ascontiguousarray(uff)

    # ------------------------------------------------------------------ interface
    # solver_name, horizon, diagnostics, inject_qp_failure: MpcBackedController's, on the
    # wrist MPC (the PD joints have no QP; a failed solve affects the MPC joints only).

    def reset(self, ref: TrajectoryPoint, q: np.ndarray, qd: np.ndarray, u_prev: np.ndarray | None = None) -> None:
        super().reset(ref, q, qd, u_prev)
        u_prev = self.dynamics.gravity(q) if u_prev is None else np.asarray(u_prev, float)
        self._ref_q = np.asarray(ref.q, float)
        self._ref_qd = np.asarray(ref.qd, float)
        self.mpc.set_reference(self._ref_q, self._ref_qd)
        self.mpc.stats = self.stats
        self.mpc.reset_diagnostics()
        self.mpc.reset_state(u_prev[self._mp])
        if self._coupling is not None:
            self._coupling.reset()
        self._tau = u_prev.copy()
        self._load_feedforward()

    def pd_torque(self, k: int, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        """The PD joints' torque of eq. 14 [N m] at step k from the full state (unclipped)."""
        uff = self._uff
        return uff[k if k < uff.shape[0] else -1] - self._Kq @ q - self._Kqd @ qd

    def compute(self, k: int, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        tau = np.empty(self._n)
        if self._coupling is None:
            tau[self._mp] = self.mpc.step(k, q, qd)
        else:
            known = self._coupling.predict(k, q, qd, self.pd_torque, self.mpc.planned_inputs())
            tau[self._mp] = self.mpc.step(k, q, qd, known)
        tau[self._pd] = self.pd_torque(k, q, qd)
        self._tau = tau
        return tau

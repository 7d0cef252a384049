"""Where the MPC's model is linearised: once, at the measured state, or along the plan.

``MpcParams.linearisation`` chooses the M and b = N + G + F of the prediction model
(:mod:`~irp6_mj.controllers.mpc.model`):

* ``"initial"`` (the paper's): once, at q0 = 0, qd0 = 0; the model never changes.
* ``"current"``: at the measured state of every step, held over the horizon.
* ``"predicted"`` (successive linearisation, the paper's refs. 13-14): along the state
  trajectory the previous step's plan predicted, so the model varies over the horizon.
  Step 0 uses the measured state; step i >= 1 the previous plan's prediction of step
  k + i (for the first step of a run, the measured state throughout). The terms are
  evaluated at ``linearisation_points`` evenly spaced steps of the horizon and held
  until the next one (``Np`` points: every step).

Joints outside the MPC (the hybrid's CTC-PD joints) enter the linearisation state at
their measured values at step 0 and at their desired trajectory beyond it.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from irp6_mj.config import LINEARISATIONS
from irp6_mj.dynamics import MujocoDynamics

__all__ = ["LINEARISATIONS", "HorizonModel", "Linearisation", "point_steps"]


class HorizonModel(NamedTuple):
    """The prediction model of one step, for the controlled joints.

    Attributes:
        M: inertia block of each horizon step [kg m^2], (Np, n, n).
        Minv: its inverse, (Np, n, n).
        bias: N + G + F of each horizon step [N m], (Np, n).
    """

    M: np.ndarray
    Minv: np.ndarray
    bias: np.ndarray


def point_steps(Np: int, points: int) -> np.ndarray:
    """Horizon steps where the terms are evaluated: ``points`` evenly spaced from 0."""
    return np.unique((np.arange(points) * Np) // points)


class Linearisation:
    """Evaluates the prediction model of one mode for the joints ``joints``.

    Args:
        dynamics: the dynamics-terms function (the controller's model).
        joints: controlled joints (0-based), (n,).
        Np: prediction horizon [steps].
        mode: one of :data:`LINEARISATIONS`.
        points: evaluation points on the horizon (``"predicted"`` only).
    """

    def __init__(self, dynamics: MujocoDynamics, joints: np.ndarray, Np: int, mode: str, points: int) -> None:
        self.dynamics, self.joints, self.Np, self.mode = dynamics, np.asarray(joints), Np, mode
        nv = dynamics.model.nv
        ix = np.ix_(self.joints, self.joints)
        M0, b0 = dynamics.mass_and_bias(np.zeros(nv), np.zeros(nv))
        self._ix = ix
        self.initial = self._hold(M0[ix], b0[self.joints])
        steps = point_steps(Np, points) if mode == "predicted" else np.array([0])
        self.steps = steps
        # Horizon step i uses point repeat[i] (the last evaluation point at or before i).
        self._repeat = np.searchsorted(steps, np.arange(Np), side="right") - 1

    def _hold(self, M: np.ndarray, b: np.ndarray) -> HorizonModel:
        Np = self.Np
        Minv = np.linalg.inv(M)
        return HorizonModel(np.broadcast_to(M, (Np, *M.shape)), np.broadcast_to(Minv, (Np, *M.shape)),
                            np.broadcast_to(b, (Np, b.size)))  # fmt: skip

    def at(self, states: np.ndarray | None) -> HorizonModel:
        """The model from full states (6-vectors [q; qd]) at the evaluation points.

        Args:
            states: (len(steps), 2, nv) for ``"predicted"``, (1, 2, nv) for ``"current"``
                (ignored for ``"initial"``).
        """
        if self.mode == "initial":
            return self.initial
        J, ix = self.joints, self._ix
        Ms, bs = [], []
        for q, qd in states:
            M, b = self.dynamics.mass_and_bias(q, qd)
            Ms.append(M[ix])
            bs.append(b[J])
        if len(Ms) == 1:
            return self._hold(Ms[0], bs[0])
        M = np.stack(Ms)[self._repeat]
        Minv = np.linalg.inv(np.stack(Ms))[self._repeat]
        return HorizonModel(M, Minv, np.stack(bs)[self._repeat])

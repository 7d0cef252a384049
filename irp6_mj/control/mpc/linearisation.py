"""Where the MPC's model is linearised: once, at the measured state, or along the plan.

``MpcParams.linearisation`` chooses the M and b = N + G + F of the prediction model
(:mod:`~irp6_mj.control.mpc.model`):

* ``"initial"`` (the paper's): once, at q0 = 0, qd0 = 0; the model never changes.
* ``"current"``: at the measured state of every step, held over the horizon.
* ``"predicted"`` (successive linearisation, the paper's refs. 13-14): along the state
  trajectory the previous step's plan predicted, so the model varies over the horizon.
  Step 0 uses the measured state; step i >= 1 the previous plan's prediction of step
  k + i (for the first step of a run, the measured state throughout). The terms are
  evaluated at ``linearisation_points`` evenly spaced steps of the horizon and held
  until the next one (``Np`` points: every step).

Joints outside the MPC (the hybrid's CTC-PD joints) enter the linearisation state at
their measured values at step 0 and at their desired trajectory beyond it, or, where the
step is given a :class:`~irp6_mj.control.mpc.model.KnownTorque` with states (the
hybrid's predicted coupling, :mod:`~irp6_mj.control.coupling`), at that prediction.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from irp6_mj.control.params import LINEARISATIONS
from irp6_mj.model.dynamics import MujocoDynamics

__all__ = ["LINEARISATIONS", "HorizonModel", "Linearisation", "point_steps"]


class HorizonModel(NamedTuple):
    """The prediction model of one step, for the controlled joints: constant on segments
    of the horizon (one segment for ``"initial"`` and ``"current"``).

    Attributes:
        starts: first horizon step of each segment, (S,).
        M_s: inertia block of each segment [kg m^2], (S, n, n).
        Minv_s: its inverse, (S, n, n).
        bias_s: N + G + F of each segment [N m], (S, n).
        Np: prediction horizon [steps].
    """

    starts: np.ndarray
    M_s: np.ndarray
    Minv_s: np.ndarray
    bias_s: np.ndarray
    Np: int

    @property
    def segment_of_step(self) -> np.ndarray:
        """Segment index of each horizon step, (Np,)."""
        return np.searchsorted(self.starts, np.arange(self.Np), side="right") - 1

    @property
    def M(self) -> np.ndarray:
        """Inertia block of each horizon step, (Np, n, n)."""
        return self.M_s[self.segment_of_step]

    @property
    def Minv(self) -> np.ndarray:
        """Inverse inertia of each horizon step, (Np, n, n)."""
        return self.Minv_s[self.segment_of_step]

    @property
    def bias(self) -> np.ndarray:
        """N + G + F of each horizon step, (Np, n)."""
        return self.bias_s[self.segment_of_step]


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
        self._ix = np.ix_(self.joints, self.joints)
        self._every_joint = bool(np.array_equal(self.joints, np.arange(nv)))  # the joints 0..nv-1, in order
        M0, b0 = dynamics.mass_and_bias(np.zeros(nv), np.zeros(nv))
        self.steps = point_steps(Np, points) if mode == "predicted" else np.array([0])
        """First horizon step of each segment (the evaluation points)."""
        self.initial = self._model([M0[self._ix]], [b0[self.joints]], np.array([0]))
        if mode != "initial":  # compiled on first use; the fixed model never needs it
            from irp6_mj.control.mpc.kernels import spd_inverse

            self._spd_inverse = spd_inverse

    def _model(self, Ms: list[np.ndarray], bs: list[np.ndarray], starts: np.ndarray) -> HorizonModel:
        M_s = np.stack(Ms)
        return HorizonModel(starts=starts, M_s=M_s, Minv_s=np.linalg.inv(M_s), bias_s=np.stack(bs), Np=self.Np)

    def along(self, q: np.ndarray, qd: np.ndarray, planned: np.ndarray | None,
              others: np.ndarray | None = None) -> HorizonModel:  # fmt: skip
        """The model of a step (module docstring): at the measured state ``q``, ``qd`` [rad,
        rad/s] (nv,) at step 0 and the last plan's prediction beyond it.

        Args:
            planned: the last step's plan at this step's evaluation points: its states
                [q; qd] of the controlled joints at this step's k + ``steps``, (len(steps),
                2, n) (row 0, step k itself, is not read: the measured state); None on a
                run's first step (the measured state throughout).
            others: the states of every joint at the evaluation points (len(steps), 2, nv),
                read for the joints the MPC does not drive (None: those held at the measured
                state).
        """
        if self.mode == "initial":
            return self.initial
        if planned is None:
            states = np.empty((self.steps.size, 2, q.size))
            states[:] = q, qd
        else:
            if self._every_joint:  # the plan's states are the whole state: one copy
                states = np.array(planned)
            else:
                states = np.empty((self.steps.size, 2, q.size))
                states[:] = (q, qd) if others is None else others  # None: the others held at the measured state
                states[:, :, self.joints] = planned
            states[0, 0], states[0, 1] = q, qd  # steps[0] = 0: the measured state
        return self.at(states)

    def at(self, states: np.ndarray | None) -> HorizonModel:
        """The model from full states (six joints, [q; qd]) at the evaluation points.

        Args:
            states: (len(steps), 2, nv) for ``"predicted"``, (1, 2, nv) for ``"current"``
                (ignored for ``"initial"``).
        """
        if self.mode == "initial":
            return self.initial
        J, ix = self.joints, self._ix
        S, nv = len(states), states.shape[2]
        into = self.dynamics.mass_and_bias_into
        if self._every_joint:  # every joint, in order: MuJoCo writes straight into the segments' blocks
            M_s = np.empty((S, nv, nv))
            bias_s = np.empty((S, nv))
            for i in range(S):
                into(states[i, 0], states[i, 1], M_s[i], bias_s[i])
        else:
            M_full, b_full = np.empty((S, nv, nv)), np.empty((S, nv))
            for i in range(S):
                into(states[i, 0], states[i, 1], M_full[i], b_full[i])
            M_s = M_full[:, ix[0], ix[1]]
            bias_s = b_full[:, J]
        Minv_s = np.empty_like(M_s)
        if not self._spd_inverse(M_s, Minv_s):  # an inertia that is not positive definite
            Minv_s = np.linalg.inv(M_s)
        return HorizonModel(starts=self.steps, M_s=M_s, Minv_s=Minv_s, bias_s=bias_s, Np=self.Np)

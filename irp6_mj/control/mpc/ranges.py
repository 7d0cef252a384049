"""The controlled joints' ranges (Table 1) as the MPC reads them outside its QP: the
projection onto them (the reference the cost tracks by default, docs/reading-the-paper.md,
Reading 24) and which joints have entered them since a run began (the joints the
least-violation stage may grant ``MpcParams.violation_tol``)."""

from __future__ import annotations

import numpy as np


class JointRanges:
    """The ranges [q_min, q_max] [rad] of the controlled joints, (n,) each, and which of
    them have not been inside since :meth:`restart` (:attr:`pending`)."""

    def __init__(self, q_min: np.ndarray, q_max: np.ndarray) -> None:
        self.q_min, self.q_max = np.array(q_min, dtype=float), np.array(q_max, dtype=float)
        self.pending = np.ones(self.q_min.size, dtype=bool)
        """The joints not inside their range at any step since :meth:`restart`, (n,) bool."""
        self._any = True  # some entry is pending (the per-step check stops once none is)

    def project(self, q: np.ndarray) -> np.ndarray:
        """``q`` [rad], (..., n), projected onto the ranges (a new array).

        .. math:: P(q) = \\min(\\max(q, q_{min}), q_{max})
        """
        return np.minimum(np.maximum(q, self.q_min), self.q_max)  # np.clip's values, a third of its time

    def outside(self, q: np.ndarray) -> np.ndarray:
        """Which joints of ``q`` [rad], (n,), lie outside their range (the bounds inside), (n,) bool."""
        return (q > self.q_max) | (q < self.q_min)

    def restart(self) -> None:
        """A new run: no joint has been inside its range yet."""
        self.pending[:] = True
        self._any = True

    def note(self, q: np.ndarray) -> None:
        """The joints' positions ``q`` [rad], (n,), at a step: a joint inside its range has
        entered it."""
        if self._any:
            self.pending &= self.outside(q)
            self._any = bool(self.pending.any())

    def take_from(self, old: JointRanges, joints: np.ndarray, old_joints: np.ndarray) -> None:
        """Carry over ``old``'s record joint by joint (``joints``, ``old_joints``: the arm's
        joint numbers of this record's and ``old``'s entries); a joint ``old`` did not
        control keeps its own."""
        for i, j in enumerate(joints):
            hit = np.flatnonzero(old_joints == j)
            if hit.size:
                self.pending[i] = old.pending[hit[0]]
        self._any = bool(self.pending.any())

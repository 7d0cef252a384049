"""The terms of the MPC problem (eq. 12), each its part of the QP of
:mod:`~irp6_mj.control.mpc.problem` (whose docstring gives the form and the variables).

* :class:`Tracking`: sum_p ||q_ref(k+p) - y(k+p)||^2_psi,
  H = 2 Theta_S' Psi Theta_S, F = 2 Theta_S' Psi (Y_free - Q_ref);
* :class:`IncrementCost`: sum_l ||du(k+l)||^2_lambda, H = 2 diag(lambda tau_max^2);
* :class:`IncrementBounds`: -du_max <= du <= du_max (the simple bounds on z, first);
* :class:`InputBounds` (eq. 5): -1 <= u(k-1) / tau_max + J z <= 1, J the lower
  block-triangular ones;
* :class:`OutputBounds` (Table 1): q_min <= y_free + Theta_S z <= q_max, soft or hard
  (:mod:`~irp6_mj.control.mpc.soft_limits` says how soft rows give way), with the
  slack cost of the soft form (:class:`SlackCost`).

"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import lru_cache

import numpy as np

from irp6_mj.control.mpc.problem import MpcProblem, Part, Prediction, Rows


@lru_cache(maxsize=64)
def _tile_index(n: int, reps: int) -> np.ndarray:
    """Indices that repeat (n,) ``reps`` times: ``x[_tile_index(n, r)] == np.tile(x, r)``."""
    out = np.tile(np.arange(n), reps)
    out.flags.writeable = False
    return out


@lru_cache(maxsize=64)
def _constant(size: int, value: float) -> np.ndarray:
    """``np.full(size, value)``, read-only and shared."""
    out = np.full(size, value)
    out.flags.writeable = False
    return out


def _per_step(w: np.ndarray, Np: int) -> np.ndarray:
    """Weights (n,) or (Np, n) as one per output row (nY,)."""
    w = np.asarray(w, float)
    return w[_tile_index(w.size, Np)] if w.ndim == 1 else w.reshape(-1)


@dataclass(frozen=True)
class Tracking:
    """Eq. 12, first sum: psi (n,) or (Np, n) [1/rad^2] on y - q_ref."""

    psi: np.ndarray
    reads = ("ThS", "y_free", "q_ref")
    _w: dict = field(default_factory=dict, init=False, repr=False, compare=False)
    """psi as one weight per output row and twice it, by Np (the term is immutable: nothing
    invalidates it)."""

    def _weights(self, Np: int) -> tuple[np.ndarray, np.ndarray]:
        """psi per output row, (nY, 1), and twice it (read-only)."""
        w = self._w.get(Np)
        if w is None:
            w1 = _per_step(self.psi, Np)[:, None]
            w = self._w[Np] = (w1, 2.0 * w1)
            for a in w:
                a.flags.writeable = False
        return w

    def part(self, pred: Prediction) -> Part:
        w, w2 = self._weights(pred.Np)
        if pred.gram is not None and self.psi.ndim == 1:
            # 2 psi in place of 2 (...): a factor 2 is exact in floating point, one product less
            return Part(H=pred.gram(self._psi2), F=pred.ThS.T @ (w2 * (pred.y_free - pred.q_ref)))
        F = pred.ThS.T @ (w * (pred.y_free - pred.q_ref))
        F *= 2.0
        H = pred.ThS.T @ (w * pred.ThS)
        return Part(H=H + H.T, F=F)  # 2 Theta_S' Psi Theta_S, symmetric to the last bit

    def __post_init__(self) -> None:
        psi = np.asarray(self.psi, float)
        object.__setattr__(self, "psi", psi)
        object.__setattr__(self, "_psi2", 2.0 * psi)


@dataclass(frozen=True)
class IncrementCost:
    """Eq. 12, second sum: lambda (n,) [1/(N m)^2] on du = tau_max z."""

    lam: np.ndarray
    reads = ()

    def part(self, pred: Prediction) -> Part:
        return Part(H=np.diag(2.0 * np.tile(np.asarray(self.lam, float) * pred.tau_max**2, pred.Nu)))


@dataclass(frozen=True)
class IncrementBounds:
    """|du| <= du_max [N m] (n,): the simple bounds |z| <= du_max / tau_max (a torque-rate
    limit times Ts is one)."""

    du_max: np.ndarray
    reads = ()

    def part(self, pred: Prediction) -> Part:
        nU = pred.n * pred.Nu
        dz = np.tile(np.asarray(self.du_max, float) / pred.tau_max, pred.Nu)
        return Part(rows=Rows("increments", np.eye(nU), np.zeros((nU, pred.m)), -dz, dz))


@lru_cache(maxsize=64)
def input_sum_matrix(n: int, Nu: int) -> np.ndarray:
    """J of eq. 12: u(k+l) - u(k-1) = (J dU)_l, lower block-triangular identities, (nU, nU)
    (read-only)."""
    out = np.kron(np.tril(np.ones((Nu, Nu))), np.eye(n))
    out.flags.writeable = False
    return out


@dataclass(frozen=True)
class InputBounds:
    """Eq. 5: |u(k+l)| <= tau_max, as -1 <= u(k-1) / tau_max + J z <= 1."""

    reads = ("u_prev",)
    _shape: dict = field(default_factory=dict, init=False, repr=False, compare=False)
    """What depends only on (n, Nu): the tiling, J and the bounds (read-only)."""

    def part(self, pred: Prediction) -> Part:
        n, Nu = pred.n, pred.Nu
        c = self._shape.get((n, Nu))
        if c is None:
            c = self._shape[(n, Nu)] = (_tile_index(n, Nu), input_sum_matrix(n, Nu), _constant(n * Nu, -1.0),
                                        _constant(n * Nu, 1.0))  # fmt: skip
        E = (pred.u_prev / pred.tau_max[:, None])[c[0]]
        return Part(rows=Rows("inputs", c[1], E, c[2], c[3]))


@dataclass(frozen=True)
class OutputBounds:
    """Table 1: q_min <= y(k+p) <= q_max [rad] (n,), p = 1..Np."""

    q_min: np.ndarray
    q_max: np.ndarray
    soft: bool = True
    reads = ("ThS", "y_free")
    _lohi: dict = field(default_factory=dict, init=False, repr=False, compare=False)
    """The bounds per output row, by Np (read-only; the term is immutable)."""

    def part(self, pred: Prediction) -> Part:
        lohi = self._lohi.get(pred.Np)
        if lohi is None:
            idx = _tile_index(pred.n, pred.Np)
            lohi = self._lohi[pred.Np] = tuple(np.asarray(b, float)[idx] for b in (self.q_min, self.q_max))
            for b in lohi:
                b.flags.writeable = False
        return Part(rows=Rows("outputs", pred.ThS, pred.y_free, lohi[0], lohi[1], self.soft))


@dataclass(frozen=True)
class SlackCost:
    """The cost of a soft row's slack s >= 0 (one per joint, its largest violation over
    the horizon): ``penalty`` sum(s) [1/rad] + ``quadratic`` ||s||^2 [1/rad^2]. It adds
    nothing to the hard QP; :mod:`~irp6_mj.control.mpc.soft_limits` reads it."""

    penalty: float
    quadratic: float
    reads = ()

    def part(self, pred: Prediction) -> Part:
        return Part()


def default_problem(*, psi: np.ndarray, lam: np.ndarray, du_max: np.ndarray, q_min: np.ndarray, q_max: np.ndarray,
                    slack_penalty: float, slack_quadratic: float, soft: bool = True) -> MpcProblem:  # fmt: skip
    """The problem of eq. 12 (``MpcParams.problem`` gives its values): its six terms."""
    return MpcProblem((Tracking(np.asarray(psi, float)), IncrementCost(np.asarray(lam, float)),
                       IncrementBounds(np.asarray(du_max, float)), InputBounds(),
                       OutputBounds(np.asarray(q_min, float), np.asarray(q_max, float), soft),
                       SlackCost(float(slack_penalty), float(slack_quadratic))))  # fmt: skip

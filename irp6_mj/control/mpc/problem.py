"""The MPC problem of eq. 10-13, defined once: small terms that each add to one QP.

Decision variables (eq. 10): the input increments of the n controlled joints over the
control horizon, scaled by the torque limits, z = dU / tau_max (nU = n Nu, ordered
(l, joint)), du = 0 from step k+Nu on. Every step solves the parametric QP

.. math::

    \\min_z \\tfrac12 z^T H z + (F \\theta + c)^T z
    \\quad \\text{s.t.} \\quad lo \\le G z + E \\theta \\le hi,

that is G z <= h + W theta with the rows stacked both ways (:meth:`ParametricQp.one_sided`).
theta (m,) is the step's data; the terms never see it, only the linear maps from theta
to what they read (:class:`Prediction`): the free response y_free (eq. 13, u held at
u(k-1)), the reference trajectory q_ref and the previous input u(k-1). With Theta_S =
Theta diag(tau_max) the increment response, the predicted outputs are
Y = y_free + Theta_S z. The terms (eq. 12):

* :class:`Tracking`: sum_p ||q_ref(k+p) - y(k+p)||^2_psi,
  H = 2 Theta_S' Psi Theta_S, F = 2 Theta_S' Psi (Y_free - Q_ref);
* :class:`IncrementCost`: sum_l ||du(k+l)||^2_lambda, H = 2 diag(lambda tau_max^2);
* :class:`IncrementBounds`: -du_max <= du <= du_max (the simple bounds on z, first);
* :class:`InputBounds` (eq. 5): -1 <= u(k-1) / tau_max + J z <= 1, J the lower
  block-triangular ones;
* :class:`OutputBounds` (Table 1): q_min <= y_free + Theta_S z <= q_max, soft or hard
  (:mod:`~irp6_mj.control.mpc.soft_limits` says how soft rows give way), with the
  slack cost of the soft form (:class:`SlackCost`).

:class:`MpcProblem` sums the terms. The fixed-model engine precomputes from its
:class:`ParametricQp` with theta the engine's state vector; the time-varying engine asks
it for each step's model, with theta = [1] (the data already evaluated).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field, replace
from functools import lru_cache
from typing import NamedTuple, Protocol

import numpy as np

from irp6_mj.control.mpc.condensed import CondensedQp


class Prediction(NamedTuple):
    """What the terms read about one step's horizon (eq. 13), linear in theta (m,).

    Attributes:
        ThS: increment response Theta diag(tau_max) [rad], (nY, nU), nY = n Np.
        y_free: free response y(k+1..k+Np) per unit of theta [rad], (nY, m).
        q_ref: reference trajectory per unit of theta [rad], (nY, m).
        u_prev: the input u(k-1) per unit of theta [N m], (n, m).
        tau_max: torque limits (eq. 5) [N m], (n,).
        Np, Nu: the horizons [steps].
        gram: optional fast ThS' diag(w) ThS for weights w (n,) equal over the horizon
            (the time-varying engine's structure); None: the dense product.
    """

    ThS: np.ndarray
    y_free: np.ndarray
    q_ref: np.ndarray
    u_prev: np.ndarray
    tau_max: np.ndarray
    Np: int
    Nu: int
    gram: Callable[[np.ndarray], np.ndarray] | None = None

    @property
    def n(self) -> int:
        return self.tau_max.size

    @property
    def m(self) -> int:
        return self.y_free.shape[1]

    @classmethod
    def evaluated(cls, ThS: np.ndarray, y_free: np.ndarray, q_ref: np.ndarray, u_prev: np.ndarray,
                  tau_max: np.ndarray, Np: int, Nu: int, gram=None) -> Prediction:  # fmt: skip
        """One step's data already evaluated (theta = [1])."""
        nY = ThS.shape[0]
        return cls(ThS, np.reshape(y_free, (nY, 1)), np.reshape(q_ref, (nY, 1)), np.reshape(u_prev, (-1, 1)),
                   np.asarray(tau_max, float), Np, Nu, gram)  # fmt: skip


def linear_map(fn: Callable[[np.ndarray], np.ndarray], m: int) -> np.ndarray:
    """The matrix (len(fn(x)), m) of a linear function ``fn`` of x (m,): its columns fn(e_i).

    The fixed-model engine takes its maps from theta to the free response and the
    reference trajectory this way from the functions the time-varying engine calls, so
    each is written once."""
    if np.any(np.asarray(fn(np.zeros(m))) != 0.0):
        raise ValueError("linear_map needs a linear function (f(0) = 0)")
    return np.column_stack([np.ravel(fn(e)) for e in np.eye(m)])


class Rows(NamedTuple):
    """Constraint rows ``lo <= G z + E theta <= hi`` (+-inf: no bound).

    Attributes:
        name: what the rows bound (``"increments"``, ``"inputs"``, ``"outputs"``).
        G: (r, nU). E: (r, m). lo, hi: (r,).
        soft: the rows may give way when no plan keeps them (the output limits).
    """

    name: str
    G: np.ndarray
    E: np.ndarray
    lo: np.ndarray
    hi: np.ndarray
    soft: bool = False


class Part(NamedTuple):
    """A term's contribution: Hessian (nU, nU), linear map F (nU, m), constant c (nU,),
    rows; None where the term adds nothing."""

    H: np.ndarray | None = None
    F: np.ndarray | None = None
    c: np.ndarray | None = None
    rows: Rows | None = None


class Term(Protocol):
    """A cost or constraint of the problem: its :class:`Part` for a prediction.

    ``reads`` names the fields of :class:`Prediction` beyond the shapes (``n``, ``Np``,
    ``Nu``, ``m``, ``tau_max``) the part depends on; a term that reads none is evaluated
    once per shape (:meth:`MpcProblem.parametric`)."""

    reads: tuple[str, ...]

    def part(self, pred: Prediction) -> Part: ...


@lru_cache(maxsize=64)
def _tile_index(n: int, reps: int) -> np.ndarray:
    """Indices that repeat (n,) ``reps`` times: ``x[_tile_index(n, r)] == np.tile(x, r)``."""
    out = np.tile(np.arange(n), reps)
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

    def part(self, pred: Prediction) -> Part:
        psi = np.asarray(self.psi, float)
        w = _per_step(psi, pred.Np)
        F = pred.ThS.T @ (w[:, None] * (pred.y_free - pred.q_ref))
        F *= 2.0
        if pred.gram is not None and psi.ndim == 1:
            H = pred.gram(psi)
            H *= 2.0
        else:
            H = pred.ThS.T @ (w[:, None] * pred.ThS)
            H = H + H.T  # 2 Theta_S' Psi Theta_S, symmetric to the last bit
        return Part(H=H, F=F)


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

    def part(self, pred: Prediction) -> Part:
        n, Nu = pred.n, pred.Nu
        E = (pred.u_prev / pred.tau_max[:, None])[_tile_index(n, Nu)]
        one = np.ones(n * Nu)
        return Part(rows=Rows("inputs", input_sum_matrix(n, Nu), E, -one, one))


@dataclass(frozen=True)
class OutputBounds:
    """Table 1: q_min <= y(k+p) <= q_max [rad] (n,), p = 1..Np."""

    q_min: np.ndarray
    q_max: np.ndarray
    soft: bool = True
    reads = ("ThS", "y_free")

    def part(self, pred: Prediction) -> Part:
        idx = _tile_index(pred.n, pred.Np)
        lo, hi = np.asarray(self.q_min, float)[idx], np.asarray(self.q_max, float)[idx]
        return Part(rows=Rows("outputs", pred.ThS, pred.y_free, lo, hi, self.soft))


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


ROW_ORDER = ("increments", "inputs", "outputs")
"""The constraint rows every engine expects, in this order (the increments first: the
simple bounds on z)."""


class ParametricQp(NamedTuple):
    """``min 0.5 z'Hz + (F theta + c)'z  s.t.  lo <= G z + E theta <= hi``.

    ``rows`` holds the row blocks of :data:`ROW_ORDER`: increments (nU, G = I), inputs
    (nU), outputs (nY); ``G``, ``E``, ``lo``, ``hi`` stack them.
    """

    H: np.ndarray
    F: np.ndarray
    c: np.ndarray
    rows: tuple[Rows, ...]
    lo: np.ndarray
    hi: np.ndarray
    n: int
    Np: int
    Nu: int

    @property
    def G(self) -> np.ndarray:
        return np.vstack([r.G for r in self.rows])

    @property
    def E(self) -> np.ndarray:
        return np.vstack([r.E for r in self.rows])

    def linear(self, theta: np.ndarray | None = None) -> np.ndarray:
        """f = F theta + c (theta default [1])."""
        return self.F[:, 0] + self.c if theta is None else self.F @ theta + self.c

    def bounds(self, theta: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """lower, upper on [z; A z] at theta: lo - E theta, hi - E theta."""
        Et = np.concatenate([r.E[:, 0] if theta is None else r.E @ theta for r in self.rows])
        return self.lo - Et, self.hi - Et

    def at(self, theta: np.ndarray | None = None) -> CondensedQp:
        """The QP of one step's data theta (default [1]: the data already evaluated)."""
        lower, upper = self.bounds(theta)
        return CondensedQp(H=self.H, f=self.linear(theta), A=np.vstack([r.G for r in self.rows[1:]]), lower=lower,
                           upper=upper, n=self.n, Np=self.Np, Nu=self.Nu)  # fmt: skip

    def one_sided(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(G', h, W) of ``G' z <= h + W theta``: the finite sides of every row."""
        G, E, lo, hi = self.G, self.E, self.lo, self.hi
        up, dn = np.isfinite(hi), np.isfinite(lo)
        return np.vstack([G[up], -G[dn]]), np.concatenate([hi[up], -lo[dn]]), np.vstack([-E[up], E[dn]])


class _Static(NamedTuple):
    """The summed parts of the terms that read only the shapes, and the other terms."""

    H: np.ndarray
    F: np.ndarray
    c: np.ndarray
    rows: dict
    dynamic: tuple


def _plus(a: np.ndarray, b: np.ndarray | None) -> np.ndarray:
    return a if b is None else a + b


def _check_rows(rows: dict, r: Rows) -> None:
    if r.name in rows or r.name not in ROW_ORDER:
        raise ValueError(f"constraint rows must be one each of {ROW_ORDER}, got {r.name!r} again")


@dataclass(frozen=True)
class MpcProblem:
    """The MPC problem: its terms, summed by :meth:`parametric`.

    Attributes:
        terms: the cost and constraint terms (:class:`Term`); constraints must be the
            three of :data:`ROW_ORDER`, each once.
    """

    terms: tuple = field(default_factory=tuple)
    _static: dict = field(default_factory=dict, init=False, repr=False, compare=False)
    """The summed parts of the terms that read nothing but the shapes, by shape: the
    problem's one cache (the problem is immutable, so nothing invalidates it)."""

    def _static_sums(self, pred: Prediction) -> _Static:
        key = (pred.Np, pred.Nu, pred.m, pred.tau_max.tobytes())
        st = self._static.get(key)
        if st is None:
            nU = pred.n * pred.Nu
            H, F, c, rows = np.zeros((nU, nU)), np.zeros((nU, pred.m)), np.zeros(nU), {}
            for t in self.terms:
                if not t.reads:
                    p = t.part(pred)
                    H, F, c = _plus(H, p.H), _plus(F, p.F), _plus(c, p.c)
                    if p.rows is not None:
                        _check_rows(rows, p.rows)
                        rows[p.rows.name] = p.rows
            for a in (H, F, c):
                a.flags.writeable = False  # shared by every step of this shape
            if len(self._static) >= 16:
                self._static.clear()
            st = self._static[key] = _Static(H, F, c, rows, tuple(t for t in self.terms if t.reads))
        return st

    def parametric(self, pred: Prediction) -> ParametricQp:
        """The sum of the terms' parts for ``pred``."""
        st = self._static_sums(pred)
        H, F, c, rows = st.H, st.F, st.c, dict(st.rows)
        for t in st.dynamic:
            p = t.part(pred)
            H, F, c = _plus(H, p.H), _plus(F, p.F), _plus(c, p.c)
            if p.rows is not None:
                _check_rows(rows, p.rows)
                rows[p.rows.name] = p.rows
        if len(rows) != len(ROW_ORDER):
            raise ValueError(f"the problem needs the constraint rows {ROW_ORDER}, got {tuple(rows)}")
        blocks = tuple(rows[k] for k in ROW_ORDER)
        return ParametricQp(H=H, F=F, c=c, rows=blocks, lo=np.concatenate([r.lo for r in blocks]),
                            hi=np.concatenate([r.hi for r in blocks]), n=pred.n, Np=pred.Np, Nu=pred.Nu)  # fmt: skip

    def qp(self, pred: Prediction) -> CondensedQp:
        """The QP of one evaluated step (theta = [1], :meth:`Prediction.evaluated`)."""
        return self.parametric(pred).at()

    def term(self, kind: type) -> object:
        """The (first) term of type ``kind``."""
        for t in self.terms:
            if isinstance(t, kind):
                return t
        raise KeyError(kind.__name__)

    def with_term(self, term: Term) -> MpcProblem:
        """This problem with ``term`` added, or in place of the term of its type."""
        kinds = [type(t) for t in self.terms]
        if type(term) in kinds:
            i = kinds.index(type(term))
            return replace(self, terms=self.terms[:i] + (term,) + self.terms[i + 1 :])
        return replace(self, terms=(*self.terms, term))

    @property
    def soft_outputs(self) -> bool:
        return bool(self.term(OutputBounds).soft)

    @property
    def slack(self) -> SlackCost:
        return self.term(SlackCost)


def default_problem(*, psi: np.ndarray, lam: np.ndarray, du_max: np.ndarray, q_min: np.ndarray, q_max: np.ndarray,
                    slack_penalty: float, slack_quadratic: float, soft: bool = True) -> MpcProblem:  # fmt: skip
    """The problem of eq. 12 (``MpcParams.problem`` gives its values)."""
    return MpcProblem((Tracking(np.asarray(psi, float)), IncrementCost(np.asarray(lam, float)),
                       IncrementBounds(np.asarray(du_max, float)), InputBounds(),
                       OutputBounds(np.asarray(q_min, float), np.asarray(q_max, float), soft),
                       SlackCost(float(slack_penalty), float(slack_quadratic))))  # fmt: skip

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
Y = y_free + Theta_S z. The terms of eq. 12 are in :mod:`~irp6_mj.control.mpc.terms`.

:class:`MpcProblem` sums the terms. The fixed-model engine precomputes from its
:class:`ParametricQp` with theta the engine's state vector; the time-varying engine asks
it for each step's model, with theta = [1] (the data already evaluated).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field, replace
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
        """One step's data already evaluated (theta = [1]); arrays of floats."""
        nY = ThS.shape[0]
        return cls(ThS, y_free.reshape(nY, 1), q_ref.reshape(nY, 1), u_prev.reshape(-1, 1), tau_max, Np, Nu, gram)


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
        soft: the rows may give way when no plan keeps them (the output limits, by default:
            ``OutputBounds(soft=True)``), as ``MpcParams.soft_limits`` says; hard rows
            (``soft=False``) that no plan keeps fail the step, its status
            :data:`~irp6_mj.control.mpc.records.HARD_INFEASIBLE`, and the MPC falls back.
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
        r = self.rows
        if theta is None:
            Et = np.concatenate((r[0].E[:, 0], r[1].E[:, 0], r[2].E[:, 0]))
        else:
            Et = np.concatenate([b.E @ theta for b in r])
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
    F_zero: bool
    c_zero: bool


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
            for a in (H, F, c, *(b for r in rows.values() for b in (r.lo, r.hi))):
                a.flags.writeable = False  # shared by every step of this shape
            if len(self._static) >= 16:
                self._static.clear()
            st = self._static[key] = _Static(H, F, c, rows, tuple(t for t in self.terms if t.reads),
                                             not F.any(), not c.any())  # fmt: skip
        return st

    def parametric(self, pred: Prediction) -> ParametricQp:
        """The sum of the terms' parts for ``pred``."""
        st = self._static_sums(pred)
        H, F, c, rows = st.H, st.F, st.c, dict(st.rows)
        F_zero, c_zero = st.F_zero, st.c_zero  # the static sums add nothing: a part's own array is the sum
        for t in st.dynamic:  # the hot path of the time-varying engine: no call beyond the terms'
            p = t.part(pred)
            if p.H is not None:
                H = H + p.H
            if p.F is not None:
                F, F_zero = (p.F if F_zero else F + p.F), False
            if p.c is not None:
                c, c_zero = (p.c if c_zero else c + p.c), False
            if p.rows is not None:
                _check_rows(rows, p.rows)
                rows[p.rows.name] = p.rows
        if len(rows) != len(ROW_ORDER):
            raise ValueError(f"the problem needs the constraint rows {ROW_ORDER}, got {tuple(rows)}")
        blocks = (rows["increments"], rows["inputs"], rows["outputs"])  # ROW_ORDER
        lo, hi = self._stacked_bounds(blocks)
        return ParametricQp(H, F, c, blocks, lo, hi, pred.n, pred.Np, pred.Nu)

    def _stacked_bounds(self, blocks: tuple[Rows, ...]) -> tuple[np.ndarray, np.ndarray]:
        """lo, hi of the row blocks stacked; the last stacking is kept while the blocks hand
        back the same read-only arrays (the terms' constant bounds), so a step whose terms'
        bounds do not change stacks nothing."""
        arrays = (blocks[0].lo, blocks[0].hi, blocks[1].lo, blocks[1].hi, blocks[2].lo, blocks[2].hi)
        key = tuple(map(id, arrays))
        last = self._static.get("bounds")
        if last is not None and last[0] == key:
            return last[2], last[3]
        lo = np.concatenate(arrays[0::2])
        hi = np.concatenate(arrays[1::2])
        if not any(b.flags.writeable for b in arrays):  # constant: keep (with the arrays, so no id is reused)
            lo.flags.writeable = hi.flags.writeable = False
            self._static["bounds"] = (key, arrays, lo, hi)
        return lo, hi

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

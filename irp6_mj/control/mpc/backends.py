"""QP backends of the linear MPC: one problem shape, set up once, solved every step.

Every backend solves

    minimise    0.5 x' H x + f' x
    subject to  lower <= [x; A x] <= upper

where ``H`` (positive definite) and ``A`` are fixed when the backend is built and only
``f``, ``lower`` and ``upper`` change between solves. The first ``len(x)`` entries of
``lower``/``upper`` are simple bounds on ``x``; the rest bound the rows of ``A``.
``+-inf`` marks a missing bound. Each solve is warm-started from the previous one.

Backends:

* :class:`DaqpBackend` (``"active-set"``): the dual active-set solver DAQP on the
  dense problem. The working set of the previous solve is kept in DAQP's workspace,
  so a step whose active set did not change costs one iteration. Terminates at an
  exact (to round-off) KKT point or reports why not.
* :class:`OsqpBackend` (``"osqp"``): OSQP 1.x (ADMM) on the same problem, with
  solution polishing. It is not the default: on the MPC's ill-conditioned QPs it often
  stops at its iteration limit (the project's reading of the paper, "Solving the QP").

Both return multipliers ``lam`` with the sign convention of the KKT conditions
``H x + f + [I; A]' lam = 0``: ``lam > 0`` where an upper bound is active, ``< 0``
where a lower bound is.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from typing import NamedTuple

import numpy as np

DAQP_EXITFLAGS = {
    1: "optimal",
    2: "soft optimal",
    -1: "primal infeasible",
    -2: "cycling detected",
    -3: "unbounded",
    -4: "iteration limit reached",
    -5: "nonconvex problem",
    -6: "initial working set overdetermined",
}
"""DAQP exit flags (``> 0`` success)."""


class QpSolution(NamedTuple):
    """Result of one solve.

    Attributes:
        x: primal solution (the solver's last iterate when ``ok`` is False).
        ok: the solver reports an optimal solution within its tolerances.
        status: the solver's status text.
        iterations: solver iterations of this solve.
        lam: multipliers of ``[x; A x]`` (KKT sign convention in the module docstring).
    """

    x: np.ndarray
    ok: bool
    status: str
    iterations: int
    lam: np.ndarray

    def residuals(self, qp) -> dict[str, float]:
        """KKT residuals of (x, lam) on ``qp`` (anything with H, f, A, lower, upper in the
        module docstring's form): :func:`kkt_residuals`."""
        return kkt_residuals(qp.H, qp.A, qp.f, qp.lower, qp.upper, self.x, self.lam)


class QpBackend(ABC):
    """A warm-started solver for one fixed (H, A) with changing f and bounds.

    Args:
        H: Hessian (n, n), symmetric positive definite.
        A: constraint rows (m, n).
        f: initial linear term (n,).
        lower, upper: initial bounds (n + m,) on ``[x; A x]``.
    """

    name: str = "qp"
    package: str = ""
    """The Python package the backend needs (:func:`available_solvers`)."""
    setup_without_data: bool = False
    """Whether a backend set up from its matrices alone (any linear term and bounds, each
    solve handing over its own) solves exactly as one set up with the first solve's data
    (:meth:`~irp6_mj.control.mpc.stages.StageSolvers.prepare`)."""

    def __init__(self, H: np.ndarray, A: np.ndarray, f: np.ndarray, lower: np.ndarray, upper: np.ndarray) -> None:
        self.n = H.shape[0]
        self.m = A.shape[0]
        if (H.shape != (self.n, self.n) or A.shape[1] != self.n or np.shape(f) != (self.n,)
                or lower.shape != (self.n + self.m,)):  # fmt: skip
            raise ValueError(f"inconsistent QP shapes H {H.shape}, A {A.shape}, f {np.shape(f)}, bounds {lower.shape}")

    @abstractmethod
    def solve(self, f: np.ndarray | None, lower: np.ndarray, upper: np.ndarray) -> QpSolution:
        """Solve with new data (arrays are read, not kept); ``f = None`` keeps f."""

    @abstractmethod
    def replace_matrices(self, H: np.ndarray, A: np.ndarray) -> None:
        """New H and A of the same shapes for the next :meth:`solve` (where the solver
        allows, its working set stays as the warm start)."""


class DaqpBackend(QpBackend):
    """Dense dual active-set solver (DAQP), workspace allocated once.

    Args:
        primal_tol: allowed primal infeasibility of the returned solution.
        iter_limit: iterations per solve before it reports failure.
    """

    name = "active-set (daqp)"
    package = "daqp"
    setup_without_data = True  # the set-up factors H and A only; a solve starts from an empty working set

    def __init__(
        self,
        H: np.ndarray,
        A: np.ndarray,
        f: np.ndarray,
        lower: np.ndarray,
        upper: np.ndarray,
        *,
        primal_tol: float = 1e-9,
        iter_limit: int = 1000,
    ) -> None:
        import daqp

        super().__init__(H, A, f, lower, upper)
        self._model = daqp.Model()
        sense = np.zeros(self.n + self.m, dtype=np.intc)
        exitflag, _ = self._model.setup(
            np.ascontiguousarray(H, dtype=float),
            np.ascontiguousarray(f, dtype=float),
            np.ascontiguousarray(A, dtype=float),
            np.ascontiguousarray(upper, dtype=float),
            np.ascontiguousarray(lower, dtype=float),
            sense,
        )
        if exitflag < 0:
            raise ValueError(f"DAQP setup failed with exit flag {exitflag} (is H positive definite?)")
        # Automatic proximal regularisation stays off: H is positive definite by construction.
        self._model.settings = {"primal_tol": primal_tol, "iter_limit": int(iter_limit), "eps_prox": 0.0}

    def replace_matrices(self, H: np.ndarray, A: np.ndarray) -> None:
        exitflag = self._model.update(H=np.ascontiguousarray(H, dtype=float), A=np.ascontiguousarray(A, dtype=float))
        if exitflag < 0:
            raise ValueError(f"DAQP update failed with exit flag {exitflag} (is H positive definite?)")

    def solve(self, f: np.ndarray | None, lower: np.ndarray, upper: np.ndarray) -> QpSolution:
        model = self._model
        if f is None:
            model.update(bupper=upper, blower=lower)
        else:
            model.update(f=f, bupper=upper, blower=lower)
        x, _, exitflag, info = model.solve()
        if exitflag == 1:
            return QpSolution(x, True, "optimal", max(int(info["iterations"]), 1), info["lam"])
        return QpSolution(
            x, False, DAQP_EXITFLAGS.get(exitflag, f"exit flag {exitflag}"), int(info["iterations"]), info["lam"]
        )


class OsqpBackend(QpBackend):
    """OSQP 1.x (ADMM), set up once, vectors updated, warm-started, with polishing.

    With ``precondition`` (default) the problem is solved in y = R x, H = R' R (Cholesky):
    the Hessian becomes the identity and the rows [I; A] become [R^-1; A R^-1]; OSQP's
    own Ruiz scaling then acts on that. Neither form converges reliably on the MPC's
    ill-conditioned QPs (REPRODUCTION.md counts the failures).

    Args:
        eps_abs, eps_rel: OSQP's termination tolerances.
        max_iter: iterations per solve before it reports failure.
        polish: polish the ADMM solution on its active set.
        precondition: solve in the Cholesky coordinates described above.
    """

    name = "osqp"
    package = "osqp"

    def __init__(
        self,
        H: np.ndarray,
        A: np.ndarray,
        f: np.ndarray,
        lower: np.ndarray,
        upper: np.ndarray,
        *,
        eps_abs: float = 1e-6,
        eps_rel: float = 1e-6,
        max_iter: int = 4000,
        polish: bool = True,
        precondition: bool = True,
    ) -> None:
        import osqp
        import scipy.sparse as sp

        super().__init__(H, A, f, lower, upper)
        self._options = {"eps_abs": eps_abs, "eps_rel": eps_rel, "max_iter": max_iter, "polish": polish,
                         "precondition": precondition}  # fmt: skip
        if precondition:
            R = np.linalg.cholesky(H).T  # H = R' R
            self._T = np.linalg.solve(R, np.eye(self.n))  # x = T y
            P = sp.eye(self.n, format="csc")
            Afull = sp.csc_matrix(np.vstack([self._T, A @ self._T]))
        else:
            self._T = None
            P = sp.csc_matrix(np.triu(H))
            Afull = sp.csc_matrix(np.vstack([np.eye(self.n), A]))
        self._f = np.array(f, dtype=float)
        self._solver = osqp.OSQP()
        self._solver.setup(
            P, self._q(self._f), Afull, np.asarray(lower, dtype=float), np.asarray(upper, dtype=float),
            eps_abs=eps_abs, eps_rel=eps_rel, max_iter=int(max_iter), polishing=polish, polish_refine_iter=10,
            warm_starting=True, verbose=False,
        )  # fmt: skip
        self._solved = osqp.SolverStatus.OSQP_SOLVED

    def replace_matrices(self, H: np.ndarray, A: np.ndarray) -> None:
        # The sparsity pattern may change: set up anew (OSQP keeps no working set).
        n, m = self.n, self.m
        self.__init__(H, A, self._f, np.full(n + m, -np.inf), np.full(n + m, np.inf), **self._options)

    def _q(self, f: np.ndarray) -> np.ndarray:
        return f if self._T is None else self._T.T @ f

    def solve(self, f: np.ndarray | None, lower: np.ndarray, upper: np.ndarray) -> QpSolution:
        s = self._solver
        if f is None:
            s.update(l=lower, u=upper)
        else:
            s.update(q=self._q(np.asarray(f, dtype=float)), l=lower, u=upper)
        res = s.solve(raise_error=False)
        info = res.info
        x = np.array(res.x) if self._T is None else self._T @ res.x
        ok = info.status_val == self._solved and bool(np.all(np.isfinite(x)))
        return QpSolution(x, ok, str(info.status), int(info.iter), np.array(res.y))


BACKENDS: dict[str, type[QpBackend]] = {"active-set": DaqpBackend, "osqp": OsqpBackend}
"""The solver registry: the backend class by :attr:`~irp6_mj.control.params.MpcParams.solver`
value (the one list of solvers; each class names the package it needs)."""


def available_solvers() -> list[str]:
    """The names of :data:`BACKENDS` whose package is installed."""
    from importlib.util import find_spec

    return [name for name, cls in BACKENDS.items() if find_spec(cls.package) is not None]


def solver_label(solver: str) -> str:
    """The backend's name as logs and tables show it (``"active-set (daqp)"``)."""
    return BACKENDS[solver].name


def backend_class(solver: str) -> type[QpBackend]:
    """The backend class named by ``MpcParams.solver``."""
    try:
        return BACKENDS[solver]
    except KeyError:
        raise ValueError(f"unknown QP solver {solver!r}; expected one of {sorted(BACKENDS)}") from None


def make_backend(solver: str, H: np.ndarray, A: np.ndarray, f: np.ndarray, lower: np.ndarray,
                 upper: np.ndarray) -> QpBackend:  # fmt: skip
    """Build the backend named by ``MpcParams.solver``."""
    return backend_class(solver)(H, A, f, lower, upper)


def kkt_residuals(
    H: np.ndarray, A: np.ndarray, f: np.ndarray, lower: np.ndarray, upper: np.ndarray, x: np.ndarray, lam: np.ndarray
) -> dict[str, float]:
    """KKT residuals of a candidate (x, lam) of the QP in the module docstring.

    Returns the max-norms of: ``stationarity`` (H x + f + [I; A]' lam), ``primal`` (bound
    violation of [x; A x]), ``dual`` (multipliers on a side without a bound) and
    ``complementarity`` (|lam| times the row's distance from the bound it acts on).
    """
    n = H.shape[0]
    Cx = np.concatenate([x, A @ x])
    CT = np.vstack([np.eye(n), A]).T
    stat = H @ x + f + CT @ lam
    primal = np.maximum(lower - Cx, 0.0) + np.maximum(Cx - upper, 0.0)
    up = np.maximum(lam, 0.0)
    lo = np.maximum(-lam, 0.0)
    fin_u, fin_l = np.isfinite(upper), np.isfinite(lower)
    # A multiplier on a side with no bound is a dual infeasibility; on a finite side it
    # must vanish unless the row is at that bound.
    dual = np.concatenate([up[~fin_u], lo[~fin_l], [0.0]])
    comp = np.concatenate([up[fin_u] * (upper[fin_u] - Cx[fin_u]), lo[fin_l] * (Cx[fin_l] - lower[fin_l]), [0.0]])
    return {
        "stationarity": float(np.max(np.abs(stat))),
        "primal": float(np.max(primal)),
        "dual": float(np.max(dual)),
        "complementarity": float(np.max(np.abs(comp))),
    }

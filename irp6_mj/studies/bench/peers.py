"""Peers on the MPC's own QPs: the hard condensed QP of every step of one fixed-model MPC
run (:func:`capture_qps`), solved in order by DAQP called directly (cold, and warm-started
through one workspace), quadprog, OSQP, Clarabel, ProxQP and PIQP (:data:`PEERS`), each
QP timed on its own (:func:`time_peers`). A peer whose package is not installed is
skipped and named (``pip install "irp6-mj[bench]"`` installs them all).

Every peer solves ``min 0.5 z'Hz + f'z  s.t.  lower <= [z; A z] <= upper`` as given; the
warm peers are set up once with the first QP (H and A are the same every step for the
fixed model) and updated with each step's f and bounds, so their times are per solve,
set-up excluded (recorded apart). Agreement with DAQP warm (max |z - z_daqp| within
:data:`AGREE_TOL`) and the count of solves each reports as failed come with the times.
"""

from __future__ import annotations

import importlib.util
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from irp6_mj.studies.bench.heap import settle_heap

MAX_ITER = 1000
"""Default iteration limit of the iterative peers (ProxQP, Clarabel), which is what an
infeasible QP costs them."""
AGREE_TOL = 1e-4
"""Largest |z - z_daqp| (scaled increments, ~1) a peer's solution may differ by and agree [-]."""
PEERS = ("daqp-cold", "daqp-warm", "quadprog", "osqp", "clarabel", "proxqp", "piqp")
"""The peers, in the order they run."""
_MODULE = {"daqp-cold": "daqp", "daqp-warm": "daqp", "quadprog": "quadprog", "osqp": "osqp", "clarabel": "clarabel",
           "proxqp": "proxsuite", "piqp": "piqp"}  # fmt: skip


def capture_qps(plant: Any, params: Any, scenario: str, steps: int | None = None) -> list[Any]:
    """The hard condensed QP (:class:`~irp6_mj.control.mpc.condensed.CondensedQp`) of every
    step of one ``mpc`` run on ``scenario`` (the engine's ``step_qp`` after each step; the
    first ``steps`` steps only, if given)."""
    from irp6_mj.studies.bench.loop import bench_loop

    loop = bench_loop("mpc", plant, params, scenario=scenario)
    ctrl = loop.controller
    qps: list[Any] = []
    compute = ctrl.compute

    def capture(k: int, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        u = compute(k, q, qd)
        qps.append(ctrl.mpc.step_qp())
        return u

    ctrl.compute = capture  # type: ignore[method-assign]  # this run only
    if steps is None:
        loop.run()
    else:
        loop.step(steps)
    return qps


def _rows(qp: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """[I; A], lower, upper of ``qp``."""
    return np.vstack([np.eye(qp.H.shape[0]), qp.A]), qp.lower, qp.upper


Solver = Callable[[Any], tuple[np.ndarray | None, bool]]


def make_solver(peer: str, first: Any, max_iter: int = MAX_ITER) -> Solver:
    """A solver of one peer: QP -> (z or None, ok); the warm ones set up on ``first``."""
    C, lo0, up0 = _rows(first)
    n = first.H.shape[0]
    if peer == "daqp-cold":
        import daqp

        Cn = np.ascontiguousarray(first.A)
        sense = np.zeros(lo0.size, dtype=np.intc)

        def solve(qp: Any) -> tuple[np.ndarray | None, bool]:
            x, _, flag, _ = daqp.solve(qp.H, qp.f, Cn, qp.upper, qp.lower, sense.copy())
            return x, flag == 1

        return solve
    if peer == "daqp-warm":
        import daqp

        model = daqp.Model()
        model.setup(np.ascontiguousarray(first.H), first.f.copy(), np.ascontiguousarray(first.A), up0.copy(),
                    lo0.copy(), np.zeros(lo0.size, dtype=np.intc))  # fmt: skip

        def solve(qp: Any) -> tuple[np.ndarray | None, bool]:
            model.update(f=qp.f, bupper=qp.upper, blower=qp.lower)
            x, _, flag, _ = model.solve()
            return x, flag == 1

        return solve
    if peer == "quadprog":
        import quadprog

        def solve(qp: Any) -> tuple[np.ndarray | None, bool]:
            up, lo = np.isfinite(qp.upper), np.isfinite(qp.lower)
            G = np.vstack([-C[up], C[lo]])  # quadprog: G' x >= b
            b = np.concatenate([-qp.upper[up], qp.lower[lo]])
            try:
                return quadprog.solve_qp(qp.H, -qp.f, G.T, b, 0)[0], True
            except ValueError:
                return None, False

        return solve
    if peer == "osqp":
        import osqp
        from scipy import sparse

        prob = osqp.OSQP()
        prob.setup(sparse.triu(sparse.csc_matrix(first.H), format="csc"), first.f, sparse.csc_matrix(C), lo0, up0,
                   verbose=False, polishing=True, warm_starting=True)  # fmt: skip

        def solve(qp: Any) -> tuple[np.ndarray | None, bool]:
            prob.update(q=qp.f, l=qp.lower, u=qp.upper)
            res = prob.solve(raise_error=False)
            return res.x, res.info.status_val == 1

        return solve
    if peer == "clarabel":
        import clarabel
        from scipy import sparse

        settings = clarabel.DefaultSettings()
        settings.verbose = False
        settings.max_iter = max_iter
        P = sparse.triu(sparse.csc_matrix(first.H), format="csc")

        def solve(qp: Any) -> tuple[np.ndarray | None, bool]:
            up, lo = np.isfinite(qp.upper), np.isfinite(qp.lower)
            G = sparse.csc_matrix(np.vstack([C[up], -C[lo]]))
            b = np.concatenate([qp.upper[up], -qp.lower[lo]])
            sol = clarabel.DefaultSolver(P, qp.f, G, b, [clarabel.NonnegativeConeT(b.size)], settings).solve()
            return np.asarray(sol.x), str(sol.status) == "Solved"

        return solve
    if peer == "proxqp":
        from proxsuite import proxqp

        model = proxqp.dense.QP(n, 0, C.shape[0])
        model.settings.max_iter = max_iter
        # Without its Ruiz preconditioner: with it, proxsuite 0.8's solve does not return on these QPs.
        model.init(first.H, first.f, None, None, C, lo0, up0, compute_preconditioner=False)

        def solve(qp: Any) -> tuple[np.ndarray | None, bool]:
            model.update(g=qp.f, l=qp.lower, u=qp.upper)
            model.solve()
            return model.results.x.copy(), model.results.info.status == proxqp.QPSolverOutput.PROXQP_SOLVED

        return solve
    if peer == "piqp":
        import piqp

        solver = piqp.DenseSolver()
        solver.settings.verbose = False
        Af = np.asfortranarray(first.A)
        solver.setup(np.asfortranarray(first.H), first.f, None, None, Af, lo0[n:], up0[n:], lo0[:n], up0[:n])

        def solve(qp: Any) -> tuple[np.ndarray | None, bool]:
            solver.update(c=qp.f, h_l=qp.lower[n:], h_u=qp.upper[n:], x_l=qp.lower[:n], x_u=qp.upper[:n])
            status = solver.solve()
            return np.asarray(solver.result.x).copy(), status == piqp.PIQP_SOLVED

        return solve
    raise ValueError(f"unknown peer {peer!r}; expected one of {', '.join(PEERS)}")


def installed_peers() -> tuple[list[str], list[str]]:
    """(the peers whose package imports, the skipped ones as ``"name (package not installed)"``)."""
    have, skipped = [], []
    for p in PEERS:
        (have if importlib.util.find_spec(_MODULE[p]) is not None else skipped).append(p)
    return have, [f"{p} ({_MODULE[p]} not installed)" for p in skipped]


def solutions(qps: list[Any]) -> dict[str, list[np.ndarray | None]]:
    """Each installed peer's solution of each of ``qps`` in order (None where it reports failure)."""
    out = {}
    for p in installed_peers()[0]:
        solve = make_solver(p, qps[0])
        out[p] = [x if ok else None for x, ok in map(solve, qps)]
    return out


def solve_pass(peer: str, qps: list[Any], budget_s: float, max_iter: int = MAX_ITER
               ) -> tuple[np.ndarray, list[np.ndarray | None], float]:  # fmt: skip
    """One pass of ``peer`` over ``qps`` in order: each solve's seconds (the pass stops once
    it has taken ``budget_s``), each solution (None where the peer reports failure) and the
    set-up's seconds."""
    clock = time.perf_counter
    t0 = clock()
    solve = make_solver(peer, qps[0], max_iter)
    setup = clock() - t0
    t: list[float] = []
    xs: list[np.ndarray | None] = []
    settle_heap()
    start = clock()
    for qp in qps:
        t0 = clock()
        x, ok = solve(qp)
        t.append(clock() - t0)
        xs.append(x if ok else None)
        if t0 - start > budget_s:
            break
    return np.array(t), xs, setup


def time_peers(qps: list[Any], repeats: int, budget_s: float, max_iter: int = MAX_ITER) -> dict[str, Any]:
    """Per peer: each solve's seconds per repeat (``times``: list of arrays), the set-up
    seconds, how many QPs it reached (a pass stops once it has taken ``budget_s``), the
    solves it reported failed and those that disagree with DAQP warm; and the skipped
    peers. Peers run round-robin, one pass (:func:`solve_pass`) over ``qps`` each per repeat."""
    have, skipped = installed_peers()
    out: dict[str, Any] = {p: {"times": [], "setup_s": [], "failed": 0, "disagree": 0, "qps": len(qps)}
                           for p in have}  # fmt: skip
    ref: list[np.ndarray | None] = [None] * len(qps)
    for _ in range(repeats):
        for p in have:
            t, xs, setup = solve_pass(p, qps, budget_s, max_iter)
            out[p]["setup_s"].append(setup)
            out[p]["times"].append(t)
            out[p]["qps"] = min(out[p]["qps"], len(t))
            out[p]["failed"] = sum(x is None for x in xs)
            if p == "daqp-warm":
                ref = xs
            out[p]["disagree"] = sum(1 for x, r in zip(xs, ref, strict=False)
                                     if x is not None and r is not None and np.max(np.abs(x - r)) > AGREE_TOL)  # fmt: skip
    return {"peers": out, "skipped": skipped}

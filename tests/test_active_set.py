"""The fixed-model engine's working-set step (control/mpc/active_set.py) on random QPs: a
plan it reports found is the QP's optimum (a cold DAQP solve), from the optimum's own
working set it takes one solve, and from a wrong set it finds the optimum or says not."""

from __future__ import annotations

import numpy as np
import pytest
from qp_cases import input_rows

from irp6_mj.control.mpc import DaqpBackend
from irp6_mj.control.mpc.active_set import WorkingSet, repair_working_set


def _qp(seed: int, nU: int = 8, m: int = 12):
    """H (SPD), rows C = [I; A] with bounds lo <= C z <= hi that a point meets, and an
    unconstrained optimum z0 that violates some of them; the work vector of the engine's layout (no input section):
    [z0 (nU); c - hi (nc); (lo - c)[perm] (nc)], perm a shuffle."""
    rng = np.random.default_rng(seed)
    B = rng.standard_normal((nU, nU))
    H = B @ B.T + nU * np.eye(nU)
    C = np.vstack([np.eye(nU), rng.standard_normal((m, nU))])
    cf = C @ rng.standard_normal(nU)  # the rows at a feasible point
    hi, lo = cf + rng.uniform(0.1, 1.5, cf.size), cf - rng.uniform(0.1, 1.5, cf.size)
    z0 = np.linalg.solve(C[:nU], cf[:nU]) + 1.5 * rng.standard_normal(nU)
    c = C @ z0
    nc = C.shape[0]
    perm = rng.permutation(nc)
    w = np.concatenate([z0, c - hi, (lo - c)[perm]])
    dw = np.vstack([np.eye(nU), C, -C[perm]])  # d w / d delta
    return H, C, z0, lo, hi, perm, w, dw


def _optimum(H, C, z0, lo, hi):
    nU = H.shape[0]
    f = -H @ z0
    sol = DaqpBackend(H, C[nU:], f, lo, hi).solve(f, lo, hi)
    assert sol.ok
    return sol


@pytest.mark.parametrize("seed", range(6))
def test_a_plan_found_is_the_optimum_and_the_optimum_s_set_takes_one_solve(seed):
    """From the empty set (rows added one at a time) any plan reported found is the cold
    solve's; from the optimum's own working set the first solve is accepted."""
    H, C, z0, lo, hi, perm, w, dw = _qp(seed)
    nU = H.shape[0]
    ref = _optimum(H, C, z0, lo, hi)
    ws = WorkingSet(H, C, dw, nU, perm, 1e-9, 1e-10, changes=2 * nU)
    ws.clear(valid=True)
    its = ws.plan(w)
    if its > 0:
        np.testing.assert_allclose(ws.buf[:nU], ref.x, atol=1e-8)
        np.testing.assert_allclose(ws.multipliers(), ref.lam, atol=1e-7)
    ws.keep(ref.lam)
    assert ws.plan(w) == 1
    np.testing.assert_allclose(ws.buf[:nU], ref.x, atol=1e-8)
    assert ws.buf[nU:].max() <= 1e-9  # every row holds: the excesses at the plan


@pytest.mark.parametrize("seed", range(6))
def test_a_wrong_set_is_repaired_or_refused(seed):
    """A working set with one row too many (the optimum's plus an inactive one, or another
    side) is repaired to the optimum or refused; never a plan that is not the optimum."""
    H, C, z0, lo, hi, perm, w, dw = _qp(seed)
    nU = H.shape[0]
    ref = _optimum(H, C, z0, lo, hi)
    lam = ref.lam.copy()
    inactive = np.flatnonzero(lam == 0.0)
    if inactive.size and np.count_nonzero(lam) < nU:
        lam[inactive[0]] = 1.0  # held at its upper bound, though the optimum leaves it free
    ws = WorkingSet(H, C, dw, nU, perm, 1e-9, 1e-10, changes=4)
    ws.keep(lam)
    its = ws.plan(w)
    if its > 0:
        np.testing.assert_allclose(ws.buf[:nU], ref.x, atol=1e-8)
        np.testing.assert_allclose(ws.multipliers(), ref.lam, atol=1e-7)
    else:
        assert ws.plan(w) == -1  # refused: not tried again until a plan is kept


@pytest.mark.parametrize("seed", range(6))
def test_repairing_a_working_set_on_a_built_qp_finds_the_optimum_or_says_not(seed):
    """The time-varying engine's repair (rows [z; A1 z; A2 z] of a QP built that step, H's
    factor): from the empty set or the optimum's set with a row too many it returns the
    cold solve's plan and multipliers, or -1; from the optimum's own set it takes one solve."""
    H, C, z0, lo, hi, perm, w, dw = _qp(seed)
    nU, nc = H.shape[0], C.shape[0]
    ref = _optimum(H, C, z0, lo, hi)
    L = np.linalg.cholesky(H)
    A1, A2 = input_rows(C[nU : nU + 4]), C[nU + 4 :]
    opt = np.flatnonzero(ref.lam)
    starts = [np.empty(0, np.int64), opt]
    inactive = np.flatnonzero(ref.lam == 0.0)
    if inactive.size and opt.size < nU:
        starts.append(np.append(opt, inactive[0]))
    for start in starts:
        rows, sides = np.zeros(nU, np.int64), np.zeros(nU)
        rows[: start.size] = start
        sides[: start.size] = np.where(ref.lam[start] < 0.0, -1.0, 1.0)
        iv = np.array([start.size, 2 * nU], dtype=np.int64)
        z, lam = np.empty(nU), np.empty(nU)
        its = repair_working_set(L, z0, A1, A2, lo, hi, rows, sides, iv, 1e-9, 1e-10, z, lam)
        if start is opt:
            assert its == 1
        if its > 0:
            full = np.zeros(nc)
            full[rows[: iv[0]]] = lam[: iv[0]]
            np.testing.assert_allclose(z, ref.x, atol=1e-8)
            np.testing.assert_allclose(full, ref.lam, atol=1e-7)

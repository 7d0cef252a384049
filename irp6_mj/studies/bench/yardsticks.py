"""Yardsticks of the machine, timed in the same run as the controllers: one ``mj_step`` of
the plant, one MuJoCo dynamics-terms call (``dynamics_terms_us``, timed by the bench
itself), a dense Cholesky factor and solve of the MPC Hessian's size, and matrix-vector
products of the sizes of the fixed-model MPC's step (its one product ``W xi`` that yields
the unconstrained optimum and every row's violation, and the rows ``[I; A] z`` checked
after a solve). Dividing a controller's time by a yardstick's cancels most of what
differs between machines (clock, memory, BLAS kernel)."""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

import numpy as np

from irp6_mj.studies.bench.heap import settle_heap


def _time(f: Callable[[], Any], n: int) -> np.ndarray:
    """Seconds of each of ``n`` calls of ``f``."""
    clock = time.perf_counter
    out = np.empty(n)
    settle_heap()
    for i in range(n):
        t0 = clock()
        f()
        out[i] = clock() - t0
    return out


def step_sizes(qp: Any) -> dict[str, int]:
    """Sizes of the fixed-model MPC's step from its condensed QP: ``nU`` decision variables,
    ``nc`` rows of ``[z; A z]``, and the ``W xi`` product (rows: input, z0, both sides of
    every row, disturbance; columns: xi = [q; qd; u(k-1); d - b0; qd(k-1)])."""
    nU, nc, n = int(qp.H.shape[0]), int(qp.lower.size), int(qp.n)
    return {"nU": nU, "nc": nc, "W_rows": 2 * n + nU + 2 * nc, "W_cols": 5 * n}


def time_yardsticks(plant: Any, qp: Any, n: int) -> dict[str, np.ndarray]:
    """Seconds of each of ``n`` calls of every yardstick (``mj_step``, ``cholesky_solve``,
    ``matvec_W_xi``, ``matvec_rows``), the MPC's sizes taken from its condensed ``qp``."""
    import mujoco
    from scipy.linalg import cho_factor, cho_solve

    data = mujoco.MjData(plant)
    rng = np.random.default_rng(0)
    qpos0 = rng.uniform(-1.0, 1.0, (64, plant.nq))
    state = {"i": 0}

    def mj_step() -> None:
        i = state["i"] = state["i"] + 1
        if i % 64 == 0:  # back to a known state now and then: the arm falls under gravity
            data.qpos[:] = qpos0[(i // 64) % 64]
            data.qvel[:] = 0.0
        mujoco.mj_step(plant, data)

    sz = step_sizes(qp)
    H = np.ascontiguousarray(qp.H)
    b = rng.standard_normal(sz["nU"])
    W = rng.standard_normal((sz["W_rows"], sz["W_cols"]))
    xi, w = rng.standard_normal(sz["W_cols"]), np.empty(sz["W_rows"])
    C = np.ascontiguousarray(np.vstack([np.eye(sz["nU"]), qp.A]))
    c = np.empty(C.shape[0])
    tests: dict[str, Callable[[], Any]] = {
        "mj_step": mj_step,
        "cholesky_solve": lambda: cho_solve(cho_factor(H, lower=True, check_finite=False), b, check_finite=False),
        "matvec_W_xi": lambda: np.dot(W, xi, out=w),
        "matvec_rows": lambda: np.dot(C, b, out=c),
    }
    for f in tests.values():
        _time(f, 50)  # warm-up
    return {k: _time(f, n) for k, f in tests.items()}

"""Compiled prediction of the segmented horizon (:class:`~irp6_mj.control.mpc.model.SegmentedHorizon`)
for the varying-model engine (:mod:`~irp6_mj.control.mpc.varying`).

Each step of a model that changes along the horizon needs the increment response Theta_S
(:func:`scaled_theta`), the tracking Hessian from the segments' structure
(:func:`segmented_gram`), the free response (:func:`free_response`; with Theta_S in one call,
:func:`step_responses`) and the states the plan predicts (:func:`predicted_states`;
:func:`predicted_states_at` at the next step's linearisation points only). Written as loops
and compiled by numba they run without the per-call cost of numpy; ``tests/test_kernels.py``
checks each against numpy at random inputs. Shapes: ``T`` (S, n, n) = M_s^-1 diag(tau_max),
``Wq``, ``Wv`` (S, Np, Nu) the segments' position and velocity weights, ``z`` (nU,) ordered
(l, joint). numba compiles each kernel on first use and caches the machine code beside this
file (``cache=True``); with ``NUMBA_DISABLE_JIT=1`` they run as Python.
"""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True)
def segmented_gram(T: np.ndarray, psi: np.ndarray, G4: np.ndarray, H: np.ndarray) -> None:
    """Theta_S' diag(Psi) Theta_S (nU, nU) into ``H`` for Theta_S = sum_s W_s kron T_s and
    Psi = psi (n,) at every step: block (l, m) = sum_{s,t} G4[l, m, s, t] T_s' diag(psi) T_t,
    G4 (Nu, Nu, S, S) = W_s' W_t."""
    S, n = T.shape[0], T.shape[1]
    Nu = G4.shape[0]
    nn = n * n
    B = np.zeros((S, S, nn))  # T_s' Psi T_t, each block flat (i, j) -> i n + j
    for s in range(S):
        for t in range(S):
            for r in range(n):
                for i in range(n):
                    a = T[s, r, i] * psi[r]
                    for j in range(n):
                        B[s, t, i * n + j] += a * T[t, r, j]
    blk = np.empty(nn)
    for l in range(Nu):
        for m in range(l, Nu):
            blk[:] = 0.0
            for s in range(S):
                for t in range(S):
                    g = G4[l, m, s, t]
                    for ij in range(nn):
                        blk[ij] += g * B[s, t, ij]
            for i in range(n):
                for j in range(n):
                    H[l * n + i, m * n + j] = blk[i * n + j]
                    H[m * n + j, l * n + i] = blk[i * n + j]


@njit(cache=True)
def _increments_through(T: np.ndarray, z: np.ndarray, Nu: int) -> np.ndarray:
    """Z T_s' of every segment, (S, Nu, n)."""
    S, n = T.shape[0], T.shape[1]
    V = np.empty((S, Nu, n))
    for s in range(S):
        for l in range(Nu):
            for j in range(n):
                acc = 0.0
                for i in range(n):
                    acc += z[l * n + i] * T[s, j, i]
                V[s, l, j] = acc
    return V


@njit(cache=True)
def _weighted_sums(V: np.ndarray, Wq: np.ndarray, Wv: np.ndarray, q_free: np.ndarray, qd_free: np.ndarray,
                   rows: np.ndarray, out: np.ndarray) -> None:  # fmt: skip
    """For each horizon step p = rows[i]: out[i, 0] = q_free[p] + sum_{s, l} Wq[s, p, l] V[s, l]
    and out[i, 1] the same with Wv and qd_free, each sum from 0 over the nonzero weights in
    (s, l) order."""
    S, Nu, n = V.shape[0], V.shape[1], V.shape[2]
    yq, yv = np.empty(n), np.empty(n)
    for i in range(rows.size):
        p = rows[i]
        for j in range(n):
            yq[j] = 0.0
            yv[j] = 0.0
        for s in range(S):
            for l in range(Nu):
                wq, wv = Wq[s, p, l], Wv[s, p, l]
                if wq != 0.0:  # segment s lies after step p, or l > p
                    for j in range(n):
                        yq[j] += wq * V[s, l, j]
                if wv != 0.0:
                    for j in range(n):
                        yv[j] += wv * V[s, l, j]
        for j in range(n):
            out[i, 0, j] = q_free[p, j] + yq[j]
            out[i, 1, j] = qd_free[p, j] + yv[j]


@njit(cache=True)
def free_response(
    q0: np.ndarray,
    qd0: np.ndarray,
    Minv_s: np.ndarray,
    w: np.ndarray,
    Vq: np.ndarray,
    Vv: np.ndarray,
    Ts: float,
    q: np.ndarray,
    qd: np.ndarray,
) -> None:
    """The free response of :meth:`~irp6_mj.control.mpc.model.SegmentedHorizon.free`:
    a_s = M_s^-1 w_s, q_p = q0 + p Ts qd0 + sum_s Vq[p, s] a_s, qd_p = qd0 + sum_s Vv[p, s] a_s
    (p = 1 .. Np), into ``q``, ``qd`` (Np, n)."""
    S, n = Minv_s.shape[0], Minv_s.shape[1]
    Np = Vq.shape[0]
    a = np.empty((S, n))
    for s in range(S):
        for i in range(n):
            acc = 0.0
            for j in range(n):
                acc += Minv_s[s, i, j] * w[s, j]
            a[s, i] = acc
    for p in range(Np):
        for i in range(n):
            aq = q0[i] + (p + 1) * Ts * qd0[i]
            av = qd0[i]
            for s in range(S):
                aq += Vq[p, s] * a[s, i]
                av += Vv[p, s] * a[s, i]
            q[p, i] = aq
            qd[p, i] = av


@njit(cache=True)
def predicted_states(
    T: np.ndarray,
    Wq: np.ndarray,
    Wv: np.ndarray,
    z: np.ndarray,
    q_free: np.ndarray,
    qd_free: np.ndarray,
    out: np.ndarray,
) -> None:
    """The states the plan ``z`` predicts at k+1 .. k+Np into ``out`` (Np, 2, n):
    [q_free + sum_s Wq_s Z T_s'; qd_free + sum_s Wv_s Z T_s']."""
    predicted_states_at(T, Wq, Wv, z, q_free, qd_free, np.arange(Wq.shape[1]), out)


@njit(cache=True)
def predicted_states_at(
    T: np.ndarray,
    Wq: np.ndarray,
    Wv: np.ndarray,
    z: np.ndarray,
    q_free: np.ndarray,
    qd_free: np.ndarray,
    rows: np.ndarray,
    out: np.ndarray,
) -> None:
    """:func:`predicted_states` at the horizon rows ``rows`` (int64) only, into ``out``
    (rows.size, 2, n): out[i] is row rows[i] of the whole prediction, to the bit."""
    _weighted_sums(_increments_through(T, z, Wq.shape[2]), Wq, Wv, q_free, qd_free, rows, out)


@njit(cache=True)
def scaled_theta(T: np.ndarray, Wq: np.ndarray, out: np.ndarray) -> None:
    """Theta diag(tau_max) (Np n, Nu n) into ``out``: block (p, l) = sum_s Wq[s, p, l] T_s
    (summed from 0 in s order over the nonzero weights)."""
    S, n = T.shape[0], T.shape[1]
    Np, Nu = Wq.shape[1], Wq.shape[2]
    nn = n * n
    Tf = np.empty((S, nn))  # each segment's block flat, (j, i) -> j n + i (T of any layout)
    for s in range(S):
        for j in range(n):
            for i in range(n):
                Tf[s, j * n + i] = T[s, j, i]
    blk = np.empty(nn)  # the block's sum so far
    for p in range(Np):
        for l in range(Nu):
            started = False  # 0 + the first term: the same bits as 0 += it
            for s in range(S):
                w = Wq[s, p, l]
                if w != 0.0 and started:
                    for ij in range(nn):
                        blk[ij] += w * Tf[s, ij]
                elif w != 0.0:
                    for ij in range(nn):
                        blk[ij] = 0.0 + w * Tf[s, ij]
                    started = True
            if not started:
                blk[:] = 0.0
            r0, c0 = p * n, l * n
            for j in range(n):
                for i in range(n):
                    out[r0 + j, c0 + i] = blk[j * n + i]


@njit(cache=True)
def step_responses(
    q0: np.ndarray,
    qd0: np.ndarray,
    Minv_s: np.ndarray,
    u_prev: np.ndarray,
    bias_s: np.ndarray,
    d: np.ndarray,
    tau_max: np.ndarray,
    Vq: np.ndarray,
    Vv: np.ndarray,
    Wq: np.ndarray,
    Ts: float,
    q: np.ndarray,
    qd: np.ndarray,
    T: np.ndarray,
    ThS: np.ndarray,
    theta: bool,
) -> None:
    """One step's responses in one call: the net torque with u held at u(k-1),
    w_s = (u(k-1) - b_s) + d, its :func:`free_response` into ``q``, ``qd`` (Np, n);
    T_s = M_s^-1 diag(tau_max) into ``T`` (S, n, n); and, if ``theta``, :func:`scaled_theta`
    into ``ThS``. The same operations, in the same order, as each on its own."""
    S, n = Minv_s.shape[0], Minv_s.shape[1]
    w = np.empty((S, n))
    for s in range(S):
        for j in range(n):
            w[s, j] = (u_prev[j] - bias_s[s, j]) + d[j]
    free_response(q0, qd0, Minv_s, w, Vq, Vv, Ts, q, qd)
    for s in range(S):
        for i in range(n):
            for j in range(n):
                T[s, i, j] = Minv_s[s, i, j] * tau_max[j]
    if theta:
        scaled_theta(T, Wq, ThS)

"""Written-out references for the MPC tests: the prediction of eq. 8-9, 13 in its general
forms (the package keeps only the segmented horizon the engines run), the condensed QP
of eq. 10-12 built by hand, each independent of the package's code, a recorder of
what an engine's steps saw, to rebuild their QPs by hand, and a case whose steps reach the
least-violation stages at a slack cost of our choosing, checked against cold solves, and a
term of one's own that makes the Hessian indefinite.

Not a test module: the MPC's test modules import it.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from irp6_mj.control.mpc import reference_trajectory


def zoh(M: np.ndarray, Ts: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact ZOH discretisation of x = [q; qd], dx/dt = [[0, I], [0, 0]] x + [0; M^-1] u.

    Args:
        M: inertia block [kg m^2], (n, n).
        Ts: control period [s].

    Returns:
        Ad (2n, 2n) and Bd (2n, n).
    """
    n = M.shape[0]
    Minv = np.linalg.inv(M)
    Ad = np.block([[np.eye(n), Ts * np.eye(n)], [np.zeros((n, n)), np.eye(n)]])
    Bd = np.vstack([0.5 * Ts**2 * Minv, Ts * Minv])
    return Ad, Bd


def prediction_matrices(Ad: np.ndarray, Bd: np.ndarray, Np: int, Nu: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Time-invariant condensed prediction y(k+1..k+Np) = Phi x(k) + Gam u_c + Theta dU.

    ``u_c`` is a torque held over the whole horizon (the previous input plus the
    constant terms); du(k+l) is held from step k+l on (eq. 10-11).

    Args:
        Ad, Bd: the discrete model, (2n, 2n) and (2n, n).
        Np: prediction horizon [steps].
        Nu: control horizon [steps].

    Returns:
        Phi (n Np, 2n), Gam (n Np, n), Theta (n Np, n Nu).
    """
    n = Bd.shape[1]
    C = np.hstack([np.eye(n), np.zeros((n, n))])
    CA = [C]
    for _ in range(Np):
        CA.append(CA[-1] @ Ad)
    # Gsum[m] = sum_{j < m} C Ad^j Bd: the output response m steps after a step input.
    Gsum = [np.zeros((n, n))]
    for j in range(Np):
        Gsum.append(Gsum[-1] + CA[j] @ Bd)
    Phi = np.vstack(CA[1:])
    Gam = np.vstack(Gsum[1:])
    Theta = np.zeros((n * Np, n * Nu))
    for p in range(1, Np + 1):
        for l in range(min(p, Nu)):
            Theta[(p - 1) * n : p * n, l * n : (l + 1) * n] = Gsum[p - l]
    return Phi, Gam, Theta


class Rollout(NamedTuple):
    """States predicted over a horizon.

    Attributes:
        q: positions at steps 1..Np [rad], (Np, n).
        qd: velocities at steps 1..Np [rad/s], (Np, n).
    """

    q: np.ndarray
    qd: np.ndarray


def rollout(q0: np.ndarray, qd0: np.ndarray, Minv: np.ndarray, torque: np.ndarray, Ts: float) -> Rollout:
    """Exact ZOH response of the time-varying double integrator.

    Args:
        q0, qd0: state at step 0, (n,).
        Minv: inverse inertia of each step, (Np, n, n).
        torque: net torque w_i held over step i (input - bias + disturbance), (Np, n).
        Ts: control period [s].
    """
    a = np.einsum("pij,pj->pi", Minv, torque)  # (Np, n) accelerations
    Np = a.shape[0]
    p = np.arange(1, Np + 1)[:, None]
    S0 = np.cumsum(a, axis=0)  # sum_{i<p} a_i, rows p = 1..Np
    S1 = np.cumsum(np.arange(Np)[:, None] * a, axis=0)  # sum_{i<p} i a_i
    qd = qd0 + Ts * S0
    q = q0 + (p * Ts) * qd0 + Ts**2 * ((p - 0.5) * S0 - S1)
    return Rollout(q=q, qd=qd)


def increment_response(Minv: np.ndarray, Ts: float, Nu: int) -> np.ndarray:
    """Theta of the time-varying model: response of y(k+1..k+Np) to dU (eq. 13).

    Block (p, l) = Ts^2 sum_{i=l}^{p-1} (p - i - 1/2) M_i^{-1} for l < min(p, Nu), else 0.

    Args:
        Minv: inverse inertia of each step, (Np, n, n).
        Ts: control period [s].
        Nu: control horizon [steps].

    Returns:
        Theta (n Np, n Nu).
    """
    Np, n, _ = Minv.shape
    zero = np.zeros((1, n, n))
    S0 = np.concatenate([zero, np.cumsum(Minv, axis=0)])  # S0[m] = sum_{i<m} M_i^-1
    S1 = np.concatenate([zero, np.cumsum(np.arange(Np)[:, None, None] * Minv, axis=0)])
    p = np.arange(1, Np + 1)[:, None]  # (Np, 1)
    l = np.arange(Nu)[None, :]  # (1, Nu)
    lc = np.minimum(l, p)  # blocks with l >= p are zero: S[p] - S[p] = 0
    blocks = (p - 0.5)[..., None, None] * (S0[p] - S0[lc]) - (S1[p] - S1[lc])  # (Np, Nu, n, n)
    return (Ts**2 * blocks).transpose(0, 2, 1, 3).reshape(Np * n, Nu * n)


def condensed_qp_by_hand(Theta, y_free, q_ref, u_prev, *, psi, lam, tau_max, du_max, q_min, q_max):
    """(H, f, A, lower, upper) of eq. 10-12 in z = dU / tau_max, rows [z; inputs; outputs],
    written out from the paper's cost and constraints."""
    n = len(u_prev)
    nY, nU = Theta.shape
    Np, Nu = nY // n, nU // n
    S = np.diag(np.tile(tau_max, Nu))
    Psi = np.diag(np.tile(psi, Np))
    Lam = np.diag(np.tile(lam, Nu))
    ThS = Theta @ S
    H = 2.0 * (ThS.T @ Psi @ ThS + S @ Lam @ S)
    f = 2.0 * ThS.T @ Psi @ (np.ravel(y_free) - np.ravel(q_ref))
    J = np.zeros((nU, nU))
    for l in range(Nu):
        for m in range(l + 1):
            J[l * n : (l + 1) * n, m * n : (m + 1) * n] = np.eye(n)
    A = np.vstack([J, ThS])
    ut = np.tile(np.asarray(u_prev) / tau_max, Nu)
    dz = np.tile(np.asarray(du_max) / tau_max, Nu)
    lower = np.concatenate([-dz, -1.0 - ut, np.tile(q_min, Np) - np.ravel(y_free)])
    upper = np.concatenate([dz, 1.0 - ut, np.tile(q_max, Np) - np.ravel(y_free)])
    return H, f, A, lower, upper


def record_steps(mpc):
    """Wrap ``mpc.step`` to record what each step saw: (k, q, qd, u_prev) before it."""
    seen, step = [], mpc.step

    def recorded(k, q, qd, known=None):
        seen.append((k, np.array(q), np.array(qd), mpc.u_prev))
        return step(k, q, qd, known)

    mpc.step = recorded
    return seen


def step_qp_by_hand(mpc, seen):
    """The QP of the step ``seen`` (:func:`record_steps`) from the engine's public state
    after it (its model, its disturbance estimate, its reference), by eq. 8-12 written out."""
    k, q, qd, u_prev = seen
    J, model = mpc.joints, mpc.last_model
    Minv = model.Minv  # per horizon step
    free = free_response_by_hand(mpc, seen)
    start = q[J]  # the filter's start: the measured position, projected onto Table 1 by default
    if mpc.params.problem.reference == "clipped":
        start = np.minimum(np.maximum(start, mpc.q_min), mpc.q_max)
    q_ref = reference_trajectory(mpc.desired_window(k), start, mpc.alpha)
    return condensed_qp_by_hand(increment_response(Minv, mpc.Ts, mpc.Nu), free.q, q_ref, u_prev, psi=mpc.psi,
                                lam=mpc.lam, tau_max=mpc.tau_max, du_max=mpc.du_max, q_min=mpc.q_min,
                                q_max=mpc.q_max)  # fmt: skip


def free_response_by_hand(mpc, seen) -> Rollout:
    """The free response of the step ``seen`` (u held at u(k-1)) from the engine's public
    state after it, by the rollout written out above."""
    _, q, qd, u_prev = seen
    J, model = mpc.joints, mpc.last_model
    return rollout(q[J], qd[J], model.Minv, u_prev - model.bias + mpc.d, mpc.Ts)


SLACK_COST = {"penalty": 3e5, "quadratic": 1e8, "tolerance": 1e-3}
"""MpcParams' slack_penalty, slack_quadratic and violation_tol away from their defaults,
where the stage-2 slack of :func:`moving_out` lies strictly inside its bounds."""


def moving_out(dyn, mode: str, cost: dict[str, float], Ts: float = 0.01):
    """Joints 4-5 under an MPC (``linearisation = mode``), joint 4 1 mrad above its range
    and moving out at 0.3 rad/s, faster than it can stop (hard and relaxed QPs
    infeasible), q_d beyond it tracked at psi 1e5, with ``cost``'s slack_penalty,
    slack_quadratic and violation_tol: the engine and [q, qd, tau] at step 0."""
    from irp6_mj.control.mpc import build_mpc
    from irp6_mj.control.params import MpcParams
    from irp6_mj.model.params import PAPER

    J = [3, 4]
    p = MpcParams(Np=8, Nu=3, psi=(1e5, 1e3), lam=(1e-4, 1e-4), T_ref=0.0, linearisation=mode, reference="desired",
                  slack_penalty=cost["penalty"], slack_quadratic=cost["quadratic"],
                  violation_tol=cost["tolerance"])  # fmt: skip
    mpc = build_mpc(dyn, Ts, p.validated(tuple(J), "mpc"), J)
    q, qd = np.zeros(6), np.zeros(6)
    q[3], qd[3] = PAPER.q_max[3] + 1e-3, 0.3
    goal = q.copy()
    goal[3] = PAPER.q_max[3] + 0.5
    mpc.set_reference(np.tile(goal, (20, 1)))
    tau = dyn.gravity(q)
    mpc.reset_state(tau[J])
    return mpc, [q, qd, tau]


def check_steps_at_slack_cost(dyn, mpc, state, steps: int = 3, Ts: float = 0.01) -> list[str]:
    """Step the case of :func:`moving_out` (built with :data:`SLACK_COST`): every step is the
    cold solve (``solve_exact``) of its own QP at that slack cost and tolerance, the
    relaxation and the joints granted the tolerance as the engine reports them; at a
    least-violation step the slack is the cold one's, the tolerance goes to joint 4 alone
    (outside since the start), and each of the three at its default (1e5, 1e3, 1e-5) moves
    the slack by more than 1e-4 (the step is not blind to any). The plant is the arm under
    the held torque (exact hold of the acceleration). Returns each step's stage."""
    from irp6_mj.control.mpc import solve_exact
    from irp6_mj.control.params import MpcParams

    q, qd, tau = state
    defaults = {"penalty": MpcParams.slack_penalty, "quadratic": MpcParams.slack_quadratic,
                "tolerance": MpcParams.violation_tol}  # fmt: skip
    stages = []
    for k in range(steps):
        tau[mpc.joints] = mpc.step(k, q, qd)
        qp, sol = mpc.step_qp(), mpc.last_solution
        cold = {"relax": mpc.last_relaxation, "granted": mpc.tolerance_joints}
        ref = solve_exact(qp, **SLACK_COST, **cold)
        assert sol.ok and ref.ok and sol.stage == ref.stage, k
        stages.append(sol.stage)
        np.testing.assert_allclose(sol.z, ref.z, atol=1e-7, rtol=0, err_msg=f"step {k}")
        if sol.stage == "least violation":
            assert mpc.tolerance_joints.tolist() == [True, False]
            np.testing.assert_allclose(sol.slack, ref.slack, atol=1e-8, rtol=0, err_msg=f"step {k}")
            for name, value in defaults.items():
                other = solve_exact(qp, **{**SLACK_COST, name: value}, **cold)
                assert np.abs(other.slack - ref.slack).max() > 1e-4, (k, name)
        M, b = dyn.mass_and_bias(q, qd)
        qdd = np.linalg.solve(M, tau - b)
        q, qd = q + Ts * qd + 0.5 * Ts**2 * qdd, qd + Ts * qdd
    return stages


def working_set_kkt(qp, rows: np.ndarray, sides: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The equality-constrained optimum on ``rows`` at their sides' bounds (KKT system): (z, mu)."""
    nU = qp.H.shape[0]
    C = np.vstack([np.eye(nU), qp.A])[rows]
    b = np.where(sides > 0, qp.upper[rows], qp.lower[rows])
    m = rows.size
    K = np.block([[qp.H, C.T], [C, np.zeros((m, m))]])
    x = np.linalg.solve(K, np.concatenate([-qp.f, b]))
    return x[:nU], x[nU:]


class ConcaveTerm:
    """A term of one's own that adds -c I to the Hessian (indefinite for c large enough)."""

    reads = ()

    def __init__(self, c: float) -> None:
        self.c = c

    def part(self, pred):
        from irp6_mj.control.mpc import Part

        return Part(H=-self.c * np.eye(pred.n * pred.Nu))

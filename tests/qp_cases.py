"""Small condensed QPs the MPC's solver tests share (tests/test_soft_limits.py,
tests/test_mpc_stages.py, tests/test_mpc_slack_qps.py), and the input rows as the engines
hand them to the compiled kernels (tests/test_kernels.py, tests/test_active_set.py)."""

from __future__ import annotations

import numpy as np

from irp6_mj.control.mpc.condensed import CondensedQp


def one_joint(h: float, f: float, z: tuple[float, float], u: tuple[float, float], y_max: float) -> CondensedQp:
    """n = Np = Nu = 1, A = [1; 1]: min 0.5 h z^2 + f z over z in ``z``, the input row z in
    ``u``, the output row -10 <= z <= ``y_max``."""
    return CondensedQp(H=np.array([[h]]), f=np.array([f]), A=np.array([[1.0], [1.0]]),
                       lower=np.array([z[0], u[0], -10.0]), upper=np.array([z[1], u[1], y_max]),
                       n=1, Np=1, Nu=1)  # fmt: skip


def feasible() -> CondensedQp:
    """min z^2 - 4 z, |z| <= 2, z <= 1: z = 1 on the output bound, its multiplier
    -(H z + f) = 2, every other row inactive."""
    return one_joint(2.0, -4.0, (-2.0, 2.0), (-2.0, 2.0), 1.0)


def two_joints() -> CondensedQp:
    """n = 2, Np = 2, Nu = 1, arbitrary numbers (diag H = (2, 6), mean 4)."""
    rng = np.random.default_rng(11)
    H = np.array([[2.0, 0.5], [0.5, 6.0]])
    A = rng.standard_normal((2 + 4, 2))
    lower = -1.0 - rng.random(8)
    upper = 1.0 + rng.random(8)
    return CondensedQp(H=H, f=rng.standard_normal(2), A=A, lower=lower, upper=upper, n=2, Np=2, Nu=1)


def input_rows(A1: np.ndarray) -> np.ndarray:
    """The input rows ``A1`` as the time-varying engine passes them to the kernels: a
    read-only C-contiguous copy (the problem shares them between steps). numba compiles a
    kernel once per argument type, so with a writable ``A1`` a test would compile, and
    check, a second machine code the engine never runs (and cost its worker seconds)."""
    out = np.ascontiguousarray(A1, dtype=float).copy()
    out.flags.writeable = False
    return out

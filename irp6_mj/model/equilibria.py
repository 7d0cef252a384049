"""Zero-torque equilibria of the model: G(q) = 0, with their stability (Reading 9)."""

from __future__ import annotations

import itertools
from typing import NamedTuple

import numpy as np
from scipy.optimize import least_squares

from irp6_mj.model.params import NJ, PAPER, RobotParameters
from irp6_mj.model.rne import AnalyticDynamics


class Equilibrium(NamedTuple):
    """One equilibrium family.

    Attributes:
        q: a representative pose [rad], wrapped to (-pi, pi]; free joints are 0.
        free: joints (0-based) whose value does not matter (G independent of them).
        stable: whether the potential has a minimum there (dG/dq positive semi-definite).
    """

    q: np.ndarray
    free: tuple[int, ...]
    stable: bool


def _wrap(q: np.ndarray) -> np.ndarray:
    w = (q + np.pi) % (2 * np.pi) - np.pi
    w[np.isclose(w, -np.pi, atol=1e-9)] = np.pi
    return w


def zero_torque_equilibria(params: RobotParameters = PAPER, grid: int = 4, seed: int = 0) -> list[Equilibrium]:
    """Solve G(q) = 0 from a grid of starts and classify each solution.

    A joint is *free* when G does not change with it anywhere (checked at random poses).
    """
    dyn = AnalyticDynamics(params)
    zeros = np.zeros(NJ)
    rng = np.random.default_rng(seed)

    def G(q: np.ndarray) -> np.ndarray:
        return dyn.rne(q, zeros, zeros)

    def dG(q: np.ndarray, h: float = 1e-6) -> np.ndarray:
        J = np.zeros((NJ, NJ))
        for j in range(NJ):
            e = np.zeros(NJ)
            e[j] = h
            J[:, j] = (G(q + e) - G(q - e)) / (2 * h)
        return J

    probes = rng.uniform(-np.pi, np.pi, (8, NJ))
    free = tuple(j for j in range(NJ) if max(np.max(np.abs(dG(p)[:, j])) for p in probes) < 1e-8)
    active = [j for j in range(NJ) if j not in free]
    starts = np.linspace(-np.pi, np.pi, grid, endpoint=False) + np.pi / (2 * grid)
    found: list[Equilibrium] = []
    for combo in itertools.product(starts, repeat=len(active)):
        x0 = np.array(combo)

        def residual(x: np.ndarray) -> np.ndarray:
            q = zeros.copy()
            q[active] = x
            return G(q)[active]

        sol = least_squares(residual, x0, xtol=1e-14, ftol=1e-14, gtol=1e-14)
        if np.max(np.abs(sol.fun)) > 1e-8:
            continue
        q = zeros.copy()
        q[active] = sol.x
        q = _wrap(q)
        if any(np.max(np.abs(_wrap(q - e.q))) < 1e-6 for e in found):
            continue
        H = dG(q)[np.ix_(active, active)]  # Hessian of the potential over the active joints
        stable = bool(np.min(np.linalg.eigvalsh(0.5 * (H + H.T))) > -1e-6)
        found.append(Equilibrium(q=q, free=free, stable=stable))
    found.sort(key=lambda e: (not e.stable, tuple(np.round(e.q, 6))))
    return found

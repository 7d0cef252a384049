"""Analytic dynamics: recursive Newton-Euler for modified (Craig) DH, in numpy.

This is independent of MuJoCo: it is built from :class:`irp6_mj.model.params.RobotParameters`
(the paper's tables restated), not from the MJCF file. Reflected rotor inertia and
friction are added as the Corke toolbox does: ``Jm eta^2 qdd`` on each joint and viscous
friction ``B eta^2 qd`` (Coulomb friction is not modelled, Reading 6).

Frames follow Reading 1: frame i = Rx(alpha_{i-1}) Tx(a_{i-1}) Rz(theta_i) Tz(d_i); the
base frame has z up and gravity pulls along -z.
"""

from __future__ import annotations

import numpy as np

from irp6_mj.model.params import GRAVITY, NJ, PAPER, RobotParameters
from irp6_mj.model.terms import DynamicsTerms
from irp6_mj.validation import check_vector

_Z = np.array([0.0, 0.0, 1.0])


def _rot_x(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def _rot_z(t: float) -> np.ndarray:
    c, s = np.cos(t), np.sin(t)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


class AnalyticDynamics:
    """Rigid-body dynamics of the arm from its parameter table.

    Args:
        params: the robot's parameter table (default: this project's reading of the paper).
        gravity: magnitude of gravity [m/s^2].
    """

    def __init__(self, params: RobotParameters = PAPER, gravity: float = GRAVITY) -> None:
        self.params = params
        self.gravity = gravity
        p = params
        # Frame origins p_i in frame i-1 and the fixed twist rotations Rx(alpha_{i-1}).
        self._p = np.stack(
            [np.array([p.a[i], -p.d[i] * np.sin(p.alpha[i]), p.d[i] * np.cos(p.alpha[i])]) for i in range(NJ)]
        )  # (6, 3)
        self._Rx = [_rot_x(p.alpha[i]) for i in range(NJ)]
        self._I = [np.diag(p.inertia[i]) for i in range(NJ)]  # about the mass centre, (3, 3)

    def rne(self, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray, gravity: float | None = None) -> np.ndarray:
        """Inverse dynamics of the rigid links (no rotor inertia, no friction).

        Args:
            q: joint positions [rad], (6,).
            qd: joint velocities [rad/s], (6,) or (B, 6).
            qdd: joint accelerations [rad/s^2], (6,) or (B, 6).
            gravity: gravity magnitude [m/s^2]; default the instance's.

        Returns:
            Joint torques [N m], shape of ``qdd`` broadcast with ``qd``.
        """
        g = self.gravity if gravity is None else gravity
        qd, qdd = np.broadcast_arrays(np.atleast_2d(qd), np.atleast_2d(qdd))
        batch = qd.shape[0]
        p = self.params
        R = [self._Rx[i] @ _rot_z(q[i]) for i in range(NJ)]  # ^{i-1}R_i
        w = np.zeros((batch, 3))
        wd = np.zeros((batch, 3))
        vd = np.tile(np.array([0.0, 0.0, g]), (batch, 1))  # base accelerates up = gravity
        forces, moments = [], []
        for i in range(NJ):
            Rt = R[i].T
            pi = self._p[i]
            # Linear acceleration of frame i's origin, expressed in frame i-1, then rotated.
            vd = (np.cross(wd, pi) + np.cross(w, np.cross(w, pi)) + vd) @ Rt.T
            w_prev = w @ Rt.T
            qdz = qd[:, i : i + 1] * _Z
            w = w_prev + qdz
            wd = wd @ Rt.T + np.cross(w_prev, qdz) + qdd[:, i : i + 1] * _Z
            r = p.com[i]
            vcd = np.cross(wd, r) + np.cross(w, np.cross(w, r)) + vd
            Ii = self._I[i]
            forces.append(p.mass[i] * vcd)
            moments.append(wd @ Ii.T + np.cross(w, w @ Ii.T))
        tau = np.zeros((batch, NJ))
        f = np.zeros((batch, 3))
        n = np.zeros((batch, 3))
        for i in reversed(range(NJ)):
            if i + 1 < NJ:
                Rn = R[i + 1]
                f_child = f @ Rn.T  # child force in frame i
                n = n @ Rn.T + np.cross(self._p[i + 1], f_child)
                f = f_child
            n = n + np.cross(p.com[i], forces[i]) + moments[i]
            f = f + forces[i]
            tau[:, i] = n[:, 2]
        return tau if batch > 1 else tau[0]

    def __call__(self, q: np.ndarray, qd: np.ndarray) -> DynamicsTerms:
        """M, N, G, F at joint positions ``q`` [rad] and velocities ``qd`` [rad/s]."""
        q = check_vector(q, "q", NJ)
        qd = check_vector(qd, "qd", NJ)
        zeros = np.zeros(NJ)
        M = self.rne(q, zeros, np.eye(NJ), gravity=0.0).T + np.diag(self.params.armature)  # (6, 6)
        M = 0.5 * (M + M.T)
        G = self.rne(q, zeros, zeros)
        N = self.rne(q, qd, zeros, gravity=0.0)
        F = self.params.viscous * qd
        return DynamicsTerms(M=M, N=N, G=G, F=F)

    def inverse_dynamics(self, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> np.ndarray:
        """Joint torques [N m] of eq. 1 including rotor inertia and friction."""
        return self.rne(q, qd, qdd) + self.params.armature * qdd + self.params.viscous * qd

"""Recursive Newton-Euler for any serial arm of hinge and slide joints, in numpy.

The arm is a plain record, :class:`ChainInertia` (body frames, joint axes, inertias),
extracted once from a model (:func:`irp6_mj.model.arm_check.chain_inertia`); nothing here
touches MuJoCo. The frames follow MuJoCo's convention: link i's frame is

.. math::

    T_i(q) = T_{i-1}(q)\\, F_i\\, J_i(q_i), \\qquad
    J_i = \\begin{cases} \\mathrm{Tr}(p_i)\\, \\mathrm{Rot}(a_i, q_i - q_{0,i})\\, \\mathrm{Tr}(-p_i) & \\text{hinge} \\\\
    \\mathrm{Tr}(a_i (q_i - q_{0,i})) & \\text{slide} \\end{cases}

with :math:`T_{-1}` the world, :math:`F_i` the fixed transform from link i-1 to link i at
:math:`q_0`, :math:`a_i` the axis and :math:`p_i` the anchor in link i's frame. The inverse
dynamics are the textbook two passes (Luh, Walker and Paul), in world coordinates: outward,
each link's angular velocity and acceleration and its anchor's linear acceleration (the base
accelerating against gravity); inward, the force and moment each joint transmits,

.. math::

    f_i = m_i \\ddot c_i + f_{i+1}, \\qquad
    n_i = I_i \\dot\\omega_i + \\omega_i \\times I_i \\omega_i + (c_i - A_i) \\times m_i \\ddot c_i
          + n_{i+1} + (A_{i+1} - A_i) \\times f_{i+1},

and :math:`\\tau_i = z_i \\cdot n_i` (hinge) or :math:`z_i \\cdot f_i` (slide). Then
:math:`M(q) = [\\tau(q, 0, e_j)]_j + \\mathrm{diag}(\\text{armature})` without gravity, and the
bias :math:`N + G = \\tau(q, \\dot q, 0)` is what MuJoCo calls ``qfrc_bias``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from irp6_mj.errors import ModelError
from irp6_mj.model.terms import DynamicsTerms
from irp6_mj.validation import check_vector


@dataclass(frozen=True, eq=False)
class ChainInertia:
    """A serial arm's geometry and inertia, in SI units (n joints).

    Attributes:
        kinds: ``"hinge"`` or ``"slide"`` per joint.
        parent_rot: rotation of link i's frame in link i-1's (the world for i = 0) at q0, (n, 3, 3).
        parent_pos: origin of link i's frame in link i-1's at q0 [m], (n, 3).
        axis: joint axis in link i's frame (unit), (n, 3).
        anchor: joint anchor in link i's frame [m], (n, 3).
        q0: joint position at which the frames above hold [rad or m], (n,).
        mass: mass of everything link i carries rigidly [kg], (n,).
        com: its mass centre in link i's frame [m], (n, 3).
        inertia: its inertia about the mass centre, in link i's frame [kg m^2], (n, 3, 3).
        armature: inertia added on each joint's diagonal (rotors) [kg m^2 or kg], (n,).
        damping: viscous friction per joint [N m s/rad or N s/m], (n,).
        gravity: gravity in the world frame [m/s^2], (3,).
    """

    kinds: tuple[str, ...]
    parent_rot: np.ndarray
    parent_pos: np.ndarray
    axis: np.ndarray
    anchor: np.ndarray
    q0: np.ndarray
    mass: np.ndarray
    com: np.ndarray
    inertia: np.ndarray
    armature: np.ndarray
    damping: np.ndarray
    gravity: np.ndarray

    @property
    def n(self) -> int:
        """Number of joints."""
        return len(self.kinds)

    def validated(self) -> ChainInertia:
        """The record itself, after checking shapes, finiteness and physical signs.

        Raises:
            ModelError: naming the field and what was expected.
        """
        n = self.n
        if n < 1 or any(k not in ("hinge", "slide") for k in self.kinds):
            raise ModelError(f"chain.kinds = {list(self.kinds)}; expected one or more of 'hinge', 'slide'")
        shapes = {"parent_rot": (n, 3, 3), "parent_pos": (n, 3), "axis": (n, 3), "anchor": (n, 3), "q0": (n,),
                  "mass": (n,), "com": (n, 3), "inertia": (n, 3, 3), "armature": (n,), "damping": (n,),
                  "gravity": (3,)}  # fmt: skip
        for key, shape in shapes.items():
            value = getattr(self, key)
            if np.shape(value) != shape or not np.all(np.isfinite(value)):
                raise ModelError(f"chain.{key} has shape {np.shape(value)}; expected finite values of shape {shape}")
        if np.any(self.mass < 0) or np.any(self.armature < 0):
            raise ModelError("chain.mass and chain.armature must be >= 0")
        if not np.allclose(np.linalg.norm(self.axis, axis=1), 1.0, atol=1e-12):
            raise ModelError("chain.axis must hold unit vectors")
        return self


def _rot(axis: np.ndarray, angle: float) -> np.ndarray:
    """Rotation by ``angle`` [rad] about the unit ``axis`` (Rodrigues)."""
    k = np.array([[0.0, -axis[2], axis[1]], [axis[2], 0.0, -axis[0]], [-axis[1], axis[0], 0.0]])
    return np.eye(3) + np.sin(angle) * k + (1.0 - np.cos(angle)) * (k @ k)


class ChainDynamics:
    """M, N, G, F of a serial arm from its :class:`ChainInertia`.

    Args:
        chain: the arm's record (validated here).
    """

    def __init__(self, chain: ChainInertia) -> None:
        self.chain = chain.validated()
        self.n = chain.n
        self._slide = np.array([k == "slide" for k in chain.kinds])

    def kinematics(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """World joint axes z (n, 3), anchors A (n, 3), mass centres c (n, 3), inertias
        about them (n, 3, 3) and link rotations (n, 3, 3) at joint positions ``q``."""
        c = self.chain
        R, o = np.eye(3), np.zeros(3)
        z, A, com, inertia, rots = (np.zeros((self.n, 3)), np.zeros((self.n, 3)), np.zeros((self.n, 3)),
                                    np.zeros((self.n, 3, 3)), np.zeros((self.n, 3, 3)))  # fmt: skip
        for i in range(self.n):
            o = o + R @ c.parent_pos[i]
            R = R @ c.parent_rot[i]
            dq = q[i] - c.q0[i]
            if self._slide[i]:
                o = o + R @ (c.axis[i] * dq)
            else:
                J = _rot(c.axis[i], dq)
                o = o + R @ (c.anchor[i] - J @ c.anchor[i])
                R = R @ J
            z[i], A[i], com[i] = R @ c.axis[i], o + R @ c.anchor[i], o + R @ c.com[i]
            inertia[i], rots[i] = R @ c.inertia[i] @ R.T, R
        return z, A, com, inertia, rots

    def rne(self, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray, gravity: bool = True) -> np.ndarray:
        """Joint torques [N m] (forces [N] on slide joints) of the rigid links, without
        armature and friction.

        Args:
            q: joint positions, (n,).
            qd: joint velocities, (n,) or (B, n).
            qdd: joint accelerations, (n,) or (B, n).
            gravity: include gravity.

        Returns:
            Torques of shape (n,), or (B, n) when a batch was given.
        """
        c, n = self.chain, self.n
        qd2, qdd2 = np.broadcast_arrays(np.atleast_2d(qd), np.atleast_2d(qdd))
        batch = qd2.shape[0]
        z, A, com, inertia, _ = self.kinematics(q)
        w, wd, v, a = (np.zeros((batch, 3)) for _ in range(4))
        a[:] = -c.gravity if gravity else 0.0  # the base accelerates against gravity
        point = np.zeros(3)
        forces, moments = np.zeros((n, batch, 3)), np.zeros((n, batch, 3))
        for i in range(n):
            r = A[i] - point
            v = v + np.cross(w, r)
            a = a + np.cross(wd, r) + np.cross(w, np.cross(w, r))
            rate = qd2[:, i : i + 1] * z[i]
            if self._slide[i]:
                a = a + qdd2[:, i : i + 1] * z[i] + 2.0 * np.cross(w, rate)
                v = v + rate
            else:
                wd = wd + qdd2[:, i : i + 1] * z[i] + np.cross(w, rate)
                w = w + rate
            point = A[i]
            rc = com[i] - A[i]
            acc = a + np.cross(wd, rc) + np.cross(w, np.cross(w, rc))
            forces[i] = c.mass[i] * acc
            moments[i] = wd @ inertia[i].T + np.cross(w, w @ inertia[i].T) + np.cross(rc, forces[i])
        tau = np.zeros((batch, n))
        f, m = np.zeros((batch, 3)), np.zeros((batch, 3))
        for i in reversed(range(n)):
            if i + 1 < n:
                m = m + np.cross(A[i + 1] - A[i], f)
            f = f + forces[i]
            m = m + moments[i]
            tau[:, i] = (f if self._slide[i] else m) @ z[i]
        return tau if np.ndim(qd) > 1 or np.ndim(qdd) > 1 else tau[0]

    def __call__(self, q: np.ndarray, qd: np.ndarray) -> DynamicsTerms:
        """M [kg m^2], N and G [N m] and the viscous F = damping * qd at ``q``, ``qd``."""
        q = check_vector(q, "q", self.n)
        qd = check_vector(qd, "qd", self.n)
        zeros = np.zeros(self.n)
        M = self.rne(q, zeros, np.eye(self.n), gravity=False).T + np.diag(self.chain.armature)
        return DynamicsTerms(M=0.5 * (M + M.T), N=self.rne(q, qd, zeros, gravity=False), G=self.rne(q, zeros, zeros),
                             F=self.chain.damping * qd)  # fmt: skip

    def inverse_dynamics(self, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> np.ndarray:
        """Joint torques of the whole arm: rigid links, armature and viscous friction."""
        return self.rne(q, qd, qdd) + self.chain.armature * qdd + self.chain.damping * qd

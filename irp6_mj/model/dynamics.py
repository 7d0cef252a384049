"""The terms of eq. 1, tau = M(q) qdd + N(q, qd) + G(q) + F(q, qd), read from MuJoCo.

M comes from ``mj_fullM``; N and G are split out of ``qfrc_bias`` (bias at qd = 0 is
gravity alone); F is the negated ``qfrc_passive`` (joint damping). Everything runs on a
scratch :class:`mujoco.MjData`, so a running simulation is never disturbed.
"""

from __future__ import annotations

import mujoco
import numpy as np

from irp6_mj.errors import ModelError
from irp6_mj.model.limits import ArmLimits
from irp6_mj.model.terms import DynamicsTerms
from irp6_mj.validation import check_vector


class MujocoDynamics:
    """Evaluates M, N, G, F of a compiled model at arbitrary states.

    Args:
        model: a compiled torque-driven model (the IRp-6's, or a converted arm's).
        limits: its joints' names, torque limits and ranges, which the controllers read
            from here (default :meth:`~irp6_mj.model.limits.ArmLimits.from_model`; for the
            IRp-6 that is eq. 5 and Table 1).
        validate: check every state for length and finiteness (turn off only on a hot
            path whose inputs are already checked).
    """

    def __init__(self, model: mujoco.MjModel, *, limits: ArmLimits | None = None, validate: bool = True) -> None:
        self.model = model
        self.limits = (ArmLimits.from_model(model) if limits is None else limits).validated()
        if self.limits.n != model.nv:
            raise ModelError(f"limits name {self.limits.n} joints {list(self.limits.names)}; the model has "
                             f"nv = {model.nv}; expected one entry per degree of freedom")  # fmt: skip
        self.validate = validate
        self._data = mujoco.MjData(model)
        d = self._data
        # Views of the scratch data, fetched once (each attribute access builds a new one).
        self._qpos, self._qvel, self._qfrc_passive = d.qpos, d.qvel, d.qfrc_passive
        self._shape_M = (model.nv, model.nv)
        self._nv = model.nv

    def _checked(self, q: np.ndarray, qd: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        if not self.validate:
            return q, qd
        return check_vector(q, "q", self.model.nv), check_vector(qd, "qd", self.model.nv)

    def __call__(self, q: np.ndarray, qd: np.ndarray) -> DynamicsTerms:
        """Evaluate the terms at joint positions ``q`` [rad] and velocities ``qd`` [rad/s]."""
        q, qd = self._checked(q, qd)
        m, d, qvel = self.model, self._data, self._qvel
        # Every term is written straight into a new array the caller owns (no copies).
        M = np.empty(self._shape_M)  # (6, 6)
        G = np.empty(self._nv)  # (6,) bias at qd = 0
        N = np.empty(self._nv)  # (6,) bias at qd, minus G below
        self._qpos[:] = q
        qvel[:] = 0.0
        mujoco.mj_kinematics(m, d)
        mujoco.mj_comPos(m, d)
        mujoco.mj_crb(m, d)
        mujoco.mj_fullM(m, d, M)
        mujoco.mj_comVel(m, d)
        mujoco.mj_rne(m, d, 0, G)
        qvel[:] = qd
        mujoco.mj_comVel(m, d)
        mujoco.mj_rne(m, d, 0, N)
        N -= G
        mujoco.mj_passive(m, d)
        F = np.negative(self._qfrc_passive)  # (6,)
        return DynamicsTerms(M=M, N=N, G=G, F=F)

    def mass_and_bias(self, q: np.ndarray, qd: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """M(q) [kg m^2], (6, 6), and the bias b = N + G + F at (q, qd) [N m], (6,).

        The same terms as :meth:`__call__` in fewer MuJoCo calls (one recursive
        Newton-Euler pass at qd gives N + G together), for models evaluated many times a
        step (the MPC's successive linearisation).
        """
        M = np.empty(self._shape_M)  # (6, 6)
        b = np.empty(self._nv)  # (6,)
        self.mass_and_bias_into(q, qd, M, b)
        return M, b

    def mass_and_bias_into(self, q: np.ndarray, qd: np.ndarray, M: np.ndarray, b: np.ndarray) -> None:
        """:meth:`mass_and_bias` written into ``M`` (6, 6) and ``b`` (6,), C-contiguous
        float64 arrays the caller owns (views into larger arrays included)."""
        q, qd = self._checked(q, qd)
        m, d = self.model, self._data
        self._qpos[:] = q
        self._qvel[:] = qd
        mujoco.mj_kinematics(m, d)
        mujoco.mj_comPos(m, d)
        mujoco.mj_crb(m, d)
        mujoco.mj_fullM(m, d, M)
        mujoco.mj_comVel(m, d)
        mujoco.mj_rne(m, d, 0, b)
        mujoco.mj_passive(m, d)
        b -= self._qfrc_passive

    def gravity(self, q: np.ndarray) -> np.ndarray:
        """Gravity torques G(q) [N m], (6,)."""
        return self(q, np.zeros(self.model.nv)).G

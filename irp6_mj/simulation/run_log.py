"""The record of one closed-loop run (:class:`RunLog`): one row per control step, the
final state, and the arm's limits that metrics, plots and videos read."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from irp6_mj.errors import ParameterError
from irp6_mj.model.limits import IRP6_LIMITS, ArmLimits


@dataclass
class RunLog:
    """Samples of one run, one row per control step k (state at the start of the period).

    Attributes:
        t: times [s], (K,).
        q, qd: measured joint positions [rad] and velocities [rad/s], (K, n).
        q_d, qd_d: desired positions and velocities, (K, n).
        tau_cmd: commanded torque [N m], (K, n).
        tau: applied (saturated, rate-limited) torque [N m], (K, n).
        compute_time: controller wall time per step [s], (K,).
        qp_iterations: QP solver iterations per step (0: no solve), (K,).
        q_final, qd_final: state after the last step, (n,).
        limits: the arm's joints (names, torque and rate limits, ranges); the IRp-6's by
            default. Metrics, plots and videos read them from here.
    """

    t: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    q_d: np.ndarray
    qd_d: np.ndarray
    tau_cmd: np.ndarray
    tau: np.ndarray
    compute_time: np.ndarray
    qp_iterations: np.ndarray
    q_final: np.ndarray
    qd_final: np.ndarray
    limits: ArmLimits = IRP6_LIMITS

    @property
    def duration(self) -> float:
        """Simulated time [s] the log covers: its K samples at Ts plus the final state at K Ts.

        Raises:
            ParameterError: if the log holds fewer than 2 samples (Ts is unknown).
        """
        t = np.asarray(self.t, float)
        if t.size < 2:
            raise ParameterError(f"a log needs at least 2 samples to be rendered or plotted, got {t.size}")
        Ts = float(np.median(np.diff(t)))
        return float(t[-1] + Ts)

    def sample(self, times: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Actual and desired joint positions [rad] at ``times`` [s], linearly interpolated.

        The final state ``q_final`` closes the actual trajectory at :attr:`duration`; the
        desired pose is held after its last sample. Times outside the log are clamped (a
        log that ended early, e.g. on divergence, holds its last pose).

        Args:
            times: sample times [s], (N,).

        Returns:
            ``(q, q_d)``, each of shape ``(N, n)``.
        """
        t = np.asarray(self.t, float)
        t_ext = np.append(t, self.duration)
        q_ext = np.vstack([self.q, np.asarray(self.q_final, float)[None, :]])
        times = np.asarray(times, float)
        q = np.column_stack([np.interp(times, t_ext, q_ext[:, j]) for j in range(q_ext.shape[1])])
        q_d = np.column_stack([np.interp(times, t, self.q_d[:, j]) for j in range(self.q_d.shape[1])])
        return q, q_d

    def save(self, path: str) -> None:
        """Write the log as ``.npz`` (to a temporary name, then renamed): every array, and
        the limits as ``joint_names``, ``torque_limit``, ``torque_rate_limit``, ``q_min``
        and ``q_max``."""
        from irp6_mj.io import atomic_path

        arrays = {k: v for k, v in self.__dict__.items() if k != "limits"}
        lim = self.limits
        arrays.update(joint_names=np.array(lim.names), torque_limit=lim.torque_limit, q_min=lim.q_min,
                      q_max=lim.q_max, torque_rate_limit=lim.torque_rate_limit)  # fmt: skip
        with atomic_path(path) as tmp:
            with open(tmp, "wb") as fh:
                np.savez(fh, **arrays)

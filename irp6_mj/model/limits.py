"""What the controllers, the metrics and the videos know of an arm's joints: their names,
torque limits, torque-rate limits and position ranges, one record for any arm.

:meth:`ArmLimits.from_model` reads them from a compiled torque-driven model (each joint's
motor ``ctrlrange``, and ``jnt_range``); for the IRp-6 that gives eq. 5 and Table 1
exactly (``models/irp6.xml`` carries them), and :data:`IRP6_LIMITS` is built from the
parameter record itself. A converted arm (:class:`~irp6_mj.model.arm.TorqueArm`) gives
its own through :attr:`~irp6_mj.model.arm.TorqueArm.limits`.

A joint's range is a limit for the controllers wherever the model gives one: where the
joint is ``limited`` (the plant then also has a hard stop there) or where its ``range`` is
set while ``limited="false"`` (the IRp-6's Table 1: a constraint of the controllers, not a
stop in the plant). A joint with neither has no position limit (+-inf).
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from irp6_mj.errors import ModelError
from irp6_mj.model.params import JOINT_NAMES, PAPER, RobotParameters


def frozen_array(x: object) -> np.ndarray:
    """``x`` as a new read-only float array (the arrays of the frozen arm records)."""
    a = np.array(x, dtype=float)
    a.setflags(write=False)
    return a


@dataclass(frozen=True, eq=False)
class ArmLimits:
    """The joints of an arm as its controllers see them.

    Attributes:
        names: joint names, root to tip (also the order of every per-joint vector).
        torque_limit: |tau| bound per joint [N m] (N on a slide joint), (n,), finite > 0.
        q_min, q_max: position limits [rad or m], (n,); -inf / +inf where the joint has none.
        torque_rate_limit: |d tau / dt| bound [N m/s], (n,), > 0; inf where there is none.
    """

    names: tuple[str, ...]
    torque_limit: np.ndarray
    q_min: np.ndarray
    q_max: np.ndarray
    torque_rate_limit: np.ndarray

    @property
    def n(self) -> int:
        """Number of joints."""
        return len(self.names)

    @property
    def limited(self) -> np.ndarray:
        """Per joint: whether it has a finite position range, (n,) bool."""
        return np.isfinite(self.q_min) & np.isfinite(self.q_max)

    def validated(self) -> ArmLimits:
        """A copy with read-only float arrays, after checking every field.

        Raises:
            ModelError: naming the field, its value and what was expected.
        """
        n = len(self.names)
        if n < 1 or not all(isinstance(s, str) and s for s in self.names):
            raise ModelError(f"limits.names = {self.names!r}; expected one non-empty name per joint")
        if len(set(self.names)) != n:
            raise ModelError(f"limits.names = {self.names!r} names a joint twice; expected distinct names")
        out = {}
        for key in ("torque_limit", "q_min", "q_max", "torque_rate_limit"):
            v = np.array(getattr(self, key), dtype=float)
            if v.shape != (n,):
                raise ModelError(f"limits.{key} has shape {v.shape}; expected ({n},), one per joint {list(self.names)}")
            out[key] = frozen_array(v)
        tau, rate = out["torque_limit"], out["torque_rate_limit"]
        if not (np.all(np.isfinite(tau)) and np.all(tau > 0)):
            raise ModelError(f"limits.torque_limit = {tau.tolist()}; expected finite values > 0 [N m]")
        if np.any(np.isnan(rate)) or not np.all(rate > 0):
            raise ModelError(f"limits.torque_rate_limit = {rate.tolist()}; expected values > 0 [N m/s] (inf: none)")
        lo, hi = out["q_min"], out["q_max"]
        if np.any(np.isnan(lo) | np.isnan(hi)) or not np.all(lo < hi):
            raise ModelError(f"limits.q_min = {lo.tolist()}, q_max = {hi.tolist()}; expected q_min < q_max per joint")
        return ArmLimits(names=tuple(self.names), **out)

    @classmethod
    def of_parameters(cls, params: RobotParameters, names: tuple[str, ...] | None = None) -> ArmLimits:
        """The IRp-6's limits from a parameter record: eq. 5 and Table 1, no rate limit."""
        n = len(params.torque_limit)
        return cls(
            names=names or JOINT_NAMES[:n],
            torque_limit=params.torque_limit,
            q_min=params.q_min,
            q_max=params.q_max,
            torque_rate_limit=np.full(n, np.inf),
        ).validated()

    @classmethod
    def from_model(cls, model: mujoco.MjModel) -> ArmLimits:
        """The limits of a torque-driven model (``nu = nv``, actuator d a motor of gain and
        gear 1 on dof d, each joint with one degree of freedom): the motors' ``ctrlrange``,
        and ``jnt_range`` as the module says; no rate limit (the model has none).

        Raises:
            ModelError: if the model is not one such motor per hinge or slide joint in joint
                order, or a motor has no symmetric ``ctrlrange``.
        """
        if model.nu != model.nv or model.nq != model.nv:
            raise ModelError(f"the model has nq={model.nq}, nv={model.nv}, nu={model.nu}; expected a torque-driven "
                             "arm with one motor per hinge or slide joint (irp6_mj.torque_arm converts one)")  # fmt: skip
        n = model.nv
        names, tau, lo, hi = [], np.zeros(n), np.full(n, -np.inf), np.full(n, np.inf)
        for d in range(n):
            j = int(model.dof_jntid[d])
            name = model.joint(j).name or f"joint{j}"
            names.append(name)
            acts = np.flatnonzero(
                (model.actuator_trntype == mujoco.mjtTrn.mjTRN_JOINT) & (model.actuator_trnid[:, 0] == j)
            )
            convert = "; convert the model with irp6_mj.torque_arm (irp6 ... --robot FILE)"
            if acts.size != 1:
                raise ModelError(f"joint {name!r} has {acts.size} actuators; expected one torque motor{convert}")
            a = int(acts[0])
            an = model.actuator(a).name or f"actuator{a}"
            motor = (model.actuator_gaintype[a] == mujoco.mjtGain.mjGAIN_FIXED and model.actuator_gainprm[a, 0] == 1.0
                     and model.actuator_biastype[a] == mujoco.mjtBias.mjBIAS_NONE
                     and model.actuator_dyntype[a] == mujoco.mjtDyn.mjDYN_NONE
                     and abs(float(model.actuator_gear[a, 0])) == 1.0)  # fmt: skip
            # The closed loop writes the torque of dof d into ctrl[d]: ctrl must be that torque.
            if a != d or not motor:
                raise ModelError(f"actuator {an!r} (index {a}) on joint {name!r} (dof {d}) is not a torque motor in "
                                 f"joint order (gain 1, gear 1, no bias or dynamics, index {d}){convert}")  # fmt: skip
            if not model.actuator_ctrllimited[a]:
                raise ModelError(f"actuator {an!r} has no ctrlrange; expected its torque limit -limit..limit [N m]")
            c_lo, c_hi = model.actuator_ctrlrange[a]
            if not (c_lo < 0 < c_hi) or c_lo != -c_hi:
                raise ModelError(f"actuator {model.actuator(a).name!r} ctrlrange [{c_lo:g}, {c_hi:g}]; expected "
                                 "a symmetric range -limit..limit [N m]")  # fmt: skip
            tau[d] = c_hi
            r_lo, r_hi = model.jnt_range[j]
            if model.jnt_limited[j] or r_lo < r_hi:
                lo[d], hi[d] = r_lo, r_hi
        return cls(names=tuple(names), torque_limit=tau, q_min=lo, q_max=hi,
                   torque_rate_limit=np.full(n, np.inf)).validated()  # fmt: skip


IRP6_LIMITS = ArmLimits.of_parameters(PAPER)
"""The IRp-6's joints j1..j6: eq. 5's torque limits, Table 1's ranges, no rate limit."""

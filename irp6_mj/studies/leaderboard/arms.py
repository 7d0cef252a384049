"""The arm a leaderboard runs on, and its perturbed plants.

:class:`ArmRef` names an arm in a picklable, hashable way (what ``--robot`` said and its
``[robot]`` table), so a worker process loads the same arm (:func:`arm_robot`, cached per
process); its :meth:`ArmRef.identity` goes into every run's content key: the arm's name,
source and the SHA-256 of its torque-driven model (the MJCF the converter wrote and the
joints' limits), so a record of one arm (or of an edited model file) is never read as
another's.

The IRp-6's perturbed plants are :func:`irp6_mj.model.plant.perturbed_plant` (its links,
its flange). Any other arm is perturbed on a copy of its compiled torque-driven model
(:func:`perturbed_arm`), with what the model gives:

* friction: every arm joint's viscous ``dof_damping`` times the factor; an arm whose
  joints have no damping has nothing to scale, and the criterion is reported as not
  applicable (:func:`not_applicable`), not run;
* link masses: each arm link (the body an arm joint moves) and its rotational inertia
  times its seeded factor, one factor per link as on the IRp-6;
* payload: the model names no flange, so the payload is a point mass at the mass centre
  of what the last link carries (the link, its hand and fingers, welded to it), added to
  the last link's inertial (mass, mass centre and inertia combined exactly, the parallel
  axis theorem), a sphere of :data:`~irp6_mj.model.plant.PAYLOAD_RADIUS`.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass
from functools import lru_cache
from typing import Any

import mujoco
import numpy as np

from irp6_mj.model.arm_options import RobotOptions
from irp6_mj.model.plant import PAYLOAD_RADIUS, PlantPerturbation
from irp6_mj.model.robots import IRP6, Robot, load_robot


@dataclass(frozen=True)
class ArmRef:
    """An arm, as ``--robot`` names it.

    Attributes:
        source: ``"irp6"``, an MJCF path or ``menagerie:NAME``.
        options: its ``[robot]`` table (None: none).
    """

    source: str = IRP6
    options: RobotOptions | None = None

    @property
    def is_irp6(self) -> bool:
        return self.source == IRP6

    @property
    def name(self) -> str:
        """The arm's label (:attr:`Robot.name <irp6_mj.model.robots.Robot.name>`)."""
        return IRP6 if self.is_irp6 else arm_robot(self).name

    def identity(self) -> Any:
        """What a run's key digests of the arm: ``"irp6"`` for the IRp-6 (its model is in
        the package's fingerprint), else its name, source, ``[robot]`` table and model digest."""
        if self.is_irp6:
            return IRP6
        robot = arm_robot(self)
        return {"name": robot.name, "source": self.source, "model_sha256": model_digest(robot),
                "options": None if self.options is None else repr(self.options)}  # fmt: skip


@lru_cache(maxsize=8)
def arm_robot(ref: ArmRef) -> Robot:
    """The arm ``ref`` names, loaded and converted once per process."""
    return load_robot(None if ref.is_irp6 else ref.source, ref.options)


def model_digest(robot: Robot) -> str:
    """SHA-256 (hex) of an arm's torque-driven MJCF and its joints' limits."""
    h = hashlib.sha256((robot.arm.xml if robot.arm is not None else "").encode())
    lim = robot.limits
    for v in (lim.torque_limit, lim.q_min, lim.q_max, lim.torque_rate_limit, robot.start):
        h.update(np.asarray(v, float).tobytes())
    h.update("\0".join(lim.names).encode())
    return h.hexdigest()


def link_bodies(model: mujoco.MjModel) -> list[int]:
    """The body each arm joint moves, root to tip (one per joint of a torque-driven arm)."""
    return [int(model.jnt_bodyid[int(model.dof_jntid[d])]) for d in range(model.nv)]


def not_applicable(robot: Robot) -> dict[str, str]:
    """The criteria that cannot perturb ``robot``, each with the reason (empty for the IRp-6)."""
    if robot.is_irp6:
        return {}
    out = {}
    if not np.any(robot.plant.dof_damping > 0):
        out["friction"] = "the model gives its joints no viscous friction (damping 0): nothing to scale"
    return out


def _add_point_mass(model: mujoco.MjModel, body: int, mass: float, point: np.ndarray, radius: float) -> None:
    """Add a solid sphere (``mass`` [kg], ``radius`` [m]) at ``point`` (body frame) to ``body``'s inertial.

    .. math:: m' = m + m_p, \\quad c' = (m c + m_p p) / m', \\quad
              I' = R \\, \\mathrm{diag}(I) R^T + m (|d|^2 E - d d^T) + m_p (\\tfrac{2}{5} r^2 + |e|^2) E - m_p e e^T

    with d = c - c', e = p - c'; I' is diagonalised into ``body_inertia`` and ``body_iquat``.
    """
    m, c = float(model.body_mass[body]), np.array(model.body_ipos[body], float)
    R = np.zeros(9)
    mujoco.mju_quat2Mat(R, model.body_iquat[body])
    R = R.reshape(3, 3)
    total = m + mass
    c_new = (m * c + mass * point) / total
    d, e = c - c_new, point - c_new
    eye = np.eye(3)
    inertia = R @ np.diag(model.body_inertia[body]) @ R.T + m * (d @ d * eye - np.outer(d, d))
    inertia = inertia + mass * ((0.4 * radius**2 + e @ e) * eye - np.outer(e, e))
    w, v = np.linalg.eigh(0.5 * (inertia + inertia.T))
    if np.linalg.det(v) < 0:
        v[:, 0] = -v[:, 0]
    quat = np.zeros(4)
    mujoco.mju_mat2Quat(quat, v.reshape(-1))
    model.body_mass[body] = total
    model.body_ipos[body] = c_new
    model.body_inertia[body] = w
    model.body_iquat[body] = quat


def payload_point(model: mujoco.MjModel, start: np.ndarray) -> np.ndarray:
    """Where the payload sits, in the last link's frame [m]: the mass centre of the last link
    and every body welded to it (its hand) at the pose ``start``."""
    data = mujoco.MjData(model)
    data.qpos[:] = start
    mujoco.mj_kinematics(model, data)
    mujoco.mj_comPos(model, data)
    last = link_bodies(model)[-1]
    carried = [b for b in range(model.nbody) if int(model.body_weldid[b]) == last]
    masses = model.body_mass[carried]
    com = (masses @ data.xipos[carried]) / masses.sum() if masses.sum() > 0 else data.xpos[last]
    return data.xmat[last].reshape(3, 3).T @ (com - data.xpos[last])


def perturbed_arm(robot: Robot, p: PlantPerturbation) -> mujoco.MjModel:
    """A copy of ``robot``'s plant with ``p`` applied (as the module says); the IRp-6's is
    :func:`~irp6_mj.model.plant.perturbed_plant`."""
    p = p.validated()
    if robot.is_irp6:
        from irp6_mj.model.plant import perturbed_plant

        return perturbed_plant(p)
    model = robot.plant.__copy__()
    links = link_bodies(model)
    for b, f in zip(links, p.mass_factors(len(links)), strict=True):
        if f != 1.0:
            model.body_mass[b] *= f
            model.body_inertia[b] *= f
    if p.friction_scale != 1.0:
        model.dof_damping[:] = model.dof_damping * p.friction_scale
    if p.payload_kg > 0.0:
        _add_point_mass(model, links[-1], p.payload_kg, payload_point(robot.plant, robot.start), PAYLOAD_RADIUS)
    mujoco.mj_setConst(model, mujoco.MjData(model))
    return model

"""Any arm as a torque-driven arm: the model's actuators become torque motors.

:func:`torque_arm` reads an MJCF file (or an :class:`mujoco.MjSpec`), finds the arm
(:mod:`~irp6_mj.model.arm_chain`) and edits the spec:

* every actuator is removed; each arm joint gets a torque motor in arm order (the original
  actuator's name, else ``<joint>_motor``): ``gear = 1``, gain 1, no bias, no dynamics,
  ``ctrlrange = +-limit``, so ``ctrl`` is the joint torque [N m] (force [N] on a slide
  joint). The original actuator's ``armature`` and ``damping`` are kept (times gear^2). The
  joint's ``actuatorfrcrange`` is cleared: the limit, the smallest the model had or the
  user's, lives in ``ctrlrange`` alone.
* every other joint (a gripper's fingers, a loose object) is held at the start pose: its
  body is welded where the start pose puts it (its pose baked into the body's ``pos`` and
  ``quat``, the joint removed), so ``nq = nv = nu = n`` and the held parts move rigidly
  with the arm. Tendons, equality constraints and sensors on removed joints, tendons or
  actuators go with them; keyframes keep the arm's entries; a keyframe ``start`` is added.
* body gravity compensation (``gravcomp``) is removed: the controllers compensate gravity.
* mesh and texture folders are made absolute, so the written model loads from anywhere.

Joint ranges (``jnt_range``) and the joints' ``limited`` flags are kept as the model has
them (a hard stop in the plant where the model has one).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np

from irp6_mj.errors import ModelError, ParameterError
from irp6_mj.model.arm_chain import find_chain, name_of
from irp6_mj.model.arm_edit import (
    absolute_asset_dirs,
    add_motors,
    clear_gravcomp,
    remove_dependents,
    restrict_keys,
    spec_elements,
    weld_held,
)
from irp6_mj.model.arm_limits import joint_ranges, start_qpos, torque_limits
from irp6_mj.model.arm_options import RobotOptions
from irp6_mj.model.limits import ArmLimits, frozen_array
from irp6_mj.model.mjcf import load_spec
from irp6_mj.model.robot import check_mjcf_file


@dataclass(frozen=True, eq=False)
class TorqueArm:
    """A torque-driven arm: the converted model and what the controllers need from it.

    Attributes:
        source: the model it was converted from (a path, or ``"<MjSpec>"``).
        joint_names: the arm's joints, root to tip.
        kinds: ``"hinge"`` or ``"slide"`` per joint.
        joint_ids, qpos_adr, dof_adr, actuator_ids: ids and addresses in :attr:`model`.
        torque_limit: |tau| bound per joint [N m] (N on a slide joint), (n,).
        torque_limit_source: where each limit came from (e.g. ``"actuator 'a1' forcerange"``).
        torque_rate_limit: |d tau/dt| bound [N m/s], (n,); inf where none was given.
        lower, upper: joint position limits [rad or m], (n,); -+inf where the joint has no range.
        start: the start pose [rad or m], (n,).
        held: the joints held at the start pose (removed from :attr:`model`), by name.
        model: the compiled torque-driven model, ``nq = nv = nu = n``.
        xml: that model as MJCF (``MjSpec.to_xml``; numbers to 6 significant digits).
    """

    source: str
    joint_names: tuple[str, ...]
    kinds: tuple[str, ...]
    joint_ids: tuple[int, ...]
    qpos_adr: tuple[int, ...]
    dof_adr: tuple[int, ...]
    actuator_ids: tuple[int, ...]
    torque_limit: np.ndarray
    torque_limit_source: tuple[str, ...]
    torque_rate_limit: np.ndarray
    lower: np.ndarray
    upper: np.ndarray
    start: np.ndarray
    held: tuple[str, ...]
    model: mujoco.MjModel
    xml: str

    @property
    def n(self) -> int:
        """Number of arm joints."""
        return len(self.joint_names)

    @property
    def limits(self) -> ArmLimits:
        """The joints as the controllers see them: names, torque and rate limits, ranges."""
        return ArmLimits(names=self.joint_names, torque_limit=self.torque_limit, q_min=self.lower,
                         q_max=self.upper, torque_rate_limit=self.torque_rate_limit).validated()  # fmt: skip

    def validated(self) -> TorqueArm:
        """The record itself, after checking its fields agree.

        Raises:
            ModelError: naming the field, its value and what was expected.
        """
        n = self.n
        if n < 1:
            raise ModelError("the arm has no joints; expected at least one hinge or slide joint")
        for key in ("kinds", "joint_ids", "qpos_adr", "dof_adr", "actuator_ids", "torque_limit_source"):
            if len(getattr(self, key)) != n:
                raise ModelError(f"arm.{key} has {len(getattr(self, key))} entries; expected {n}")
        for key in ("torque_limit", "torque_rate_limit", "lower", "upper", "start"):
            if np.shape(getattr(self, key)) != (n,):
                raise ModelError(f"arm.{key} has shape {np.shape(getattr(self, key))}; expected ({n},)")
        if not (np.all(np.isfinite(self.torque_limit)) and np.all(self.torque_limit > 0)):
            raise ModelError(f"arm.torque_limit = {self.torque_limit.tolist()}; expected finite values > 0")
        if not np.all(self.torque_rate_limit > 0):
            raise ModelError(f"arm.torque_rate_limit = {self.torque_rate_limit.tolist()}; expected values > 0")
        if not np.all((self.lower <= self.start) & (self.start <= self.upper)):
            raise ModelError(f"arm.start = {self.start.tolist()} lies outside [lower, upper]; expected inside")
        m = self.model
        if (m.nq, m.nv, m.nu) != (n, n, n):
            raise ModelError(f"arm.model has nq={m.nq}, nv={m.nv}, nu={m.nu}; expected {n} each")
        return self


def _compile(spec: mujoco.MjSpec, what: str) -> mujoco.MjModel:
    try:
        return spec.compile()
    except Exception as exc:  # mujoco raises ValueError with a multi-line message
        raise ModelError(f"{what} does not compile: {' '.join(str(exc).split())[:200]}") from None


def torque_arm(robot: str | Path | mujoco.MjSpec, options: RobotOptions | None = None) -> TorqueArm:
    """Convert a model to a torque-driven arm, as the module describes.

    Args:
        robot: an MJCF file (see :func:`~irp6_mj.model.robot.resolve_robot` for
            ``menagerie:NAME``), or a spec (left unchanged: a copy is edited).
        options: a ``[robot]`` table (:class:`~irp6_mj.model.arm_options.RobotOptions`).

    Returns:
        The validated record, :attr:`TorqueArm.model` compiled.

    Raises:
        ModelError: one line naming the element, for a model that is not an arm this can
            convert (see :mod:`~irp6_mj.model.arm_chain`), or one without a torque limit.
        ParameterError: for options that do not fit the arm.
    """
    options = (options or RobotOptions()).validated()
    if isinstance(robot, mujoco.MjSpec):
        spec, source = robot.copy(), "<MjSpec>"
    else:
        spec, source = load_spec(check_mjcf_file(Path(robot), option="model file")), str(robot)
    model = _compile(spec, f"model {source!r}")
    els = spec_elements(spec)
    chain = find_chain(model, options.joints)
    limit, limit_source = torque_limits(model, chain, options.torque_limit)
    qpos = start_qpos(model, chain, options.start)
    n = len(chain.joints)
    if options.torque_rate_limit is not None and np.size(options.torque_rate_limit) not in (1, n):
        raise ParameterError(f"robot.torque_rate_limit has {np.size(options.torque_rate_limit)} entries; expected 1 "
                             f"or {n}, one per arm joint")  # fmt: skip
    rate = np.full(n, np.inf) if options.torque_rate_limit is None else np.broadcast_to(options.torque_rate_limit, n)
    lower, upper = joint_ranges(model, chain.joints)
    names = [model.joint(j).name for j in chain.joints]  # an actuator or [robot] joints names each
    remove_dependents(spec, model, chain, els)
    weld_held(spec, model, chain, qpos, els)
    add_motors(spec, model, chain, names, limit)
    restrict_keys(spec, model, chain, qpos)
    clear_gravcomp(spec)
    absolute_asset_dirs(spec)
    converted = _compile(spec, f"the torque-driven model of {source!r}")
    try:
        xml = spec.to_xml()
    except Exception as exc:
        raise ModelError(f"the torque-driven model of {source!r} cannot be written as MJCF: {exc}") from None
    ids = tuple(mujoco.mj_name2id(converted, mujoco.mjtObj.mjOBJ_JOINT, name) for name in names)
    return TorqueArm(
        source=source,
        joint_names=tuple(names),
        kinds=tuple("slide" if model.jnt_type[j] == mujoco.mjtJoint.mjJNT_SLIDE else "hinge" for j in chain.joints),
        joint_ids=ids,
        qpos_adr=tuple(int(converted.jnt_qposadr[j]) for j in ids),
        dof_adr=tuple(int(converted.jnt_dofadr[j]) for j in ids),
        actuator_ids=tuple(int(np.flatnonzero(converted.actuator_trnid[:, 0] == j)[0]) for j in ids),
        torque_limit=frozen_array(limit),
        torque_limit_source=limit_source,
        torque_rate_limit=frozen_array(rate),
        lower=frozen_array(lower),
        upper=frozen_array(upper),
        start=frozen_array(qpos[model.jnt_qposadr[list(chain.joints)]]),
        held=tuple(name_of(model, "joint", j) for j in chain.held),
        model=converted,
        xml=xml,
    ).validated()


def write_model(arm: TorqueArm, path: str | Path) -> Path:
    """Write the torque-driven model as MJCF to ``path`` (atomically), for inspection
    (``python -m mujoco.viewer --mjcf PATH``); the path written."""
    from irp6_mj.io import write_text

    write_text(path, arm.xml)
    return Path(path)

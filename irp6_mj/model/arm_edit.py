"""The edits :func:`~irp6_mj.model.arm.torque_arm` makes to a spec (see that module): held
joints welded at the start pose, their dependents removed, torque motors added, keyframes
cut to the arm, gravity compensation removed, asset folders made absolute. Each takes the ids of the model compiled from
the unedited spec."""

from __future__ import annotations

from pathlib import Path

import mujoco
import numpy as np

from irp6_mj.errors import ModelError
from irp6_mj.model.arm_chain import Chain, equality_bodies, name_of, rigid_group

_TRUE, _FALSE = mujoco.mjtLimited.mjLIMITED_TRUE, mujoco.mjtLimited.mjLIMITED_FALSE


def _local_poses(model: mujoco.MjModel, qpos: np.ndarray, bodies: set[int]) -> dict[int, tuple[np.ndarray, np.ndarray]]:
    """Each body's pose relative to its parent [m, quaternion] at ``qpos``."""
    data = mujoco.MjData(model)
    data.qpos[:] = qpos
    mujoco.mj_kinematics(model, data)
    out = {}
    for b in bodies:
        p = int(model.body_parentid[b])
        inv_pos, inv_quat = np.zeros(3), np.zeros(4)
        mujoco.mju_negPose(inv_pos, inv_quat, data.xpos[p], data.xquat[p])
        pos, quat = np.zeros(3), np.zeros(4)
        mujoco.mju_mulPose(pos, quat, inv_pos, inv_quat, data.xpos[b], data.xquat[b])
        out[b] = (pos, quat)
    return out


def spec_elements(spec: mujoco.MjSpec) -> dict[str, dict[int, object]]:
    """The spec's elements by kind and compiled id (read before any is deleted)."""
    kinds = ("bodies", "joints", "sensors", "equalities", "tendons", "actuators")
    return {k: {el.id: el for el in getattr(spec, k)} for k in kinds}


def weld_held(spec: mujoco.MjSpec, model: mujoco.MjModel, chain: Chain, qpos: np.ndarray, els: dict) -> None:
    """Bake the held joints' start pose into their bodies, then remove the joints."""
    held_bodies = {int(model.jnt_bodyid[j]) for j in chain.held}
    for j in chain.joints:
        if int(model.jnt_bodyid[j]) in held_bodies:
            raise ModelError(f"body {name_of(model, 'body', int(model.jnt_bodyid[j]))!r} holds arm joint "
                             f"{name_of(model, 'joint', j)!r} and a held joint; expected them in separate bodies")  # fmt: skip
    bodies = els["bodies"]
    for b, (pos, quat) in _local_poses(model, qpos, held_bodies).items():
        body = bodies[b]
        if body.frame is not None:  # compiled = frame * spec-local: keep the frame, move the body in it
            if body.alt.type != mujoco.mjtOrientation.mjORIENTATION_QUAT:
                raise ModelError(f"body {body.name!r} sits in a frame and has a non-quaternion orientation; "
                                 "expected quat where a held joint's body is in a frame")  # fmt: skip
            sq = np.asarray(body.quat, dtype=float) / np.linalg.norm(body.quat)
            inv_pos, inv_quat = np.zeros(3), np.zeros(4)
            mujoco.mju_negPose(inv_pos, inv_quat, model.body_pos[b], model.body_quat[b])
            rel_pos, rel_quat, p2, q2 = np.zeros(3), np.zeros(4), np.zeros(3), np.zeros(4)
            mujoco.mju_mulPose(rel_pos, rel_quat, inv_pos, inv_quat, pos, quat)
            mujoco.mju_mulPose(p2, q2, np.asarray(body.pos, dtype=float), sq, rel_pos, rel_quat)
            pos, quat = p2, q2
        body.pos, body.quat = pos, quat
        body.alt.type = mujoco.mjtOrientation.mjORIENTATION_QUAT
    for j in chain.held:
        spec.delete(els["joints"][j])


def remove_dependents(spec: mujoco.MjSpec, model: mujoco.MjModel, chain: Chain, els: dict) -> None:
    """Remove the actuators, and the tendons, equalities and sensors on removed elements
    (connect and weld equalities too where both bodies now move as one)."""
    held = set(chain.held)
    gone_tendons = set()
    for t in range(model.ntendon):
        adr, num = int(model.tendon_adr[t]), int(model.tendon_num[t])
        wraps = range(adr, adr + num)
        if any(model.wrap_type[w] == mujoco.mjtWrap.mjWRAP_JOINT and int(model.wrap_objid[w]) in held for w in wraps):
            gone_tendons.add(t)
    arm_actuators = {a for a in chain.actuators if a >= 0}
    obj = mujoco.mjtObj
    for s, sensor in els["sensors"].items():
        kind, oid = int(model.sensor_objtype[s]), int(model.sensor_objid[s])
        if ((kind == obj.mjOBJ_JOINT and oid in held) or (kind == obj.mjOBJ_TENDON and oid in gone_tendons)
                or (kind == obj.mjOBJ_ACTUATOR and oid not in arm_actuators)):  # fmt: skip
            spec.delete(sensor)
    group, eq_kind = rigid_group(model, chain.joints), mujoco.mjtEq
    for e, eq in els["equalities"].items():
        kind, ids = int(model.eq_type[e]), {int(model.eq_obj1id[e]), int(model.eq_obj2id[e])}
        rigid = (
            kind in (eq_kind.mjEQ_CONNECT, eq_kind.mjEQ_WELD) and len(set(group[list(equality_bodies(model, e))])) == 1
        )
        if (kind == eq_kind.mjEQ_JOINT and ids & held) or (kind == eq_kind.mjEQ_TENDON and ids & gone_tendons) or rigid:
            spec.delete(eq)  # on removed joints or tendons, or between bodies that now move as one
    for actuator in els["actuators"].values():
        spec.delete(actuator)
    for t in gone_tendons:
        spec.delete(els["tendons"][t])


def add_motors(spec: mujoco.MjSpec, model: mujoco.MjModel, chain: Chain, names: list[str], limit: np.ndarray) -> None:
    """One torque motor per arm joint, in arm order; the joints' actuatorfrcrange cleared."""
    joints = {j.name: j for j in spec.joints}
    for a, name, lim in zip(chain.actuators, names, limit, strict=True):
        joints[name].actfrclimited = _FALSE
        gear2 = float(model.actuator_gear[a, 0]) ** 2 if a >= 0 else 0.0
        act = spec.add_actuator(name=(model.actuator(a).name if a >= 0 else "") or f"{name}_motor", target=name,
                                trntype=mujoco.mjtTrn.mjTRN_JOINT)  # fmt: skip
        act.dyntype, act.gaintype, act.biastype = (
            mujoco.mjtDyn.mjDYN_NONE,
            mujoco.mjtGain.mjGAIN_FIXED,
            mujoco.mjtBias.mjBIAS_NONE,
        )
        act.dynprm, act.gainprm, act.biasprm = np.zeros(10), np.r_[1.0, np.zeros(9)], np.zeros(10)
        act.gear = np.r_[1.0, np.zeros(5)]
        act.ctrllimited, act.ctrlrange = _TRUE, [-float(lim), float(lim)]
        act.forcelimited, act.actlimited = _FALSE, _FALSE
        act.armature = gear2 * float(model.actuator_armature[a]) if a >= 0 else 0.0
        if a >= 0:  # damping and its polynomial terms, as the original actuator had them
            act.damping = gear2 * np.r_[model.actuator_damping[a], model.actuator_dampingpoly[a]]


def restrict_keys(spec: mujoco.MjSpec, model: mujoco.MjModel, chain: Chain, qpos: np.ndarray) -> None:
    """Keyframes keep the arm's entries; a keyframe ``start`` holds the start pose."""
    qadr, dadr = model.jnt_qposadr[list(chain.joints)], model.jnt_dofadr[list(chain.joints)]
    for k, key in enumerate(spec.keys):
        key.qpos, key.qvel, key.ctrl, key.act = model.key_qpos[k][qadr], model.key_qvel[k][dadr], [], []
    if "start" not in [model.key(k).name for k in range(model.nkey)]:
        spec.add_key(name="start", qpos=qpos[qadr])


def clear_gravcomp(spec: mujoco.MjSpec) -> list[str]:
    """Remove every body's gravity compensation (``gravcomp``): on a torque-driven arm the
    controllers compensate gravity, within the torque limits. The bodies it was removed from."""
    cleared = []
    for body in spec.bodies:
        if body.gravcomp != 0.0:
            cleared.append(body.name)
            body.gravcomp = 0.0
    return cleared


def absolute_asset_dirs(spec: mujoco.MjSpec) -> None:
    base = Path(spec.modelfiledir) if spec.modelfiledir else None
    if base is None:
        return
    for attr in ("meshdir", "texturedir"):
        value = getattr(spec, attr)
        setattr(spec, attr, str((base / value).resolve()) if value else str(base.resolve()))

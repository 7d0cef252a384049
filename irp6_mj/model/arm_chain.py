"""Finding the arm in a compiled model: the serial chain of hinge and slide joints that
actuators drive (its limits and start pose: :mod:`~irp6_mj.model.arm_limits`).

The arm, unless ``[robot] joints`` names it: walk down from the world body while exactly
one child carries actuated joints, taking the joints actuators drive on the way. Where two
or more children do (a gripper's fingers), the walk stops; what lies below is held. Such a
split is refused as a branching chain when nothing was taken above it, or when a branch
below it carries as many actuated joints as the arm (two arms on a torso, say).

Refused, each in one line naming the element: a free or ball joint in the chain (bodies
from the world to the last arm joint), a hinge or slide joint in the chain that no actuator
drives (unless ``joints`` is given: then it is held), an arm joint driven by two actuators,
an actuator on a tendon (or a site, body or slider-crank) that moves an arm joint, an active
equality on an arm joint (or a tendon over one), and a connect or weld equality between
bodies that arm joints separate (a loop closed through the arm). Actuators that move only
held joints (a gripper's tendon) are removed with them.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np

from irp6_mj.errors import ModelError, ParameterError

JOINT_KIND = {int(mujoco.mjtJoint.mjJNT_HINGE): "hinge", int(mujoco.mjtJoint.mjJNT_SLIDE): "slide",
              int(mujoco.mjtJoint.mjJNT_BALL): "ball", int(mujoco.mjtJoint.mjJNT_FREE): "free"}  # fmt: skip
"""Name of each MuJoCo joint type."""
_ON_JOINT = (int(mujoco.mjtTrn.mjTRN_JOINT), int(mujoco.mjtTrn.mjTRN_JOINTINPARENT))
_TRN = {int(mujoco.mjtTrn.mjTRN_TENDON): "tendon", int(mujoco.mjtTrn.mjTRN_SITE): "site",
        int(mujoco.mjtTrn.mjTRN_BODY): "body", int(mujoco.mjtTrn.mjTRN_SLIDERCRANK): "slider-crank"}  # fmt: skip
_HINT = "name the arm's joints with [robot] joints"


@dataclass(frozen=True)
class Chain:
    """The arm found in a model (ids of that model).

    Attributes:
        joints: the arm's joints, root to tip.
        actuators: the actuator driving each (-1: none, a motor will be added).
        held: every other joint, held at the start pose.
    """

    joints: tuple[int, ...]
    actuators: tuple[int, ...]
    held: tuple[int, ...]


def name_of(model: mujoco.MjModel, kind: str, i: int) -> str:
    """The name of element ``i`` of ``kind`` ("joint", "body", "actuator", "tendon"), or ``#i``."""
    return getattr(model, kind)(i).name or f"#{i}"


def _path(model: mujoco.MjModel, body: int) -> list[int]:
    """Bodies from ``body`` up to (not including) the world."""
    out = []
    while body > 0:
        out.append(body)
        body = int(model.body_parentid[body])
    return out


def _driven(model: mujoco.MjModel) -> dict[int, list[int]]:
    """Hinge or slide joint -> the actuators driving it through a joint transmission (a
    driven free or ball joint is left to the chain check: refused in the chain, else held)."""
    driven: dict[int, list[int]] = {}
    for a in range(model.nu):
        if int(model.actuator_trntype[a]) not in _ON_JOINT:
            continue
        j = int(model.actuator_trnid[a, 0])
        if JOINT_KIND[int(model.jnt_type[j])] in ("hinge", "slide"):
            driven.setdefault(j, []).append(a)
    return driven


def _default_arm(model: mujoco.MjModel, driven: dict[int, list[int]]) -> list[int]:
    count = np.zeros(model.nbody, dtype=int)  # actuated joints in each body's subtree
    for j in driven:
        count[_path(model, int(model.jnt_bodyid[j]))] += 1
    children: dict[int, list[int]] = {}
    for b in range(1, model.nbody):
        children.setdefault(int(model.body_parentid[b]), []).append(b)
    arm: list[int] = []
    body = 0
    while True:
        arm += sorted(j for j in driven if int(model.jnt_bodyid[j]) == body)
        kids = [c for c in children.get(body, []) if count[c] > 0]
        if len(kids) != 1:
            break
        body = kids[0]
    if not driven:
        raise ModelError("the model has no actuator on a hinge or slide joint; expected an arm whose joints "
                         f"actuators drive, or {_HINT}")  # fmt: skip
    if len(kids) > 1 and (not arm or max(count[kids]) >= len(arm)):
        names = [name_of(model, "body", c) for c in kids]
        raise ModelError(f"branching chain: body {name_of(model, 'body', body)!r} carries actuated branches "
                         f"{names}; expected one serial arm (a gripper may branch below it), or {_HINT}")  # fmt: skip
    return arm


def _named(model: mujoco.MjModel, names: tuple[str, ...]) -> list[int]:
    ids = []
    for name in names:
        j = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, name)
        if j < 0:
            known = [model.joint(i).name for i in range(model.njnt) if JOINT_KIND[int(model.jnt_type[i])] in
                     ("hinge", "slide")]  # fmt: skip
            raise ParameterError(f"robot.joints names {name!r}, which the model lacks; expected some of {known}")
        kind = JOINT_KIND[int(model.jnt_type[j])]
        if kind not in ("hinge", "slide"):
            raise ModelError(f"robot.joints names the {kind} joint {name!r}; expected hinge and slide joints")
        ids.append(j)
    depth = {j: len(_path(model, int(model.jnt_bodyid[j]))) for j in ids}
    return sorted(ids, key=lambda j: (depth[j], j))


def find_chain(model: mujoco.MjModel, joints: tuple[str, ...] | None = None) -> Chain:
    """The arm of ``model``: its joints (``joints`` by name, else found as the module says),
    their actuators, and the joints held.

    Raises:
        ModelError: one line naming the element, for each refusal the module lists.
        ParameterError: if ``joints`` names a joint the model lacks.
    """
    driven = _driven(model)
    arm = _named(model, joints) if joints is not None else _default_arm(model, driven)
    for a, b in zip(arm, arm[1:], strict=False):
        if int(model.jnt_bodyid[a]) not in _path(model, int(model.jnt_bodyid[b])):
            raise ModelError(f"branching chain: joints {name_of(model, 'joint', a)!r} and {name_of(model, 'joint', b)!r}"
                             " are on different branches; expected one serial arm")  # fmt: skip
    chain_bodies = set(_path(model, int(model.jnt_bodyid[arm[-1]])))
    for j in range(model.njnt):
        body = int(model.jnt_bodyid[j])
        if j in arm or body not in chain_bodies:
            continue
        kind, where = JOINT_KIND[int(model.jnt_type[j])], f"(body {name_of(model, 'body', body)!r})"
        if kind in ("free", "ball"):
            raise ModelError(f"{kind} joint {name_of(model, 'joint', j)!r} {where} is in the chain; expected a "
                             "fixed-base arm of hinge and slide joints")  # fmt: skip
        if joints is None:
            raise ModelError(f"{kind} joint {name_of(model, 'joint', j)!r} {where} is in the chain but no actuator "
                             f"drives it; give it one, or {_HINT} to hold it")  # fmt: skip
    for j in arm:
        if len(driven.get(j, [])) > 1:
            first, second = (name_of(model, "actuator", a) for a in driven[j][:2])
            raise ModelError(f"arm joint {name_of(model, 'joint', j)!r} is driven by two actuators, {first!r} and "
                             f"{second!r}; expected one actuator per arm joint")  # fmt: skip
    _check_other_actuators(model, arm, {driven[j][0] for j in arm if j in driven})
    _check_equalities(model, arm)
    held = tuple(j for j in range(model.njnt) if j not in arm)
    return Chain(tuple(arm), tuple(driven[j][0] if j in driven else -1 for j in arm), held)


def rigid_group(model: mujoco.MjModel, joints: tuple[int, ...] | list[int]) -> np.ndarray:
    """For each body, the nearest ancestor-or-self holding one of ``joints`` (0: the world):
    bodies with the same group move as one once every other joint is held."""
    holders = {int(model.jnt_bodyid[j]) for j in joints}
    group = np.zeros(model.nbody, dtype=int)
    for b in range(1, model.nbody):  # parents come before children
        group[b] = b if b in holders else group[int(model.body_parentid[b])]
    return group


def equality_bodies(model: mujoco.MjModel, e: int) -> tuple[int, int]:
    """The two bodies a connect or weld equality ties (sites mapped to their bodies)."""
    ids = [int(model.eq_obj1id[e]), int(model.eq_obj2id[e])]
    if int(model.eq_objtype[e]) == int(mujoco.mjtObj.mjOBJ_SITE):
        return tuple(int(model.site_bodyid[i]) if i >= 0 else 0 for i in ids)  # type: ignore[return-value]
    return tuple(max(i, 0) for i in ids)  # type: ignore[return-value]


def _check_equalities(model: mujoco.MjModel, arm: list[int]) -> None:
    """Refuse an active equality that couples arm joints or closes a loop through the arm."""
    group, eq = rigid_group(model, arm), mujoco.mjtEq
    for e in range(model.neq):
        if not model.eq_active0[e]:
            continue
        kind, name = int(model.eq_type[e]), model.equality(e).name or f"#{e}"
        joints: list[int] = []
        if kind == eq.mjEQ_JOINT:
            joints = [int(model.eq_obj1id[e]), int(model.eq_obj2id[e])]
        elif kind == eq.mjEQ_TENDON:
            for t in (int(model.eq_obj1id[e]), int(model.eq_obj2id[e])):
                wraps = (
                    range(int(model.tendon_adr[t]), int(model.tendon_adr[t] + model.tendon_num[t])) if t >= 0 else []
                )
                joints += [int(model.wrap_objid[w]) for w in wraps if model.wrap_type[w] == mujoco.mjtWrap.mjWRAP_JOINT]
        coupled = [j for j in joints if j in arm]
        if coupled:
            raise ModelError(f"equality {name!r} couples arm joint {name_of(model, 'joint', coupled[0])!r}; expected "
                             f"arm joints free of couplings, or {_HINT}")  # fmt: skip
        if kind in (eq.mjEQ_CONNECT, eq.mjEQ_WELD):
            b1, b2 = equality_bodies(model, e)
            if group[b1] != group[b2]:
                raise ModelError(f"equality {name!r} ties body {name_of(model, 'body', b1)!r} to body "
                                 f"{name_of(model, 'body', b2)!r} across arm joints; expected no loop closed "
                                 "through the arm")  # fmt: skip


def _check_other_actuators(model: mujoco.MjModel, arm: list[int], arm_actuators: set[int]) -> None:
    """Refuse an actuator that is not an arm joint's own but moves an arm joint."""
    data = mujoco.MjData(model)
    mujoco.mj_fwdPosition(model, data)
    arm_dofs = {int(model.jnt_dofadr[j]): j for j in arm}
    for a in range(model.nu):
        if a in arm_actuators:
            continue
        start, nnz = int(data.moment_rowadr[a]), int(data.moment_rownnz[a])
        cols = data.moment_colind[start : start + nnz]
        hit = [arm_dofs[int(c)] for c, v in zip(cols, data.actuator_moment[start : start + nnz], strict=True)
               if int(c) in arm_dofs and v != 0.0]  # fmt: skip
        if not hit:
            continue
        trn = int(model.actuator_trntype[a])
        via = (f"drives tendon {name_of(model, 'tendon', int(model.actuator_trnid[a, 0]))!r}, which"
               if trn == int(mujoco.mjtTrn.mjTRN_TENDON) else f"({_TRN.get(trn, 'joint')} transmission)")  # fmt: skip
        raise ModelError(f"actuator {name_of(model, 'actuator', a)!r} {via} moves arm joint "
                         f"{name_of(model, 'joint', hit[0])!r}; expected each arm joint driven by its own joint "
                         "actuator")  # fmt: skip

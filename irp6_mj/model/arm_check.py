"""Any arm's dynamics twice: MuJoCo's (``mj_fullM``, ``qfrc_bias``) and the independent
Newton-Euler of :mod:`~irp6_mj.model.rne_tree`, from a record read once from the model."""

from __future__ import annotations

import mujoco
import numpy as np

from irp6_mj.errors import ModelError
from irp6_mj.model.arm import TorqueArm
from irp6_mj.model.check import ABS_TOL, MAX_SPEED, REL_TOL, TermAgreement, check_sampling
from irp6_mj.model.dynamics import MujocoDynamics
from irp6_mj.model.rne_tree import ChainDynamics, ChainInertia

TERMS = ("M", "N", "G")
"""The terms compared: inertia, Coriolis and centrifugal, gravity (N + G is ``qfrc_bias``)."""


def _quat_mat(quat: np.ndarray) -> np.ndarray:
    mat = np.zeros(9)
    mujoco.mju_quat2Mat(mat, np.asarray(quat, dtype=float))
    return mat.reshape(3, 3)


def _pose_below(model: mujoco.MjModel, top: int, body: int) -> tuple[np.ndarray, np.ndarray]:
    """Rotation and origin of ``body``'s frame in ``top``'s (``top`` an ancestor, at qpos0)."""
    path = []
    while body != top:
        path.append(body)
        body = int(model.body_parentid[body])
    R, p = np.eye(3), np.zeros(3)
    for b in reversed(path):
        p = p + R @ model.body_pos[b]
        R = R @ _quat_mat(model.body_quat[b])
    return R, p


def chain_inertia(arm: TorqueArm) -> ChainInertia:
    """The plain record of ``arm``'s converted model (read once; then MuJoCo is not needed).

    Each link carries every body welded to it (``body_weldid``), its inertia moved to the
    link frame by the parallel-axis theorem. The armature is the joint's plus its motor's.
    """
    m, n = arm.model, arm.n
    bodies = [int(m.jnt_bodyid[j]) for j in arm.joint_ids]
    rot, pos = np.zeros((n, 3, 3)), np.zeros((n, 3))
    mass, com, inertia = np.zeros(n), np.zeros((n, 3)), np.zeros((n, 3, 3))
    for i, b in enumerate(bodies):
        top = 0 if i == 0 else bodies[i - 1]
        rot[i], pos[i] = (np.eye(3), np.zeros(3)) if top == b else _pose_below(m, top, b)
        if i + 1 < n and bodies[i + 1] == b:
            continue  # several joints in one body: the last one carries the body
        parts = [c for c in range(1, m.nbody) if int(m.body_weldid[c]) == b]
        frames = [_pose_below(m, b, c) for c in parts]
        masses = np.array([m.body_mass[c] for c in parts])
        centres = [R @ m.body_ipos[c] + p for c, (R, p) in zip(parts, frames, strict=True)]
        mass[i] = masses.sum()
        com[i] = np.sum([mc * x for mc, x in zip(masses, centres, strict=True)], axis=0) / max(mass[i], 1e-300)
        for c, (R, _), mc, x in zip(parts, frames, masses, centres, strict=True):
            Ri = R @ _quat_mat(m.body_iquat[c])
            d = x - com[i]
            inertia[i] += Ri @ np.diag(m.body_inertia[c]) @ Ri.T + mc * (d @ d * np.eye(3) - np.outer(d, d))
    dofs, acts = list(arm.dof_adr), list(arm.actuator_ids)
    gear2 = m.actuator_gear[acts, 0] ** 2
    gravity_off = m.opt.disableflags & mujoco.mjtDisableBit.mjDSBL_GRAVITY
    return ChainInertia(
        kinds=arm.kinds,
        parent_rot=rot,
        parent_pos=pos,
        axis=m.jnt_axis[list(arm.joint_ids)].copy(),
        anchor=m.jnt_pos[list(arm.joint_ids)].copy(),
        q0=m.qpos0[list(arm.qpos_adr)].copy(),
        mass=mass,
        com=com,
        inertia=inertia,
        armature=m.dof_armature[dofs] + gear2 * m.actuator_armature[acts],
        damping=m.dof_damping[dofs] + gear2 * m.actuator_damping[acts],
        gravity=np.zeros(3) if gravity_off else m.opt.gravity.copy(),
    ).validated()


def random_state(arm: TorqueArm, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """Positions uniform within each range (the full circle [-pi, pi) where a hinge has
    none, [-1, 1] m for a slide without one), speeds uniform in [-MAX_SPEED, MAX_SPEED]."""
    slide = np.array([k == "slide" for k in arm.kinds])
    open_lo, open_hi = np.where(slide, -1.0, -np.pi), np.where(slide, 1.0, np.pi)
    lo = np.where(np.isfinite(arm.lower), arm.lower, open_lo)
    hi = np.where(np.isfinite(arm.upper), arm.upper, open_hi)
    return rng.uniform(lo, hi), rng.uniform(-MAX_SPEED, MAX_SPEED, arm.n)


def cross_check_arm(arm: TorqueArm, samples: int = 200, seed: int = 0) -> list[TermAgreement]:
    """M, N, G of MuJoCo against the Newton-Euler at ``samples`` random states.

    Agreement per term: every sample within :data:`~irp6_mj.model.check.REL_TOL` of the
    term's magnitude (at least 1), or :data:`~irp6_mj.model.check.ABS_TOL` absolute.

    Raises:
        ParameterError: ``samples`` or ``seed`` out of range
            (:func:`~irp6_mj.model.check.check_sampling`).
    """
    check_sampling(samples, seed)
    if arm.model.nv != arm.n:
        raise ModelError(f"arm.model has nv={arm.model.nv}; expected the torque-driven model with nv={arm.n}")
    rng = np.random.default_rng(seed)
    mj, rne = MujocoDynamics(arm.model), ChainDynamics(chain_inertia(arm))
    worst = {t: [0.0, 0.0] for t in TERMS}
    ok = dict.fromkeys(TERMS, True)
    for _ in range(samples):
        q, qd = random_state(arm, rng)
        a, b = mj(q, qd), rne(q, qd)
        for name in TERMS:
            x, y = getattr(a, name), getattr(b, name)
            diff = float(np.max(np.abs(x - y)))
            scale = max(float(np.max(np.abs(y))), 1.0)
            worst[name][0] = max(worst[name][0], diff)
            worst[name][1] = max(worst[name][1], diff / scale)
            ok[name] &= diff <= ABS_TOL or diff <= REL_TOL * scale
    return [TermAgreement(t, worst[t][0], worst[t][1], ok[t]) for t in TERMS]

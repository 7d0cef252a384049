"""An arm's limits and start pose, read from the compiled model: each joint's torque limit
(the smallest the model sets, or the user's), its position range and the start configuration."""

from __future__ import annotations

import mujoco
import numpy as np

from irp6_mj.errors import ModelError, ParameterError
from irp6_mj.model.arm_chain import Chain, name_of


def _symmetric(lo: float, hi: float, what: str) -> float:
    if not (lo < 0.0 < hi):
        raise ModelError(f"{what} [{lo:g}, {hi:g}] does not contain 0; expected a range -limit..limit")
    return min(-lo, hi)


def torque_limits(
    model: mujoco.MjModel, chain: Chain, given: float | tuple[float, ...] | None
) -> tuple[np.ndarray, tuple[str, ...]]:
    """Each arm joint's torque limit [N m] (force [N] on a slide joint) and where it came from.

    The model's limit is the smallest of: the actuator's ``forcerange`` times its gear, a
    motor's ``ctrlrange`` times gain and gear, and the joint's ``actuatorfrcrange``
    (MuJoCo clamps to each). ``given`` (``[robot] torque_limit``) replaces them all.

    Raises:
        ModelError: naming every joint without a known limit.
        ParameterError: if ``given`` has neither 1 nor n entries.
    """
    n = len(chain.joints)
    if given is not None:
        values = np.full(n, given) if isinstance(given, float) else np.array(given, dtype=float)
        if values.shape != (n,):
            raise ParameterError(f"robot.torque_limit has {values.size} entries; expected 1 or {n} (one per arm "
                                 f"joint: {[name_of(model, 'joint', j) for j in chain.joints]})")  # fmt: skip
        return values, ("[robot] torque_limit",) * n
    values, sources, missing = np.zeros(n), [], []
    for i, (j, a) in enumerate(zip(chain.joints, chain.actuators, strict=True)):
        found: list[tuple[float, str]] = []
        if a >= 0:
            an, gear = name_of(model, "actuator", a), abs(float(model.actuator_gear[a, 0]))
            if model.actuator_forcelimited[a]:
                lo, hi = model.actuator_forcerange[a]
                found.append((gear * _symmetric(lo, hi, f"actuator {an!r} forcerange"), f"actuator {an!r} forcerange"))
            motor = (int(model.actuator_gaintype[a]) == int(mujoco.mjtGain.mjGAIN_FIXED)
                     and int(model.actuator_biastype[a]) == int(mujoco.mjtBias.mjBIAS_NONE)
                     and int(model.actuator_dyntype[a]) == int(mujoco.mjtDyn.mjDYN_NONE))  # fmt: skip
            if motor and model.actuator_ctrllimited[a]:
                lo, hi = model.actuator_ctrlrange[a]
                gain = abs(float(model.actuator_gainprm[a, 0]))
                found.append((gear * gain * _symmetric(lo, hi, f"motor {an!r} ctrlrange"), f"motor {an!r} ctrlrange"))
        if model.jnt_actfrclimited[j]:
            jn = name_of(model, "joint", j)
            lo, hi = model.jnt_actfrcrange[j]
            found.append((_symmetric(lo, hi, f"joint {jn!r} actuatorfrcrange"), f"joint {jn!r} actuatorfrcrange"))
        found = [f for f in found if f[0] > 0.0]
        if not found:
            missing.append(name_of(model, "joint", j))
            continue
        values[i], source = min(found)
        sources.append(source)
    if missing:
        raise ModelError(f"no torque limit for joint(s) {missing}: no actuator forcerange (or motor ctrlrange) and "
                         "no joint actuatorfrcrange; give one with [robot] torque_limit [N m]")  # fmt: skip
    return values, tuple(sources)


def joint_ranges(model: mujoco.MjModel, joints: tuple[int, ...]) -> tuple[np.ndarray, np.ndarray]:
    """Lower and upper position limits [rad or m] from ``jnt_range`` where the joint is
    limited or its range is set (the rule of :mod:`~irp6_mj.model.limits`); +-inf elsewhere."""
    rng = model.jnt_range[list(joints)]
    limited = model.jnt_limited[list(joints)].astype(bool) | (rng[:, 0] < rng[:, 1])
    return np.where(limited, rng[:, 0], -np.inf), np.where(limited, rng[:, 1], np.inf)


def start_qpos(model: mujoco.MjModel, chain: Chain, start: str | tuple[float, ...] | None) -> np.ndarray:
    """The whole start configuration (``nq``): keyframe ``start``, else the ``home``
    keyframe, else ``qpos0``; a pose ``start`` (one entry per arm joint) replaces the arm's.

    Raises:
        ModelError: for an unknown keyframe or a keyframe outside an arm joint's range.
        ParameterError: for a pose of the wrong length or outside a range.
    """
    keys = [model.key(k).name for k in range(model.nkey)]
    name = start if isinstance(start, str) else "home"
    if name in keys:
        qpos = model.key_qpos[keys.index(name)].copy()
    elif isinstance(start, str):
        raise ModelError(f"robot.start names the keyframe {start!r}, which the model lacks; expected one of {keys}")
    else:
        qpos = model.qpos0.copy()
    adr = model.jnt_qposadr[list(chain.joints)]
    if start is not None and not isinstance(start, str):
        if len(start) != len(adr):
            raise ParameterError(f"robot.start has {len(start)} entries; expected {len(adr)}, one per arm joint")
        qpos[adr] = start
    lower, upper = joint_ranges(model, chain.joints)
    for j, q, lo, hi in zip(chain.joints, qpos[adr], lower, upper, strict=True):
        if not lo <= q <= hi:
            error = ParameterError if start is not None and not isinstance(start, str) else ModelError
            raise error(f"start pose of joint {name_of(model, 'joint', j)!r} is {q:g}, outside its range "
                        f"[{lo:g}, {hi:g}]; expected a start inside every range")  # fmt: skip
    return qpos

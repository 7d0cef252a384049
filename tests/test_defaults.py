"""The defaults derived for an arm (irp6_mj.control.defaults): the PD law's gains from a
natural frequency and damping ratio, and which arm counts as the IRp-6."""

from __future__ import annotations

import dataclasses

import numpy as np

from irp6_mj import IRP6_LIMITS, MujocoDynamics, load_model
from irp6_mj.control.defaults import is_irp6, pd_gains


def test_pd_gains_are_omega_squared_and_two_zeta_omega():
    """kp = omega_n^2 and kv = 2 zeta omega_n per joint, at a zeta other than 1 (where
    2 zeta and 2 / zeta would agree)."""
    g = pd_gains(3, omega_n=10.0, zeta=0.5)
    np.testing.assert_array_equal(g.kp, [100.0] * 3)
    np.testing.assert_array_equal(g.kv, [10.0] * 3)


def test_the_irp6_is_recognised_by_its_limits_and_names_only():
    """The IRp-6's limits (as a record, or through the dynamics of its model) are the IRp-6;
    the same numbers under other names, or one limit changed, are another arm."""
    assert is_irp6(IRP6_LIMITS) and is_irp6(MujocoDynamics(load_model()))
    renamed = dataclasses.replace(IRP6_LIMITS, names=tuple(f"a{i}" for i in range(6))).validated()
    assert not is_irp6(renamed)
    for key in ("torque_limit", "q_min", "q_max"):
        changed = np.array(getattr(IRP6_LIMITS, key))
        changed[2] *= 0.5
        assert not is_irp6(dataclasses.replace(IRP6_LIMITS, **{key: changed}).validated()), key

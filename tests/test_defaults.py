"""The defaults derived for an arm (irp6_mj.control.defaults): the PD law's gains from a
natural frequency and damping ratio, the MPC weights' constants from the paper's, and which
arm counts as the IRp-6."""

from __future__ import annotations

import dataclasses
import importlib

import numpy as np
import pytest

from irp6_mj import IRP6_LIMITS, MujocoDynamics, load_model
from irp6_mj.control import defaults
from irp6_mj.control.defaults import is_irp6, pd_gains
from irp6_mj.control.params import MpcParams
from irp6_mj.model.params import PAPER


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


def test_the_derived_weights_are_geometric_means_of_the_papers():
    """PSI = (prod_j psi_j)^(1/6) and LAMBDA_SHARE = (prod_j lam_j tau_max,j^2 / psi_j)^(1/6)
    over the paper's MPC and eq. 5, also when the module is evaluated again (the constants
    are computed at import)."""
    psi, lam, tau = np.array(MpcParams().psi), np.array(MpcParams().lam), np.array(PAPER.torque_limit)
    want_psi = np.prod(psi) ** (1.0 / psi.size)
    want_share = np.prod(lam * tau**2 / psi) ** (1.0 / psi.size)
    assert want_psi > 0 and want_share > 0 and np.ptp(psi) > 0  # the mean of unequal weights
    for module in (defaults, importlib.reload(defaults)):
        assert module.PSI == pytest.approx(want_psi, rel=1e-12)
        assert module.LAMBDA_SHARE == pytest.approx(want_share, rel=1e-12)

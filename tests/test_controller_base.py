"""The controller base class and the registry: a fresh controller's state, the
linearisation point, the gains' error names, unknown names."""

from __future__ import annotations

import numpy as np
import pytest

from irp6_mj.control import CONTROLLERS, ControllerStats, make_controller
from irp6_mj.control.computed_torque import ComputedTorqueController
from irp6_mj.control.ctc_pd import CtcPdController
from irp6_mj.control.params import PdGains
from irp6_mj.control.sets import parameter_set
from irp6_mj.errors import ParameterError
from irp6_mj.model.dynamics import MujocoDynamics


@pytest.fixture
def dyn(model) -> MujocoDynamics:
    return MujocoDynamics(model)


def test_a_fresh_controller_has_empty_stats_and_no_reference(dyn: MujocoDynamics) -> None:
    """Before its first reset a controller's counters exist and are zero; it holds no reference."""
    ctrl = make_controller("ctc-pd", dyn, parameter_set("paper"))
    assert ctrl.stats == ControllerStats()
    ctrl.stats.qp_iterations.append(1)  # its own list, not a shared default
    assert make_controller("ctc-pd", dyn, parameter_set("paper")).stats.qp_iterations == []
    assert ctrl.ref is None


def test_linearisation_is_taken_at_the_given_pose_at_rest(dyn: MujocoDynamics) -> None:
    """linearisation(q0) = dynamics(q0, 0); without q0 the pose is q = 0."""
    ctrl = make_controller("ctc-pd", dyn, parameter_set("paper"))
    q0 = np.array([0.3, -0.7, 0.4, 0.2, -0.5, 0.1])
    at_q0, at_zero = ctrl.linearisation(q0), ctrl.linearisation()
    ref_q0, ref_zero = MujocoDynamics(dyn.model)(q0, np.zeros(6)), MujocoDynamics(dyn.model)(np.zeros(6), np.zeros(6))
    for got, want in ((at_q0, ref_q0), (at_zero, ref_zero)):
        for term in ("M", "N", "G", "F"):
            np.testing.assert_allclose(getattr(got, term), getattr(want, term), rtol=0, atol=1e-12, err_msg=term)
    assert np.max(np.abs(at_q0.G - at_zero.G)) > 1.0  # the pose matters: gravity differs by N m


@pytest.mark.parametrize("cls", [CtcPdController, ComputedTorqueController])
def test_invalid_gains_are_named_after_the_controller(dyn: MujocoDynamics, cls: type) -> None:
    bad = PdGains(kp=np.full(6, 100.0), kv=np.array([1.0, 1, 1, -1, 1, 1]))
    with pytest.raises(ParameterError, match=rf"^{cls.name}\.kv must be >= 0 in every entry"):
        cls(dyn, 0.01, bad)


def test_an_unknown_controller_name_lists_the_known_ones(dyn: MujocoDynamics) -> None:
    with pytest.raises(ParameterError) as err:
        make_controller("pid", dyn, parameter_set("paper"))
    assert str(err.value) == f"unknown controller 'pid'; expected one of {list(CONTROLLERS)}"
    assert "['ctc-pd', 'computed-torque', 'mpc', 'hybrid']" in str(err.value)

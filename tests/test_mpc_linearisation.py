"""Where the MPC's model is linearised (:mod:`irp6_mj.control.mpc.linearisation`): the modes
agree where the terms are constant, and ``predicted`` evaluates the terms along the last plan."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from irp6_mj.control import make_controller
from irp6_mj.control.mpc import MpcController
from irp6_mj.control.overrides import with_overrides
from irp6_mj.control.sets import parameter_set
from irp6_mj.model.dynamics import MujocoDynamics
from irp6_mj.simulation.closed_loop import ClosedLoop
from irp6_mj.simulation.scenarios import get_scenario


@pytest.fixture(scope="module")
def dyn(model):
    return MujocoDynamics(model)


class _ConstantTerms:
    """A dynamics-terms function whose M and N + G + F never change (the MPC's modes must
    then coincide)."""

    def __init__(self, dyn: MujocoDynamics) -> None:
        self.model, self.limits = dyn.model, dyn.limits
        M, b = dyn.mass_and_bias(np.zeros(6), np.zeros(6))
        self._M, self._b = M, b

    def mass_and_bias(self, q, qd):
        return self._M.copy(), self._b.copy()

    def mass_and_bias_into(self, q, qd, M, b):
        M[:], b[:] = self._M, self._b

    def __call__(self, q, qd):
        raise AssertionError("the MPC reads mass_and_bias only")

    def gravity(self, q):
        return self._b.copy()


def test_linearisation_modes_coincide_where_the_terms_do_not_change(model, dyn):
    """Where M and N + G + F do not depend on the state, the three linearisations give the
    same torques on `limits`."""
    const = _ConstantTerms(dyn)
    ps = parameter_set("paper")
    sc = get_scenario("limits")
    logs = {}
    for mode in ("initial", "current", "predicted"):
        ctrl = MpcController(const, ps.Ts, replace(ps.mpc, linearisation=mode))  # type: ignore[arg-type]
        logs[mode] = ClosedLoop(model, ctrl, sc.trajectory(), 1.0).run()
    np.testing.assert_allclose(logs["current"].tau_cmd, logs["initial"].tau_cmd, atol=1e-6)
    np.testing.assert_allclose(logs["predicted"].tau_cmd, logs["initial"].tau_cmd, atol=1e-6)


def test_predicted_mode_linearises_along_the_last_plan(model, dyn):
    """Its model is evaluated at the measured state (step 0) and at the previous plan's
    predicted states (the later points), held between points."""
    ps = with_overrides(parameter_set("paper"), {"mpc.linearisation": "predicted", "mpc.linearisation_points": 4})
    ctrl = make_controller("mpc", dyn, ps)
    sc = get_scenario("paper")
    loop = ClosedLoop(model, ctrl, sc.trajectory(), sc.duration)
    loop.step(60)
    mpc = ctrl.mpc
    np.testing.assert_array_equal(mpc.linearisation.steps, [0, 10, 20, 30])
    planned = mpc.predicted_states  # (Np, 2, n): the last plan's states at k+1 .. k+Np
    assert planned.shape == (40, 2, 6)
    loop.step(1)
    np.testing.assert_allclose(planned[0, 0], loop.log.q[-1], atol=1e-3)  # row 0: the state one step on
    used = mpc.last_model
    for s in (10, 20, 30):
        M, b = dyn.mass_and_bias(planned[s, 0], planned[s, 1])  # row s: this step + s
        for i in range(s, s + 10):
            np.testing.assert_allclose(used.M[i], M, rtol=1e-12)
            np.testing.assert_allclose(used.bias[i], b, rtol=1e-12, atol=1e-12)
    M0, _ = dyn.mass_and_bias(loop.log.q[-1], loop.log.qd[-1])  # step 0: the measured state
    np.testing.assert_allclose(used.M[:10], np.broadcast_to(M0, (10, 6, 6)), rtol=1e-12)
    assert not np.allclose(used.M[0], used.M[39])


def test_along_assembles_each_point_from_the_measured_state_the_plan_and_the_other_joints(dyn):
    """``Linearisation.along`` for the wrist (joints 4-6 of six): step 0 at the measured
    state; point r at the plan's states at that point for the controlled joints and at ``others``' row for
    the joints the MPC does not drive (without them, those joints at their measured state);
    without a plan, the measured state at every point."""
    from irp6_mj.control.mpc.linearisation import Linearisation

    J = np.array([3, 4, 5])
    lin = Linearisation(dyn, J, 40, "predicted", 4)
    rng = np.random.default_rng(7)
    q, qd = rng.uniform(-0.5, 0.5, 6), rng.uniform(-1.0, 1.0, 6)
    planned = rng.uniform(-0.5, 0.5, (4, 2, 3))  # the plan's states of joints 4-6 at the points k + steps
    others = rng.uniform(-0.5, 0.5, (4, 2, 6))  # every joint at the points; joints 1-3 are read
    model = lin.along(q, qd, planned, others)
    for r, s in enumerate(lin.steps):
        x = others[r].copy()
        x[:, J] = planned[r]
        if s == 0:
            x = np.stack((q, qd))
        M, b = dyn.mass_and_bias(x[0], x[1])
        np.testing.assert_allclose(model.M_s[r], M[np.ix_(J, J)], rtol=1e-12)
        np.testing.assert_allclose(model.bias_s[r], b[J], rtol=1e-12, atol=1e-12)
    held = lin.along(q, qd, planned, None)  # no states for joints 1-3: held where they are measured
    for r, s in enumerate(lin.steps):
        x = np.stack((q, qd))
        if s:
            x[:, J] = planned[r]
        M, b = dyn.mass_and_bias(x[0], x[1])
        np.testing.assert_allclose(held.M_s[r], M[np.ix_(J, J)], rtol=1e-12)
        np.testing.assert_allclose(held.bias_s[r], b[J], rtol=1e-12, atol=1e-12)
    first = lin.along(q, qd, None, others)
    M, b = dyn.mass_and_bias(q, qd)
    for r in range(4):
        np.testing.assert_allclose(first.M_s[r], M[np.ix_(J, J)], rtol=1e-12)
        np.testing.assert_allclose(first.bias_s[r], b[J], rtol=1e-12, atol=1e-12)
    fixed = Linearisation(dyn, J, 40, "initial", 4)
    assert fixed.along(q, qd, planned, others) is fixed.initial  # the fixed model reads no state


def test_a_permuted_full_joint_set_gets_its_blocks_in_its_own_order(dyn):
    """``Linearisation.at`` for every joint listed out of order: the model's blocks are
    M[J, J] and b[J] in the order J names them, not the arm's (only 0..nv-1 in order has
    MuJoCo write straight into the blocks)."""
    from irp6_mj.control.mpc.linearisation import Linearisation

    J = np.array([1, 0, 2, 5, 4, 3])
    rng = np.random.default_rng(11)
    x = np.stack((rng.uniform(-0.5, 0.5, 6), rng.uniform(-1.0, 1.0, 6)))
    model = Linearisation(dyn, J, 40, "current", 1).at(x[None])
    M, b = dyn.mass_and_bias(x[0], x[1])
    np.testing.assert_array_equal(model.M_s[0], M[np.ix_(J, J)])
    np.testing.assert_array_equal(model.bias_s[0], b[J])
    in_order = Linearisation(dyn, np.arange(6), 40, "current", 1).at(x[None])
    np.testing.assert_array_equal(in_order.M_s[0], M)

"""The fixed-model engine (control/mpc/fixed.py): every step of both scenarios, for the
mpc and the hybrid, against a cold solve of the step's QP as the problem defines it; and
the time-varying engine on the same fixed model gives the same run."""

from __future__ import annotations

import numpy as np
import pytest

from irp6_mj.control import make_controller
from irp6_mj.control.mpc import (
    DaqpBackend,
    FixedModelMpc,
    MpcController,
    VaryingModelMpc,
    solve_exact,
)
from irp6_mj.control.sets import parameter_set
from irp6_mj.model.dynamics import MujocoDynamics
from irp6_mj.simulation.closed_loop import ClosedLoop
from irp6_mj.simulation.scenarios import get_scenario


@pytest.fixture(scope="module")
def dyn(model):
    return MujocoDynamics(model)


@pytest.mark.parametrize("controller", ["mpc", "hybrid"])
@pytest.mark.parametrize("scenario", ["paper", "limits"])
def test_fast_engine_equals_the_plain_qp_at_every_step(model, dyn, controller, scenario):
    """Every step of the fast engine (skipped, row-set and least-violation steps alike) is a
    cold solve of the plain QP of that step, and satisfies its KKT conditions; a hard plan's
    multipliers are those of the full QP (with both sides of a joint in play, too)."""
    ps = parameter_set("paper")
    ctrl = make_controller(controller, dyn, ps)
    assert isinstance(ctrl.mpc, FixedModelMpc)
    sc = get_scenario(scenario)
    loop = ClosedLoop(model, ctrl, sc.trajectory(), sc.duration)
    kinds, solved_with_lam = set(), 0
    while not loop.done:
        loop.step()
        qp, sol = ctrl.mpc.step_qp(), ctrl.mpc.last_solution
        ref = solve_exact(qp, relax=ctrl.mpc.last_relaxation)
        assert ref.ok and ref.stage == sol.stage
        kinds.add(sol.stage if sol.iterations else "skipped")
        if sol.stage == "relaxed":  # the relaxed QP: strictly convex, one optimum
            np.testing.assert_allclose(sol.z, ref.z, atol=1e-7, rtol=0, err_msg=f"step {loop.k - 1}")
        elif sol.stage == "hard":
            np.testing.assert_allclose(sol.z, ref.z, atol=1e-7, rtol=0, err_msg=f"step {loop.k - 1}")
            cold = DaqpBackend(qp.H, qp.A, qp.f, qp.lower, qp.upper).solve(qp.f, qp.lower, qp.upper)
            res = cold._replace(x=sol.z).residuals(qp)
            assert res["primal"] < 1e-8 and res["stationarity"] < 1e-6 * np.abs(qp.H).max(), res
            if sol.lam.size:  # a solved step's own multipliers, every row of [z; A z]: a KKT pair
                own = sol.residuals(qp)
                assert own["stationarity"] < 1e-6 * np.abs(qp.H).max() and own["dual"] < 1e-8, (loop.k - 1, own)
                solved_with_lam += 1
        else:  # the least violation: the same violation, the same cost, to the solver's accuracy
            np.testing.assert_allclose(sol.slack, ref.slack, atol=1e-6)
            assert abs(qp.cost(sol.z) - qp.cost(ref.z)) <= 1e-6 * (1 + abs(qp.cost(ref.z)))
    # The paper's start (q4 outside) needs the least-violation stages; on limits most
    # steps skip the solver.
    assert "hard" in kinds and ("relaxed" if scenario == "paper" else "skipped") in kinds, kinds
    assert solved_with_lam > 0


@pytest.mark.parametrize("scenario", ["paper", "limits"])
def test_the_varying_engine_on_the_fixed_model_equals_the_fixed_engine(model, dyn, scenario):
    """Both engines, compiled from the same problem, give the same run on the fixed model."""
    ps = parameter_set("paper")
    fast = MpcController(dyn, ps.Ts, ps.mpc)
    assert isinstance(fast.mpc, FixedModelMpc)
    plain = MpcController(dyn, ps.Ts, ps.mpc)
    plain.mpc = VaryingModelMpc(dyn, ps.Ts, plain.params, range(6))
    sc = get_scenario(scenario)
    a = ClosedLoop(model, fast, sc.trajectory(), sc.duration).run()
    b = ClosedLoop(model, plain, sc.trajectory(), sc.duration).run()
    np.testing.assert_allclose(a.tau_cmd, b.tau_cmd, atol=1e-5)

"""The MPC problem defined once (control/mpc/problem.py): each term against its equation,
the builder's sum and its one-sided form, and a term added or rescaled through the public
definition reaching every engine, both linearisations and the hybrid."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pytest
from conftest import short_scenario
from mpc_reference import condensed_qp_by_hand

from irp6_mj.control.hybrid import HybridController
from irp6_mj.control.mpc import (
    FixedModelMpc,
    IncrementCost,
    MpcController,
    MpcProblem,
    OutputBounds,
    Part,
    Prediction,
    Rows,
    Tracking,
    VaryingModelMpc,
    default_problem,
    solve_exact,
)
from irp6_mj.control.overrides import with_overrides
from irp6_mj.control.sets import parameter_set
from irp6_mj.model.dynamics import MujocoDynamics
from irp6_mj.simulation.closed_loop import ClosedLoop


@pytest.fixture(scope="module")
def dyn(model):
    return MujocoDynamics(model)


def _random_step(seed: int, n: int = 2, Np: int = 5, Nu: int = 3):
    rng = np.random.default_rng(seed)
    Theta = rng.standard_normal((n * Np, n * Nu)) * 1e-3
    y_free, q_ref = rng.standard_normal((Np, n)), rng.standard_normal((Np, n))
    tau = rng.uniform(20.0, 80.0, n)
    u_prev = rng.uniform(-0.5, 0.5, n) * tau
    kw = dict(psi=rng.uniform(100, 900, n), lam=rng.uniform(1e-5, 1e-4, n), du_max=0.5 * tau, q_min=-np.ones(n),
              q_max=np.ones(n))  # fmt: skip
    return Theta, y_free, q_ref, u_prev, tau, kw, (n, Np, Nu)


def test_the_builder_sums_the_terms_into_the_qp_of_eq_12():
    """The default problem's QP equals eq. 10-12 written out by hand (cost and every row)."""
    for seed in range(3):
        Theta, y_free, q_ref, u_prev, tau, kw, (n, Np, Nu) = _random_step(seed)
        problem = default_problem(**kw, slack_penalty=1e5, slack_quadratic=1e3)
        qp = problem.qp(Prediction.evaluated(Theta * np.tile(tau, Nu), y_free, q_ref, u_prev, tau, Np, Nu))
        for a, b in zip(qp[:5], condensed_qp_by_hand(Theta, y_free, q_ref, u_prev, tau_max=tau, **kw), strict=True):
            np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-12 * np.abs(b).max())


def test_the_parametric_qp_is_affine_in_theta_and_its_one_sided_form_the_same_rows():
    """With the data linear in theta, the QP at theta is the QP of the evaluated data; and
    G' z <= h + W theta holds exactly where lo <= G z + E theta <= hi does."""
    rng = np.random.default_rng(7)
    Theta, _, _, _, tau, kw, (n, Np, Nu) = _random_step(3)
    m = 4
    Y, R, U = (rng.standard_normal((n * Np, m)), rng.standard_normal((n * Np, m)), rng.standard_normal((n, m)))
    problem = default_problem(**kw, slack_penalty=1e5, slack_quadratic=1e3)
    ThS = Theta * np.tile(tau, Nu)
    pqp = problem.parametric(Prediction(ThS, Y, R, U * 10.0, tau, Np, Nu))
    G1, h1, W1 = pqp.one_sided()
    for _ in range(5):
        th = rng.standard_normal(m)
        ev = problem.qp(Prediction.evaluated(ThS, Y @ th, R @ th, U @ th * 10.0, tau, Np, Nu))
        at = pqp.at(th)
        for a, b in zip(at[:5], ev[:5], strict=True):
            np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-12)
        z = rng.standard_normal(n * Nu) * 0.3
        two_sided = np.all(at.rows(z) <= at.upper) and np.all(at.rows(z) >= at.lower)
        assert two_sided == bool(np.all(G1 @ z <= h1 + W1 @ th))


def test_a_problem_needs_each_constraint_once():
    """A problem without the three constraint blocks, or with one twice, is refused."""
    Theta, y_free, q_ref, u_prev, tau, kw, (n, Np, Nu) = _random_step(1)
    base = default_problem(**kw, slack_penalty=1e5, slack_quadratic=1e3)
    pred = Prediction.evaluated(Theta, y_free, q_ref, u_prev, tau, Np, Nu)
    with pytest.raises(ValueError, match="needs the constraint rows"):
        MpcProblem(base.terms[:2]).qp(pred)
    with pytest.raises(ValueError, match="one each of"):
        MpcProblem((*base.terms, base.terms[3])).qp(pred)


@dataclass(frozen=True)
class IncrementSize:
    """A cost the package does not have: weight * ||z||^2 on the scaled increments."""

    weight: float
    reads = ()

    def part(self, pred: Prediction) -> Part:
        return Part(H=2.0 * self.weight * np.eye(pred.n * pred.Nu))


def _rescaled(problem: MpcProblem) -> MpcProblem:
    """Lambda x 10 and a new term, through the public definition."""
    lam = problem.term(IncrementCost).lam
    return problem.with_term(IncrementCost(10.0 * lam)).with_term(IncrementSize(50.0))


@pytest.mark.parametrize(
    ("controller", "mode", "engine"),
    [("mpc", "initial", FixedModelMpc), ("mpc", "current", VaryingModelMpc), ("mpc", "predicted", VaryingModelMpc),
     ("hybrid", "initial", FixedModelMpc), ("hybrid", "predicted", VaryingModelMpc)],
)  # fmt: skip
def test_a_term_changed_in_the_definition_moves_every_engine_to_the_new_optimum(model, dyn, controller, mode,
                                                                                  engine):  # fmt: skip
    """Every engine (both linearisations, the hybrid's too) solves the changed problem: its
    step's QP carries the change (H grows by 2 x 9 Lambda_S + 2 x 50 I over the default's at
    the first step, same state), every step is the cold solve of that QP, and the run moves."""
    section = "mpc" if controller == "mpc" else "hybrid.mpc"
    ps = with_overrides(parameter_set("paper"), {f"{section}.linearisation": mode})
    sc = short_scenario("paper", 0.3)

    def make(problem=None):
        if controller == "mpc":
            return MpcController(dyn, ps.Ts, ps.mpc, problem=problem)
        return HybridController(dyn, ps.Ts, ps.hybrid, problem=problem)

    runs = []
    for problem in (None, _rescaled):
        ctrl = make(problem)
        assert isinstance(ctrl.mpc, engine)
        loop = ClosedLoop(model, ctrl, sc.trajectory(), sc.duration)
        first = None
        while not loop.done:
            loop.step()
            qp, sol = ctrl.mpc.step_qp(), ctrl.mpc.last_solution
            first = qp if first is None else first
            ref = solve_exact(qp, relax=ctrl.mpc.last_relaxation)
            assert sol.ok and ref.ok and sol.stage == ref.stage
            if sol.stage in ("hard", "relaxed"):
                np.testing.assert_allclose(sol.z, ref.z, atol=1e-7, rtol=0)
            else:
                np.testing.assert_allclose(sol.slack, ref.slack, atol=1e-6)
        runs.append((first, loop.log.tau_cmd.copy(), ctrl.mpc))
    (qp0, tau0, mpc), (qp1, tau1, _) = runs
    lam_s = np.tile(mpc.lam * mpc.tau_max**2, mpc.Nu)
    np.testing.assert_allclose(
        qp1.H - qp0.H, np.diag(2 * 9 * lam_s + 2 * 50.0), rtol=1e-9, atol=1e-9 * np.abs(qp0.H).max()
    )
    np.testing.assert_allclose(qp1.f, qp0.f, rtol=1e-12, atol=1e-12 * np.abs(qp0.f).max())
    assert np.abs(tau1 - tau0).max() > 1e-3


def test_tracking_weights_may_vary_along_the_horizon():
    """psi given per step (Np, n) weights each step's error: the Hessian is 2 Theta_S' Psi Theta_S."""
    Theta, y_free, q_ref, u_prev, tau, kw, (n, Np, Nu) = _random_step(5)
    psi = np.random.default_rng(5).uniform(1.0, 10.0, (Np, n))
    ThS = Theta * np.tile(tau, Nu)
    part = Tracking(psi).part(Prediction.evaluated(ThS, y_free, q_ref, u_prev, tau, Np, Nu))
    Psi = np.diag(psi.ravel())
    np.testing.assert_allclose(part.H, 2 * ThS.T @ Psi @ ThS, rtol=1e-12)
    np.testing.assert_allclose(part.F[:, 0], 2 * ThS.T @ Psi @ (y_free - q_ref).ravel(), rtol=1e-12)


def test_the_structured_gram_serves_only_weights_equal_over_the_horizon():
    """A prediction may carry the engine's structured product (``gram``: ThS' diag(w) ThS
    for weights w (n,) equal at every step). The tracking term asks it for 2 psi when psi is
    (n,), and never when psi is given per step (Np, n), whose Hessian it forms itself."""
    Theta, y_free, q_ref, u_prev, tau, kw, (n, Np, Nu) = _random_step(6)
    ThS = Theta * np.tile(tau, Nu)
    asked = []

    def gram(w):
        asked.append(np.array(w))
        return ThS.T @ np.diag(np.tile(w, Np)) @ ThS

    psi = np.array([3.0, 7.0])
    for given in (psi, (3.0, 7.0)):  # a plain sequence is taken as the array
        part = Tracking(given).part(Prediction.evaluated(ThS, y_free, q_ref, u_prev, tau, Np, Nu, gram))
        np.testing.assert_array_equal(asked.pop(), 2 * psi)
        np.testing.assert_allclose(part.H, 2 * ThS.T @ np.diag(np.tile(psi, Np)) @ ThS, rtol=1e-12)
    per_step = np.random.default_rng(6).uniform(1.0, 10.0, (Np, n))
    part = Tracking(per_step).part(Prediction.evaluated(ThS, y_free, q_ref, u_prev, tau, Np, Nu, gram))
    assert not asked, "a per-step psi has no gram"
    np.testing.assert_allclose(part.H, 2 * ThS.T @ np.diag(per_step.ravel()) @ ThS, rtol=1e-12)


def test_the_one_sided_form_measures_each_finite_side_as_the_two_sided_rows_do():
    """Each row of G' z - h - W theta is one finite side of the two-sided QP at theta:
    row - upper for an upper side, lower - row for a lower side (so each sign of a
    violation, not only whether z is feasible, is the same in both forms)."""
    rng = np.random.default_rng(11)
    Theta, _, _, _, tau, kw, (n, Np, Nu) = _random_step(4)
    m = 3
    Y, R, U = (rng.standard_normal((n * Np, m)), rng.standard_normal((n * Np, m)), rng.standard_normal((n, m)))
    problem = default_problem(**kw, slack_penalty=1e5, slack_quadratic=1e3)
    pqp = problem.parametric(Prediction(Theta * np.tile(tau, Nu), Y, R, U * 10.0, tau, Np, Nu))
    G1, h1, W1 = pqp.one_sided()
    for _ in range(3):
        th, z = rng.standard_normal(m), rng.standard_normal(n * Nu)
        at = pqp.at(th)
        rows = at.rows(z)
        up, dn = np.isfinite(at.upper), np.isfinite(at.lower)
        expected = np.concatenate([rows[up] - at.upper[up], at.lower[dn] - rows[dn]])
        got = G1 @ z - h1 - W1 @ th
        assert got.shape == expected.shape
        np.testing.assert_allclose(np.sort(got), np.sort(expected), rtol=1e-10, atol=1e-10)


@pytest.mark.parametrize("over", [{"mpc.linearisation": "initial"}, {"mpc.linearisation": "current"},
                                  {"mpc.soft_limits": "penalty"}], ids=["fixed", "varying", "penalty"])  # fmt: skip
def test_hard_output_rows_fail_the_steps_no_plan_keeps_and_change_nothing_else(model, dyn, over):
    """``OutputBounds(soft=False)``: on ``paper``, whose joint 4 starts outside Table 1, no
    plan keeps the rows, so every step fails with HARD_INFEASIBLE and falls back, in every
    engine and either soft-limit form, where the default problem's soft rows give way
    without a fallback; on ``limits``, which starts inside and stays feasible, the run is
    the exact soft limits' (which take the hard plan whenever one exists), the penalty
    form's included."""
    from dataclasses import replace

    from irp6_mj.control.mpc import HARD_INFEASIBLE, OutputBounds

    def hard(problem):
        return problem.with_term(replace(problem.term(OutputBounds), soft=False))

    ps = with_overrides(parameter_set("paper"), over)
    exact = with_overrides(ps, {"mpc.soft_limits": "exact"})
    for name, check in (("paper", "falls back"), ("limits", "as exact")):
        sc = short_scenario(name, 0.2)
        runs = []
        for params, problem in ((ps, hard), (exact, None)):
            ctrl = MpcController(dyn, ps.Ts, params.mpc, problem=problem)
            log = ClosedLoop(model, ctrl, sc.trajectory(), sc.duration).run()
            runs.append((ctrl.stats, log.tau_cmd))
        (st, tau), (st_exact, tau_exact) = runs
        assert st_exact.qp_fallbacks == 0  # the default problem's rows are soft
        if check == "falls back":
            assert st.qp_fallbacks == tau.shape[0]
            assert all(r.startswith(f"{HARD_INFEASIBLE} (") for r in st.fallback_reasons), set(st.fallback_reasons)
        else:
            assert st.qp_fallbacks == 0
            np.testing.assert_allclose(tau, tau_exact, rtol=0, atol=1e-6 * np.abs(tau_exact).max())


@pytest.mark.parametrize("scenario", ["paper", "limits"])
@pytest.mark.parametrize("over", [{}, {"mpc.linearisation": "current"}], ids=["fixed", "varying"])
def test_soft_limits_hard_is_the_default_problem_with_hard_output_rows(model, dyn, over, scenario):
    """``mpc.soft_limits = "hard"`` (the door from ``--set`` and parameter files) runs the
    default problem with ``OutputBounds(soft=False)`` on the same engine: the same commands
    and fallbacks as that problem given through ``problem=``, on ``paper`` (joint 4 starts
    outside Table 1: every step fails, HARD_INFEASIBLE) and on ``limits`` (hard plans at
    every step, no fallback)."""
    from dataclasses import replace

    from irp6_mj.control.mpc import OutputBounds

    def hard(problem):
        return problem.with_term(replace(problem.term(OutputBounds), soft=False))

    ps = with_overrides(parameter_set("paper"), over)
    by_param = with_overrides(ps, {"mpc.soft_limits": "hard"})
    sc = short_scenario(scenario, 0.2 if scenario == "paper" else 1.0)
    runs = []
    for params, problem in ((by_param, None), (ps, hard)):
        ctrl = MpcController(dyn, ps.Ts, params.mpc, problem=problem)
        assert ctrl.mpc.problem.term(OutputBounds).soft is False
        log = ClosedLoop(model, ctrl, sc.trajectory(), sc.duration).run()
        runs.append((ctrl.stats, log.tau_cmd, type(ctrl.mpc)))
    (st, tau, engine), (st_hard, tau_hard, engine_hard) = runs
    assert engine is engine_hard  # the engine of the same linearisation (the fixed model's for "initial")
    assert st.qp_fallbacks == st_hard.qp_fallbacks == (tau.shape[0] if scenario == "paper" else 0)
    assert scenario == "paper" or st.qp_solves > 0  # on limits, hard plans that the solver makes
    assert st.fallback_reasons == st_hard.fallback_reasons
    np.testing.assert_array_equal(tau, tau_hard)


@pytest.mark.parametrize("mode", ["initial", "predicted"])
def test_the_hybrids_wrist_keeps_hard_output_rows_too(model, dyn, mode):
    """The hybrid's MPC takes the same problem: with hard output rows its steps on ``limits``
    (T_ref = 0) that no plan can keep (the PD joints' coupling pushes the wrist) fail in the
    solve, in either engine, and fall back, where the default soft rows give way without a
    fallback."""
    from dataclasses import replace

    from irp6_mj.control.mpc import HARD_INFEASIBLE, OutputBounds

    def hard(problem):
        return problem.with_term(replace(problem.term(OutputBounds), soft=False))

    ps = with_overrides(parameter_set("paper"), {"hybrid.mpc.T_ref": 0.0, "hybrid.mpc.linearisation": mode})
    sc = short_scenario("limits", 1.0)
    stats = []
    for problem in (None, hard):
        ctrl = HybridController(dyn, ps.Ts, ps.hybrid, problem=problem)
        ClosedLoop(model, ctrl, sc.trajectory(), sc.duration).run()
        stats.append(ctrl.stats)
    assert stats[0].qp_fallbacks == 0 and stats[1].qp_fallbacks > 0
    assert all(r.startswith(f"{HARD_INFEASIBLE} (") for r in stats[1].fallback_reasons)


@dataclass(frozen=True)
class LinearCost:
    """A cost the package does not have: (F theta + c)' z, reading the free response
    (``dynamic``) or nothing but the shapes."""

    F: np.ndarray
    c: np.ndarray
    dynamic: bool = True

    @property
    def reads(self) -> tuple[str, ...]:
        return ("y_free",) if self.dynamic else ()

    def part(self, pred: Prediction) -> Part:
        return Part(F=self.F, c=self.c)


def test_the_builder_sums_every_terms_linear_part_and_constant():
    """F and c of the parametric QP are the sums over all terms, those that read only the
    shapes and those that read the step's data, however many give one; f = F theta + c."""
    rng = np.random.default_rng(11)
    Theta, _, _, _, tau, kw, (n, Np, Nu) = _random_step(4)
    m, nU = 2, n * Nu
    Y, R, U = rng.standard_normal((n * Np, m)), rng.standard_normal((n * Np, m)), rng.standard_normal((n, m))
    pred = Prediction(Theta * np.tile(tau, Nu), Y, R, U, tau, Np, Nu)
    base = default_problem(**kw, slack_penalty=1e5, slack_quadratic=1e3)
    extra = [LinearCost(rng.standard_normal((nU, m)), rng.standard_normal(nU), dynamic=d) for d in (False, True, True)]
    own = base.parametric(pred)
    for k in range(1, len(extra) + 1):
        pqp = MpcProblem((*base.terms, *extra[:k])).parametric(pred)
        np.testing.assert_allclose(pqp.F, own.F + sum(t.F for t in extra[:k]), rtol=1e-14, atol=1e-14)
        np.testing.assert_allclose(pqp.c, own.c + sum(t.c for t in extra[:k]), rtol=1e-14, atol=1e-14)
        th = rng.standard_normal(m)
        np.testing.assert_allclose(pqp.linear(th), pqp.F @ th + pqp.c, rtol=1e-14, atol=1e-14)
        np.testing.assert_allclose(pqp.linear(), pqp.F[:, 0] + pqp.c, rtol=1e-14, atol=1e-14)
    only = MpcProblem((*base.terms, extra[1], extra[2]))  # two step terms with c, nothing static
    np.testing.assert_allclose(only.parametric(pred).c, extra[1].c + extra[2].c, rtol=1e-14)


class Outputs:
    """Output rows whose bounds the test sets: ``lo`` and ``hi`` handed back as they are
    (the same writable arrays, which the test may rewrite) or, with ``fresh``, as new
    read-only copies at every step."""

    reads = ("ThS", "y_free")

    def __init__(self, lo: np.ndarray, hi: np.ndarray, fresh: bool = False) -> None:
        self.lo, self.hi, self.fresh = lo, hi, fresh

    def part(self, pred: Prediction) -> Part:
        lo, hi = self.lo, self.hi
        if self.fresh:
            lo, hi = lo.copy(), hi.copy()
            lo.flags.writeable = hi.flags.writeable = False
        return Part(rows=Rows("outputs", pred.ThS, pred.y_free, lo, hi))


def test_constant_parts_are_built_once_per_shape_and_changed_bounds_are_read_at_every_step():
    """Steps of one shape share the parts that read only the shapes (the same read-only
    increment rows) and, while every bound is the same read-only array, the same stacked
    read-only bounds; bounds rewritten in place, or new at every step, are stacked anew
    each step; another shape gets its own parts."""
    Theta, y_free, q_ref, u_prev, tau, kw, (n, Np, Nu) = _random_step(2)
    base = default_problem(**kw, slack_penalty=1e5, slack_quadratic=1e3)
    ThS = Theta * np.tile(tau, Nu)

    def pred(scale: float = 1.0, Nu_: int = Nu) -> Prediction:
        return Prediction.evaluated(ThS[:, : n * Nu_], scale * y_free, q_ref, u_prev, tau, Np, Nu_)

    a, b = base.parametric(pred()), base.parametric(pred(2.0))
    assert a.rows[0] is b.rows[0] and not a.rows[0].lo.flags.writeable and not a.rows[0].hi.flags.writeable
    assert a.lo is b.lo and a.hi is b.hi and not a.lo.flags.writeable and not a.hi.flags.writeable
    other = base.parametric(pred(Nu_=Nu - 1))  # another shape: its own rows, its own stacking
    assert other.H.shape == (n * (Nu - 1),) * 2 and other.lo.size == 2 * n * (Nu - 1) + n * Np
    np.testing.assert_array_equal(base.parametric(pred()).lo, a.lo)

    lo, hi = -np.ones(n * Np), np.ones(n * Np)
    for fresh in (False, True):
        mine = Outputs(lo.copy(), hi.copy(), fresh)
        problem = MpcProblem(tuple(t for t in base.terms if not isinstance(t, OutputBounds)) + (mine,))
        first = problem.parametric(pred())
        assert first.hi[-1] == 1.0
        mine.hi[:] = 2.0  # in place (fresh: copied at the next step)
        mine.lo[-1] = -3.0
        again = problem.parametric(pred())
        assert again.hi[-1] == 2.0 and again.lo[-1] == -3.0, fresh


def test_linear_map_refuses_a_function_that_is_not_linear_and_term_names_a_missing_type():
    """linear_map(fn) reads the columns fn(e_i) only of a linear fn: f(0) != 0 is refused
    with what it needs; a problem asked for a term type it lacks raises KeyError with the
    type's name."""
    from irp6_mj.control.mpc.problem import linear_map

    np.testing.assert_array_equal(linear_map(lambda x: 2.0 * x[::-1], 3), 2.0 * np.eye(3)[::-1])
    with pytest.raises(ValueError) as err:
        linear_map(lambda x: x + 1.0, 3)
    assert str(err.value) == "linear_map needs a linear function (f(0) = 0)"
    _, _, _, _, _, kw, _ = _random_step(0)
    with pytest.raises(KeyError) as err:
        default_problem(**kw, slack_penalty=1e5, slack_quadratic=1e3).term(IncrementSize)
    assert err.value.args == ("IncrementSize",)

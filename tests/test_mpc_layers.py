"""The MPC's model and QP layers on planted problems: the least-violation stages started
from the joints in play (growth, its tolerance, the problems handed to the backends), the
inputs a plan holds, and the inverse inertias of the linearisation."""

from __future__ import annotations

import subprocess
import sys
from collections.abc import Hashable
from dataclasses import replace
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

import irp6_mj
from irp6_mj.control.mpc import build_mpc
from irp6_mj.control.mpc.backends import QpSolution
from irp6_mj.control.mpc.condensed import CondensedQp
from irp6_mj.control.mpc.linearisation import Linearisation
from irp6_mj.control.mpc.soft_limits import ROW_TOL, SlackQp, StageSolvers, solve_least_violation
from irp6_mj.control.sets import parameter_set
from irp6_mj.model.dynamics import MujocoDynamics
from irp6_mj.simulation.scenarios import get_scenario


class _Log(StageSolvers):
    """StageSolvers that logs each solve's key and problem size (unknowns, rows), and
    refuses more solves than the stages can need (each round adds a joint)."""

    def __init__(self, n: int) -> None:
        super().__init__("active-set")
        self.limit = 2 * (n + 1)
        self.log: list[tuple[Hashable, int, int]] = []

    def solve(self, key: Hashable, problem: SlackQp | CondensedQp) -> QpSolution:
        assert len(self.log) < self.limit, f"the stages do not end: {self.log}"
        self.log.append((key, problem.H.shape[0], problem.A.shape[0]))
        return super().solve(key, problem)


def _two_joints(f1: float, y1_max: float) -> CondensedQp:
    """n = 2, Np = Nu = 1, decoupled: min z0^2 + z1^2 + f1 z1, |z| <= 5; joint 0's input row
    z0 >= 1 and its output z0 <= 0.5 (least violation 0.5, at z0 = 1); joint 1's output
    z1 <= ``y1_max``, its input row free."""
    eye = np.eye(2)
    return CondensedQp(H=2.0 * eye, f=np.array([0.0, f1]), A=np.vstack([eye, eye]),
                       lower=np.array([-5.0, -5.0, 1.0, -5.0, -10.0, -10.0]),
                       upper=np.array([5.0, 5.0, 5.0, 5.0, 0.5, y1_max]), n=2, Np=1, Nu=1)  # fmt: skip


def test_stage_two_breaking_a_dropped_row_grows_its_sides():
    """From joint 0 (both sides, flat side indices 0 and 2 of (2, n)): stage 1's plan
    (z1 = 0) meets z1 <= 1, stage 2's (z1 = 2, its tracking optimum) breaks it, so joint 1's
    upper side (index 1) joins stage 2 alone (stage 1's answer stands) and gives the hand
    answer z = (1, 1), slack (0.5, 0), least (0.5, 0)."""
    qp = _two_joints(-4.0, 1.0)
    st = _Log(2)
    sol = solve_least_violation(qp, stages=st, joints=np.array([0]))
    assert st.log == [(("1", 0, 2), 3, 4), (("2", 0, 2), 3, 4), (("2", 0, 1, 2), 4, 5)]
    assert sol.ok and sol.stage == "least violation"
    np.testing.assert_allclose(sol.z, [1.0, 1.0], rtol=0, atol=1e-9)
    np.testing.assert_allclose(sol.slack, [0.5, 0.0], rtol=0, atol=1e-9)
    np.testing.assert_allclose(sol.least, [0.5, 0.0], rtol=0, atol=1e-7)
    assert sol.lam.shape == (4 + 2 + 3,)  # [z; s] bounds, input rows, the three output rows in play
    np.testing.assert_array_equal(st.hints["1"], [[True, False], [True, False]])  # what stage 1 needed
    np.testing.assert_array_equal(st.hints["2"], [[True, True], [False, False]])  # both upper rows active


def test_restricted_stages_solve_the_joints_in_play_only():
    """With joints = (0,) both stages get [z (2); s_0] and the rows [inputs (2); y_0 - s_0;
    y_0 + s_0]; a plan that meets the dropped row ends there, its multipliers those rows'."""
    qp = _two_joints(0.0, 1.0)
    st = _Log(2)
    sol = solve_least_violation(qp, stages=st, joints=[0])
    assert st.log == [(("1", 0, 2), 3, 4), (("2", 0, 2), 3, 4)]
    np.testing.assert_allclose(sol.z, [1.0, 0.0], rtol=0, atol=1e-9)
    np.testing.assert_allclose(sol.least, [0.5, 0.0], rtol=0, atol=1e-7)
    assert sol.lam.shape == (3 + 4,)


def test_a_dropped_row_met_to_row_tol_counts_as_met():
    """z1 <= -ROW_TOL, and both stages' plans from joint 0 put z1 at 0: a violation of
    ROW_TOL exactly, which counts as met, so joint 1 never joins (slack and least ROW_TOL)."""
    qp = _two_joints(0.0, -ROW_TOL)
    st = _Log(2)
    sol = solve_least_violation(qp, stages=st, joints=np.array([0]))
    assert [k for k, _, _ in st.log] == [("1", 0, 2), ("2", 0, 2)]
    assert sol.z[1] == 0.0
    assert sol.slack[1] == ROW_TOL and sol.least[1] == ROW_TOL
    np.testing.assert_allclose(sol.slack[0], 0.5, rtol=0, atol=1e-9)


def test_no_joint_in_play_starts_from_the_input_rows():
    """joints = () (a list, no dtype): stage 1 on the input rows alone puts z0 at 1, which
    breaks joint 0's upper row; that side joins, stage 2 starts from it (the side stage 1's
    plan crosses), and the stages give the full answer."""
    qp = _two_joints(0.0, 1.0)
    st = _Log(2)
    sol = solve_least_violation(qp, stages=st, joints=[])
    assert st.log == [(("1",), 2, 2), (("1", 0), 3, 3), (("2", 0), 3, 3)]  # the empty set has a key of its own
    full = solve_least_violation(qp)
    np.testing.assert_allclose(sol.z, full.z, rtol=0, atol=1e-9)
    np.testing.assert_allclose(sol.slack, [0.5, 0.0], rtol=0, atol=1e-9)
    np.testing.assert_allclose(sol.least, [0.5, 0.0], rtol=0, atol=1e-7)


def test_stage_two_starts_where_it_needed_to_be_last_time():
    """A second solve with the same stages: stage 2 starts from the sides active in its last
    plan (both upper sides), so it needs no growth this time: one stage-2 solve."""
    qp = _two_joints(-4.0, 1.0)
    st = _Log(2)
    first = solve_least_violation(qp, stages=st, joints=np.array([0]))
    st.log.clear()
    again = solve_least_violation(qp, stages=st, joints=np.array([0]))
    assert [k for k, _, _ in st.log] == [("1", 0, 2), ("2", 0, 1, 2)]
    np.testing.assert_allclose(again.z, first.z, rtol=0, atol=1e-9)


def test_stage_two_hint_is_the_active_sides_only():
    """Every side in play, only joint 0's upper limit active (z0 = 0.5 + s against z0 >= 1 by
    its input row; z1 = 0 inside its limit): the hint is that side alone. Mirrored (every
    sign flipped), joint 0's lower limit alone."""
    qp = _two_joints(0.0, 1.0)
    st = _Log(2)
    solve_least_violation(qp, stages=st)
    np.testing.assert_array_equal(st.hints["2"], [[True, False], [False, False]])
    mirrored = qp._replace(lower=-qp.upper, upper=-qp.lower)
    st = _Log(2)
    sol = solve_least_violation(mirrored, stages=st)
    np.testing.assert_allclose(sol.least, [0.5, 0.0], rtol=0, atol=1e-7)
    np.testing.assert_array_equal(st.hints["2"], [[False, False], [True, False]])


def test_no_joint_in_play_grown_to_every_joint_is_the_full_least_violation():
    """joints = (): stage 1's plan z = (1, 0) breaks both joints' rows (z1 <= -1), both
    join, and the least violation is the full one, (0.5, 0): z1 = -1 keeps joint 1's limit."""
    qp = _two_joints(0.0, -1.0)
    sol = solve_least_violation(qp, stages=_Log(2), joints=[])
    np.testing.assert_allclose(sol.least, [0.5, 0.0], rtol=0, atol=1e-7)


# ----------------------------------------------------------------------------- planned inputs
def test_planned_inputs_of_a_one_step_control_horizon_hold_the_input(model):
    """Nu = 1: the plan has only the applied increment, so every step k+1 .. k+Np holds
    u(k), the input the step returned."""
    ps = parameter_set("paper")
    wrist = (3, 4, 5)
    p = replace(ps.hybrid.mpc, Nu=1, Np=6, linearisation="initial").validated(wrist, "hybrid.mpc")
    mpc = build_mpc(MujocoDynamics(model), ps.Ts, p, wrist)
    mpc.set_reference(np.tile(np.linspace(-0.2, 0.2, 6), (20, 1)))
    mpc.reset_state(np.array([5.0, -3.0, 2.0]))
    u = mpc.step(0, np.zeros(6), np.zeros(6))
    filler = np.full((mpc.Np, mpc.n), np.nan)  # freed memory that np.empty may hand out next
    del filler
    np.testing.assert_array_equal(mpc.planned_inputs(), np.tile(u, (mpc.Np, 1)))


# ----------------------------------------------------------------------------- linearisation
class _FixedTerms:
    """Dynamics terms that are the same at every state: M and b given."""

    def __init__(self, M: np.ndarray, b: np.ndarray) -> None:
        self.M, self.b = M, b
        self.model = SimpleNamespace(nv=M.shape[0])

    def mass_and_bias(self, q: np.ndarray, qd: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return self.M.copy(), self.b.copy()

    def mass_and_bias_into(self, q: np.ndarray, qd: np.ndarray, M: np.ndarray, b: np.ndarray) -> None:
        M[:], b[:] = self.M, self.b


@pytest.mark.parametrize("joints", [(0, 1, 2), (0, 2)])
def test_an_inertia_not_positive_definite_is_inverted_all_the_same(joints: tuple[int, ...]):
    """An indefinite symmetric M (the compiled Cholesky inverse refuses it): Minv_s is its
    inverse still, for every joint and for a subset, at each evaluation point."""
    M = np.array([[1.0, 2.0, 0.0], [2.0, 1.0, 0.0], [0.0, 0.0, 3.0]])  # eigenvalues -1, 3, 3
    b = np.array([0.1, 0.2, 0.3])
    lin = Linearisation(_FixedTerms(M, b), np.array(joints), 8, "predicted", 2)
    model = lin.at(np.zeros((2, 2, 3)))
    ix = np.ix_(joints, joints)
    for s in range(2):
        np.testing.assert_array_equal(model.M_s[s], M[ix])
        np.testing.assert_allclose(model.Minv_s[s] @ M[ix], np.eye(len(joints)), rtol=0, atol=1e-12)
    if joints == (0, 2):
        np.testing.assert_allclose(model.Minv_s[0], [[1.0, 0.0], [0.0, 1.0 / 3.0]], rtol=0, atol=1e-15)
    else:
        np.testing.assert_allclose(model.Minv_s[0][:2, :2], [[-1 / 3, 2 / 3], [2 / 3, -1 / 3]], rtol=0, atol=1e-15)
    np.testing.assert_array_equal(model.bias_s, np.tile(b[list(joints)], (2, 1)))


def test_the_fixed_model_never_imports_the_compiled_kernels():
    """An ``"initial"`` Linearisation leaves the numba kernels unimported (a fresh
    interpreter); a ``"current"`` one imports them."""
    code = (
        "import sys\n"
        "import numpy as np\n"
        "from irp6_mj.control.mpc.linearisation import Linearisation\n"
        "from irp6_mj.model.dynamics import MujocoDynamics\n"
        "from irp6_mj.model.mjcf import load_model\n"
        "dyn = MujocoDynamics(load_model())\n"
        "Linearisation(dyn, np.arange(3, 6), 10, 'initial', 1)\n"
        "print('irp6_mj.control.mpc.kernels' in sys.modules)\n"
        "Linearisation(dyn, np.arange(3, 6), 10, 'current', 1)\n"
        "print('irp6_mj.control.mpc.kernels' in sys.modules)\n"
    )
    root = Path(irp6_mj.__file__).parents[1]  # this package, not another installed copy
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, timeout=60, cwd=root)
    assert out.stdout.split() == ["False", "True"]


@pytest.mark.parametrize(
    ("soft", "mode", "known", "engine"),
    [("exact", "initial", False, "FixedModelMpc"), ("exact", "initial", True, "VaryingModelMpc"),
     ("exact", "current", False, "VaryingModelMpc"), ("exact", "predicted", True, "VaryingModelMpc"),
     ("penalty", "initial", False, "VaryingModelMpc"), ("penalty", "current", True, "VaryingModelMpc")],
)  # fmt: skip
def test_build_mpc_picks_the_engine_and_hands_it_the_set_up(model, soft, mode, known, engine):
    """build_mpc: the fixed-model engine for the paper's set-up, the varying-model one for a
    model evaluated every step or a known torque, the plain engine for the fixed penalty;
    each with the dynamics, period, parameters and joints it was given (and the default
    takes no known torque)."""
    from irp6_mj.control.mpc import FixedModelMpc, VaryingModelMpc

    dyn = MujocoDynamics(model)
    wrist = (3, 4, 5)
    p = replace(parameter_set("paper").hybrid.mpc, soft_limits=soft, linearisation=mode).validated(wrist, "hybrid.mpc")
    mpc = build_mpc(dyn, 0.02, p, wrist, known_torque=known) if known else build_mpc(dyn, 0.02, p, wrist)
    assert type(mpc) is {"FixedModelMpc": FixedModelMpc, "VaryingModelMpc": VaryingModelMpc}[engine]
    assert mpc.Ts == 0.02 and mpc.params is p and mpc.joints.tolist() == [3, 4, 5] and mpc.nv == 6
    mpc.set_reference(np.zeros((3, 6)))
    u = mpc.step(0, np.zeros(6), np.zeros(6))
    assert u.shape == (3,) and np.all(np.isfinite(u))


def test_fast_engine_starts_the_stages_from_its_row_sets_sides(model, monkeypatch):
    """FixedModelMpc hands the stages after an infeasible hard QP the (side, joint) pairs its
    row sets had in play, as a (2, n) mask: at the paper's start joint 4's lower side among
    them, not every side; the answer is the full stages' all the same."""
    from irp6_mj.control.mpc import fixed as fast

    seen = []
    real = fast.solve_relaxed

    def spy(qp, relax, *args, **kw):
        seen.append((qp, kw.get("sides")))
        return real(qp, relax, *args, **kw)

    monkeypatch.setattr(fast, "solve_relaxed", spy)
    ps = parameter_set("paper")
    mpc = build_mpc(MujocoDynamics(model), ps.Ts, ps.mpc, range(6))
    assert isinstance(mpc, fast.FixedModelMpc)
    sc = get_scenario("paper")
    ref = sc.trajectory()(ps.Ts * np.arange(60))
    mpc.set_reference(ref.q, ref.qd)
    mpc.reset_state(MujocoDynamics(model).gravity(sc.q_start))
    mpc.step(0, sc.q_start, np.zeros(6))
    assert seen, "the paper's start needs the relaxed limits"
    qp, sides = seen[0]
    assert sides.shape == (2, 6) and sides.dtype == bool and sides[1, 3] and not sides.all()
    full = real(qp, mpc.last_relaxation)
    np.testing.assert_allclose(mpc.last_solution.z, full.z, rtol=0, atol=1e-7)

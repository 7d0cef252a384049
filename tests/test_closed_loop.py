"""The closed loop: physics-step convergence, saturation, determinism, divergence."""

from __future__ import annotations

import copy
import json
import warnings

import mujoco
import numpy as np
import pytest
from conftest import without_timing

from irp6_mj.control import CONTROLLERS, make_controller
from irp6_mj.control.base import Controller
from irp6_mj.control.sets import parameter_set
from irp6_mj.errors import ParameterError, StateError
from irp6_mj.model.dynamics import MujocoDynamics
from irp6_mj.model.limits import IRP6_LIMITS
from irp6_mj.model.mjcf import load_model
from irp6_mj.model.params import PAPER
from irp6_mj.simulation.closed_loop import ClosedLoop
from irp6_mj.simulation.runner import run
from irp6_mj.simulation.scenarios import get_scenario

CONVERGENCE_CASES = [(c, "paper") for c in CONTROLLERS if c != "hybrid"] + [(c, "tuned") for c in CONTROLLERS]


@pytest.mark.slow
@pytest.mark.parametrize(("controller", "params"), CONVERGENCE_CASES)
@pytest.mark.parametrize("scenario", ["paper", "limits"])
def test_physics_timestep_converged(controller, params, scenario):
    """Halving the physics step changes no joint's RMS tracking error by more than 1 %.

    The hybrid runs with the tuned gains only: the paper's kp3 = 20000 (omega_n Ts = 1.4)
    drives joints 2-3 into bang-bang chatter between the torque limits, whose RMS error
    changes by 10-20 % under any perturbation, the physics step included (REPRODUCTION.md).
    """
    coarse = load_model()
    fine = load_model()
    fine.opt.timestep = coarse.opt.timestep / 2
    a = np.array(run(controller, scenario, params, plant=coarse).metrics["rms_error_rad"])
    b = np.array(run(controller, scenario, params, plant=fine).metrics["rms_error_rad"])
    np.testing.assert_allclose(a, b, rtol=0.01, atol=1e-6)


@pytest.mark.parametrize("controller", ["ctc-pd", "computed-torque"])
def test_applied_torque_within_eq5_and_saturation_recorded(controller):
    result = run(controller, "limits")
    log, m = result.log, result.metrics
    assert np.all(np.abs(log.tau) <= PAPER.torque_limit + 1e-9)
    saturated = np.abs(log.tau_cmd) > PAPER.torque_limit
    np.testing.assert_allclose(m["saturation_fraction"], saturated.mean(axis=0))
    assert max(m["saturation_fraction"]) > 0, "the limits scenario asks for more than eq. 5"
    np.testing.assert_allclose(log.tau[saturated], np.sign(log.tau_cmd[saturated]) * np.broadcast_to(
        PAPER.torque_limit, log.tau.shape)[saturated])  # fmt: skip


@pytest.mark.parametrize("controller", CONTROLLERS)
def test_two_identical_runs_give_identical_metrics(controller):
    a, b = run(controller, "limits").metrics, run(controller, "limits").metrics
    assert without_timing(a) == without_timing(b)


def test_log_shapes_and_metric_keys():
    result = run("ctc-pd", "paper")
    log, m = result.log, result.metrics
    sc = get_scenario("paper")
    K = int(round(sc.duration / 0.01))
    assert log.t.shape == (K,) and log.q.shape == (K, 6) and log.tau_cmd.shape == (K, 6)
    np.testing.assert_allclose(log.q[0], sc.q_start)
    for key in ("rms_error_rad", "max_error_rad", "final_error_rad", "overshoot_rad", "max_abs_torque_nm",
                "saturation_fraction", "limit_violation_max_rad", "limit_violation_time_s"):  # fmt: skip
        assert len(m[key]) == 6 and all(np.isfinite(m[key])), key
    for key in ("controller", "scenario", "status", "duration_s", "controller_time_us", "controller_time_total_s",
                "wall_time_s", "qp_fallbacks"):  # fmt: skip
        assert key in m, key
    assert set(m["controller_time_us"]) == {"median", "p99"}
    json.dumps(m, allow_nan=False)
    # q_int(4) = -pi lies pi/2 outside Table 1: the violation is measured against Table 1.
    assert m["limit_violation_max_rad"][3] >= np.pi / 2 - 1e-12
    assert m["limit_violation_time_s"][3] > 0


class _NanAfter(Controller):
    name = "nan-after"

    def __init__(self, dynamics, Ts, k_bad, bad=np.nan):
        super().__init__(dynamics, Ts)
        self.k_bad, self.bad = k_bad, bad

    def compute(self, k, q, qd):
        return np.full(6, self.bad) if k >= self.k_bad else np.zeros(6)


class _Explode(Controller):
    name = "explode"

    def compute(self, k, q, qd):
        return 1e7 * np.sign(qd + 1e-3)


def test_divergence_stops_the_run_without_nan(model):
    sc = get_scenario("paper")
    loop = ClosedLoop(model, _NanAfter(MujocoDynamics(model), 0.01, 7), sc.trajectory(), 1.0)
    log = loop.run()
    assert loop.status == "diverged" and "non-finite torque" in loop.diverged_reason
    assert log.t.size == 7 and np.all(np.isfinite(log.tau_cmd))

    unlimited = load_model()
    unlimited.actuator_ctrllimited[:] = 0
    loop = ClosedLoop(unlimited, _Explode(MujocoDynamics(unlimited, limits=IRP6_LIMITS), 0.01), sc.trajectory(), 2.0)
    log = loop.run()
    assert loop.status == "diverged"
    for field in ("q", "qd", "tau", "tau_cmd", "q_final", "qd_final"):
        assert np.all(np.isfinite(getattr(log, field))), field


def test_stepping_matches_run(model):
    params = parameter_set("paper")
    sc = get_scenario("paper")

    def loop():
        return ClosedLoop(model, make_controller("ctc-pd", MujocoDynamics(model), params), sc.trajectory(), 0.5)

    whole = loop().run()
    stepped = loop()
    while not stepped.done:
        stepped.step(7)
    np.testing.assert_array_equal(whole.q, stepped.log.q)
    np.testing.assert_array_equal(whole.q_final, stepped.log.q_final)


def test_bad_duration(model):
    ctrl = make_controller("ctc-pd", MujocoDynamics(model), parameter_set("paper"))
    with pytest.raises(ParameterError, match="duration must be a positive number"):
        ClosedLoop(model, ctrl, get_scenario("paper").trajectory(), 0.0)


@pytest.mark.parametrize(
    ("q0", "qd0", "message"),
    [(np.full(6, np.nan), None, r"q0 must be finite"),
     (None, np.array([0, 0, np.inf, 0, 0, 0]), r"qd0 must be finite"),
     (np.zeros(5), None, r"q0 must have shape \(6,\)")],
)  # fmt: skip
def test_a_bad_initial_state_is_refused(model, q0, qd0, message: str) -> None:
    """A non-finite start is refused (MuJoCo would silently reset it to the home pose and the
    run would report ok)."""
    ctrl = _Recorder(MujocoDynamics(model), 0.01)
    with pytest.raises(StateError, match=message):
        ClosedLoop(model, ctrl, get_scenario("paper").trajectory(), 0.1, q0=q0, qd0=qd0)


# ---------------------------------------------------------------- the loop's bookkeeping, pinned
class _Recorder(Controller):
    """A controller that commands ``tau`` and records every call it gets."""

    def __init__(self, dyn, Ts, tau=None, iterations=None):
        super().__init__(dyn, Ts)
        self.tau = np.zeros(6) if tau is None else np.asarray(tau, float)
        self.iterations = iterations
        self.calls, self.resets = [], []

    def reset(self, ref, q, qd, u_prev=None):
        super().reset(ref, q, qd, u_prev)
        self.resets.append((ref.q.shape[0], q.copy(), qd.copy(), None if u_prev is None else u_prev.copy()))

    def compute(self, k, q, qd):
        self.calls.append((k, q.copy(), qd.copy()))
        if self.iterations is not None and k % 2 == 0:
            self.stats.qp_iterations.append(self.iterations + k)
        return self.tau.copy()


def test_sub_steps_duration_and_initial_state(model):
    fine = load_model()
    fine.opt.timestep = 0.003
    sc = get_scenario("limits")
    q0, qd0 = sc.q_start + 0.01, np.full(6, 0.2)
    loop = ClosedLoop(fine, _Recorder(MujocoDynamics(fine), 0.01), sc.trajectory(), 0.237, q0=q0, qd0=qd0)
    assert loop.n_sub == 4 and loop.model.opt.timestep == pytest.approx(0.0025) and fine.opt.timestep == 0.003
    assert loop.n_steps == 24 and loop.duration == pytest.approx(0.24)
    np.testing.assert_array_equal(loop.data.qpos, q0)
    np.testing.assert_array_equal(loop.data.qvel, qd0)
    ((n_ref, q, qd, u_prev),) = loop.controller.resets
    assert n_ref == 25 and u_prev is None  # K + horizon + 1 reference samples; no torque before k = 0
    np.testing.assert_array_equal(q, q0)
    np.testing.assert_array_equal(qd, qd0)
    exact = ClosedLoop(model, _Recorder(MujocoDynamics(model), 0.01), sc.trajectory(), 0.05)
    assert exact.n_sub == 2 and exact.model.opt.timestep == pytest.approx(0.005)


def test_sensor_sees_the_plant_and_the_controller_sees_the_sensor(model):
    seen = []

    def sensor(k, q, qd):
        seen.append((k, q.copy(), qd.copy()))
        return q + 0.1 * k, qd - 1.0

    sc = get_scenario("limits")
    ctrl = _Recorder(MujocoDynamics(model), 0.01, tau=np.full(6, 5.0))
    log = ClosedLoop(model, ctrl, sc.trajectory(), 0.1, sensor=sensor).run()
    assert [s[0] for s in seen] == list(range(10)) and [c[0] for c in ctrl.calls] == list(range(10))
    for (k, q, qd), (_, qc, qdc), q_log, qd_log in zip(seen, ctrl.calls, log.q, log.qd, strict=True):
        np.testing.assert_array_equal(q, q_log)  # the sensor reads the true state ...
        np.testing.assert_array_equal(qd, qd_log)
        np.testing.assert_allclose(qc, q_log + 0.1 * k)  # ... and the controller its output
        np.testing.assert_allclose(qdc, qd_log - 1.0)


def test_disturbance_is_applied_at_each_control_time(model):
    times = []

    def push(t):
        times.append(t)
        return np.array([0.0, 0.0, 0.0, 0.0, 0.0, 20.0])

    sc = get_scenario("limits")
    free = ClosedLoop(model, _Recorder(MujocoDynamics(model), 0.01), sc.trajectory(), 0.2).run()
    pushed = ClosedLoop(model, _Recorder(MujocoDynamics(model), 0.01), sc.trajectory(), 0.2, disturbance=push).run()
    np.testing.assert_allclose(times, 0.01 * np.arange(20), rtol=0, atol=1e-12)
    assert pushed.qd[-1, 5] - free.qd[-1, 5] > 0.1  # joint 6 pushed forward
    np.testing.assert_allclose(pushed.q[:, :5], free.q[:, :5], atol=0.05)


def test_log_records_commands_iterations_and_compute_time(model, tmp_path):
    sc = get_scenario("limits")
    ctrl = _Recorder(MujocoDynamics(model), 0.01, tau=np.array([1000.0, -10, 0, 0, 0, 99.0]), iterations=3)
    log = ClosedLoop(model, ctrl, sc.trajectory(), 0.06).run()
    np.testing.assert_array_equal(log.tau_cmd, np.tile([1000.0, -10, 0, 0, 0, 99.0], (6, 1)))
    np.testing.assert_array_equal(log.tau[:, 0], np.full(6, PAPER.torque_limit[0]))  # the actuator's clamp
    np.testing.assert_array_equal(log.qp_iterations, [3, 0, 5, 0, 7, 0])  # iterations of the steps that solved
    assert log.qp_iterations.dtype.kind == "i"
    assert np.all((log.compute_time >= 0) & (log.compute_time < 0.1))
    log.save(str(tmp_path / "log.npz"))
    saved = np.load(tmp_path / "log.npz")  # numpy's default: no pickled object in the file
    limits = {"joint_names", "torque_limit", "q_min", "q_max", "torque_rate_limit"}
    assert set(saved.files) == (set(log.__dict__) - {"limits"}) | limits  # the arrays, and the limits as arrays
    for name, value in log.__dict__.items():
        if name != "limits":
            np.testing.assert_array_equal(saved[name], value, err_msg=name)
    assert saved["joint_names"].tolist() == list(log.limits.names) == [f"j{i}" for i in range(1, 7)]
    for name in ("torque_limit", "q_min", "q_max", "torque_rate_limit"):
        np.testing.assert_array_equal(saved[name], getattr(log.limits, name), err_msg=name)


def test_attach_hands_over_the_last_torque_and_the_step_count(model):
    sc = get_scenario("limits")
    first = _Recorder(MujocoDynamics(model), 0.01)
    loop = ClosedLoop(model, first, sc.trajectory(), 0.2)
    loop.step(8)
    second = _Recorder(MujocoDynamics(model), 0.01)
    u = np.arange(6.0)
    loop.attach(second, u_prev=u)
    loop.run()
    ((n_ref, q, qd, u_prev),) = second.resets
    np.testing.assert_array_equal(u_prev, u)
    np.testing.assert_array_equal(q, loop.log.q[8])
    np.testing.assert_array_equal(qd, loop.log.qd[8])
    assert n_ref == 20 - 8 + 1 and [c[0] for c in second.calls] == list(range(12))  # k counts from the handover
    with pytest.raises(ParameterError, match="controller Ts = 0.005 s differs from the loop's 0.01 s"):
        loop.attach(_Recorder(MujocoDynamics(model), 0.005))


@pytest.mark.parametrize(
    ("kind", "reason"),
    [("nan", "controller returned a non-finite torque at t = 0.070 s"),
     ("inf", "controller returned a non-finite torque at t = 0.070 s"),
     ("fast", "state left |q| <= 50.0 rad, |qd| <= 100.0 rad/s at t = "),
     ("huge", "MuJoCo found non-finite accelerations at t = 0.010 s")],
)  # fmt: skip
def test_divergence_reasons_and_the_last_good_state(kind, reason):
    unlimited = load_model()
    unlimited.actuator_ctrllimited[:] = 0
    dyn = MujocoDynamics(unlimited, limits=IRP6_LIMITS)
    ctrl = {"nan": lambda: _NanAfter(dyn, 0.01, 7), "inf": lambda: _NanAfter(dyn, 0.01, 7, np.inf),
            "fast": lambda: _Recorder(dyn, 0.01, tau=[0, 0, 0, 0, 0, 3000.0]),
            "huge": lambda: _Explode(dyn, 0.01)}[kind]()  # fmt: skip
    loop = ClosedLoop(unlimited, ctrl, get_scenario("paper").trajectory(), 2.0)
    log = loop.run()
    assert loop.status == "diverged" and loop.diverged_reason.startswith(reason), loop.diverged_reason
    k = log.t.size
    assert 0 < k < loop.n_steps
    if kind == "fast":
        assert loop.diverged_reason == f"state left |q| <= 50.0 rad, |qd| <= 100.0 rad/s at t = {k * 0.01:.3f} s"
    # The last good state: the last recorded sample, both q and qd.
    np.testing.assert_array_equal(log.q_final, log.q[-1])
    np.testing.assert_array_equal(log.qd_final, log.qd[-1])
    loop.reset()
    assert loop.status == "ok" and loop.diverged_reason == "" and loop.k == 0


def test_log_time_base_and_sampling_on_a_hand_made_log():
    """duration = last t + Ts; sample interpolates q linearly, closes it with q_final at
    the duration, holds q_d after its last sample and clamps times outside the log."""
    from irp6_mj.simulation.run_log import RunLog

    t = np.array([0.0, 0.1, 0.2])
    q = np.array([[0.0] * 6, [1.0] * 6, [3.0] * 6]) * np.arange(1, 7)  # joint j scaled by j + 1
    q_d = np.array([[0.5] * 6, [1.5] * 6, [2.5] * 6]) * np.arange(1, 7)
    z = np.zeros((3, 6))
    log = RunLog(t=t, q=q, qd=z, q_d=q_d, qd_d=z, tau_cmd=z, tau=z, compute_time=np.zeros(3),
                 qp_iterations=np.zeros(3, dtype=np.int64), q_final=np.full(6, 7.0), qd_final=np.zeros(6))  # fmt: skip
    assert log.duration == pytest.approx(0.3)
    qs, qds = log.sample(np.array([0.0, 0.05, 0.15, 0.25, 0.3, 0.5, -1.0]))
    scale = np.arange(1, 7)
    np.testing.assert_allclose(qs[:, 0], [0.0, 0.5, 2.0, 3.0 + 0.5 * (7.0 - 3.0), 7.0, 7.0, 0.0])
    np.testing.assert_allclose(qs[1], 0.5 * scale)  # every joint interpolated
    np.testing.assert_allclose(qds[:, 0], [0.5, 1.0, 2.0, 2.5, 2.5, 2.5, 0.5])  # held after t = 0.2
    np.testing.assert_allclose(qds[2], 2.0 * scale)
    assert qs.shape == qds.shape == (7, 6)
    with pytest.raises(ParameterError, match="at least 2 samples"):
        _ = RunLog(t=t[:1], q=q[:1], qd=z[:1], q_d=q_d[:1], qd_d=z[:1], tau_cmd=z[:1], tau=z[:1],
               compute_time=np.zeros(1), qp_iterations=np.zeros(1, dtype=np.int64), q_final=q[0],
               qd_final=np.zeros(6)).duration  # fmt: skip


# ---------------------------------------------------------------- sub-steps, actuator, commands, decisions
def _step_like_the_loop(model: mujoco.MjModel, q0: np.ndarray, ctrls: list[np.ndarray], dt: float, n_sub: int):
    """States at the start of each period and after the last one, stepped here with MuJoCo."""
    m = copy.copy(model)
    m.opt.timestep = dt
    d = mujoco.MjData(m)
    d.qpos[:] = q0
    mujoco.mj_forward(m, d)
    states, forces = [], []
    for u in ctrls:
        states.append(d.qpos.copy())
        d.ctrl[:] = u
        mujoco.mj_step(m, d, n_sub)
        forces.append(d.actuator_force.copy())
    return np.array(states), d.qpos.copy(), np.array(forces)


@pytest.mark.parametrize("timestep", [0.01, 0.02])
def test_a_physics_step_of_ts_or_longer_gives_one_sub_step(timestep: float) -> None:
    """n_sub = 1 (at dt = Ts) when the model's timestep is Ts or longer: the log equals one
    MuJoCo step of Ts per period."""
    coarse = load_model()
    coarse.opt.timestep = timestep
    sc = get_scenario("limits")
    tau = np.array([30.0, -20, 10, 1, -1, 0.5])
    loop = ClosedLoop(coarse, _Recorder(MujocoDynamics(coarse), 0.01, tau=tau), sc.trajectory(), 0.05)
    assert loop.n_sub == 1 and loop.model.opt.timestep == pytest.approx(0.01)
    log = loop.run()
    states, final, _ = _step_like_the_loop(coarse, sc.q_start, [tau] * 5, 0.01, 1)
    np.testing.assert_allclose(log.q, states, rtol=0, atol=1e-12)
    np.testing.assert_allclose(log.q_final, final, rtol=0, atol=1e-12)


def test_the_actuator_model_sits_between_controller_and_plant(model) -> None:
    """The actuator gets (k, command) every period; the plant gets its output; the log keeps
    the command as tau_cmd and the plant's actuator force as tau (checked against stepping here)."""
    calls = []

    def actuator(k: int, tau: np.ndarray) -> np.ndarray:
        calls.append((k, tau.copy()))
        return 0.5 * tau + k

    sc = get_scenario("limits")
    tau = np.array([40.0, -30, 20, 2, -2, 1])
    log = ClosedLoop(model, _Recorder(MujocoDynamics(model), 0.01, tau=tau), sc.trajectory(), 0.06,
                     actuator=actuator).run()  # fmt: skip
    assert [c[0] for c in calls] == list(range(6))
    for _, seen in calls:
        np.testing.assert_array_equal(seen, tau)
    applied = [0.5 * tau + k for k in range(6)]
    states, final, forces = _step_like_the_loop(model, sc.q_start, applied, 0.005, 2)
    np.testing.assert_array_equal(log.tau_cmd, np.tile(tau, (6, 1)))
    np.testing.assert_allclose(log.tau, applied, rtol=0, atol=1e-12)
    np.testing.assert_allclose(log.tau, forces, rtol=0, atol=1e-12)
    np.testing.assert_allclose(log.q, states, rtol=0, atol=1e-12)
    np.testing.assert_allclose(log.q_final, final, rtol=0, atol=1e-12)


def test_a_finite_command_whose_norm_overflows_is_not_divergence(model) -> None:
    """1e155 N m is finite though its squared norm overflows: the loop checks entry-wise and
    runs on (an actuator model clips the command into the limits here)."""
    limit = PAPER.torque_limit
    sc = get_scenario("paper")
    ctrl = _Recorder(MujocoDynamics(model), 0.01, tau=[1e155, 0, 0, 0, 0, 0])
    loop = ClosedLoop(model, ctrl, sc.trajectory(), 0.05, actuator=lambda k, u: np.clip(u, -limit, limit))
    log = loop.run()
    assert loop.status == "ok" and log.t.size == 5
    np.testing.assert_array_equal(log.tau_cmd[:, 0], np.full(5, 1e155))
    np.testing.assert_array_equal(log.tau[:, 0], np.full(5, limit[0]))


class _Row(Controller):
    """Commands a (1, 6) row (a shape mju_norm refuses): zeros, then NaN from k_bad on."""

    name = "row"

    def __init__(self, dynamics: MujocoDynamics, Ts: float, k_bad: int) -> None:
        super().__init__(dynamics, Ts)
        self.k_bad = k_bad

    def compute(self, k: int, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        return np.full((1, 6), np.nan if k >= self.k_bad else 1.0)


def test_a_command_of_another_shape_is_checked_entry_wise(model) -> None:
    """A (1, 6) command is written row-wise while finite and stops the run once non-finite."""
    loop = ClosedLoop(model, _Row(MujocoDynamics(model), 0.01, 3), get_scenario("paper").trajectory(), 0.1)
    log = loop.run()
    assert loop.status == "diverged"
    assert loop.diverged_reason == "controller returned a non-finite torque at t = 0.030 s"
    np.testing.assert_array_equal(log.tau_cmd, np.ones((3, 6)))


def test_divergence_at_the_first_step_keeps_the_initial_state(model) -> None:
    """A non-finite command at k = 0: an empty log whose final state is (q0, qd0)."""
    sc = get_scenario("paper")
    qd0 = np.linspace(0.1, 0.6, 6)
    loop = ClosedLoop(model, _NanAfter(MujocoDynamics(model), 0.01, 0), sc.trajectory(), 0.1, qd0=qd0)
    log = loop.run()
    assert loop.status == "diverged" and log.t.size == 0 and loop.k == 0
    assert loop.diverged_reason == "controller returned a non-finite torque at t = 0.000 s"
    np.testing.assert_array_equal(log.q_final, sc.q_start)
    np.testing.assert_array_equal(log.qd_final, qd0)


def test_step_advances_one_period_by_default(model) -> None:
    loop = ClosedLoop(model, _Recorder(MujocoDynamics(model), 0.01), get_scenario("paper").trajectory(), 0.1)
    loop.step()
    assert loop.k == 1 and loop.time == pytest.approx(0.01) and len(loop.controller.calls) == 1
    loop.step(3)
    assert loop.k == 4


class _Overflow(Controller):
    """A law whose arithmetic overflows (numpy would warn) to an infinite command at k = 2."""

    name = "overflow"

    def compute(self, k: int, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
        return np.full(6, 1e300) * (1e300 if k >= 2 else 0.0)


def test_stepping_silences_numpy_floating_point_warnings(model) -> None:
    """The overflow of a diverging law is reported as divergence, not as a numpy warning."""
    loop = ClosedLoop(model, _Overflow(MujocoDynamics(model), 0.01), get_scenario("paper").trajectory(), 0.1)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        loop.step(5)
    assert loop.status == "diverged" and loop.diverged_reason.startswith("controller returned a non-finite torque")
    assert np.seterr()["over"] == "warn"  # the caller's setting is back


@pytest.mark.parametrize(
    ("q0_j", "qd0_j", "joint"),
    [(60.0, 0.0, 0),  # |q| beyond 50 rad, |qd| small
     (0.0, 150.0, 5)],  # |qd| beyond 100 rad/s, |q| small
)  # fmt: skip
def test_either_bound_alone_stops_the_run(q0_j: float, qd0_j: float, joint: int) -> None:
    """A start beyond one bound only (the other within it) ends the run after its first period."""
    plant = load_model()
    sc = get_scenario("paper")
    q0, qd0 = sc.q_start.copy(), np.zeros(6)
    q0[joint] += q0_j
    qd0[joint] = qd0_j
    loop = ClosedLoop(plant, _Recorder(MujocoDynamics(plant), 0.01), sc.trajectory(), 0.5, q0=q0, qd0=qd0)
    log = loop.run()
    assert loop.status == "diverged" and log.t.size == 1
    assert loop.diverged_reason == "state left |q| <= 50.0 rad, |qd| <= 100.0 rad/s at t = 0.010 s"


@pytest.mark.parametrize(
    ("qpos", "qvel", "reason"),
    [([50.0, 1.0, 0, 0, 0, 0], np.zeros(6), ""),  # exactly at the bound: inside
     (np.zeros(6), [100.0, 1.0, 0, 0, 0, 0], ""),
     ([50.0 + 1e-9, 0, 0, 0, 0, 0], np.zeros(6), "state left |q| <= 50.0 rad, |qd| <= 100.0 rad/s at t = 0.010 s"),
     ([0, np.nan, 0, 0, 0, 0], np.zeros(6), "state became non-finite at t = 0.010 s"),
     (np.zeros(6), [0, 0, np.inf, 0, 0, 0], "state became non-finite at t = 0.010 s")],
)  # fmt: skip
def test_the_state_checks_on_a_stand_in_plant(model, monkeypatch, qpos, qvel, reason: str) -> None:
    """The loop's decision on the state after a period, for states MuJoCo's own checks would
    not let through (a stand-in for mj_step puts the plant there): the bounds themselves are
    inside, beyond them or non-finite ends the run with that reason."""

    def stand_in(m: mujoco.MjModel, d: mujoco.MjData, nstep: int = 1) -> None:
        d.qpos[:] = qpos
        d.qvel[:] = qvel

    loop = ClosedLoop(model, _Recorder(MujocoDynamics(model), 0.01), get_scenario("paper").trajectory(), 0.03)
    monkeypatch.setattr(mujoco, "mj_step", stand_in)
    loop.run()
    assert loop.diverged_reason == reason
    assert (loop.status, loop.k) == (("diverged", 1) if reason else ("ok", 3))


# ---------------------------------------------------------------- MuJoCo's own interventions end the run
@pytest.mark.parametrize("bad", [np.nan, np.inf])
def test_a_non_finite_actuator_output_stops_the_run_before_the_plant_steps(model, bad: float) -> None:
    """An actuator model's NaN (MuJoCo would zero every actuator) or inf (it would clamp it to the
    limit) at k = 4 ends the run there, the plant not stepped: the log holds k = 0..3."""

    def actuator(k: int, tau: np.ndarray) -> np.ndarray:
        return np.where(np.arange(6) == 2, bad, tau) if k >= 4 else tau

    sc = get_scenario("paper")
    ctrl = _Recorder(MujocoDynamics(model), 0.01, tau=np.full(6, 3.0))
    loop = ClosedLoop(model, ctrl, sc.trajectory(), 0.1, actuator=actuator)
    log = loop.run()
    assert (loop.status, loop.k, log.t.size, len(ctrl.calls)) == ("diverged", 4, 4, 5)
    assert loop.diverged_reason == (
        "actuator model returned a non-finite torque at t = 0.040 s (step 4); "
        "the plant was not stepped with it: make the actuator model return finite torques"
    )
    assert loop.data.time == pytest.approx(0.04) and not loop.data.warning.number.any()
    np.testing.assert_array_equal(log.tau, np.full((4, 6), 3.0))
    np.testing.assert_array_equal(log.q_final, log.q[-1])


def test_a_finite_actuator_output_whose_norm_overflows_is_clamped_not_divergence(model) -> None:
    """1e155 N m from the actuator model is finite (its squared norm overflows): the actuators
    clamp it to eq. 5 and the run goes on."""
    sc = get_scenario("paper")
    loop = ClosedLoop(model, _Recorder(MujocoDynamics(model), 0.01), sc.trajectory(), 0.05,
                      actuator=lambda k, u: u + np.array([1e155, 0, 0, 0, 0, 0]))  # fmt: skip
    log = loop.run()
    assert (loop.status, log.t.size) == ("ok", 5)
    np.testing.assert_array_equal(log.tau[:, 0], np.full(5, PAPER.torque_limit[0]))


def test_a_huge_command_to_unlimited_actuators_is_divergence() -> None:
    """MuJoCo zeroes every unlimited actuator on a command beyond 1e10 (mjWARN_BADCTRL): the run
    diverges after that period instead of reporting ok with tau = 0."""
    unlimited = load_model()
    unlimited.actuator_ctrllimited[:] = 0
    ctrl = _Recorder(MujocoDynamics(unlimited, limits=IRP6_LIMITS), 0.01, tau=[0, 0, 0, 0, 0, 1e11])
    loop = ClosedLoop(unlimited, ctrl, get_scenario("paper").trajectory(), 0.1)
    log = loop.run()
    assert (loop.status, loop.k, log.t.size) == ("diverged", 1, 1)
    assert loop.diverged_reason == (
        "MuJoCo found a non-finite or huge (> 1e10) actuator command and zeroed every actuator (mjWARN_BADCTRL) "
        "in step 0, ending at t = 0.010 s; the run is void from there: keep the commands within 1e10 N m or "
        "limit the actuators (ctrllimited)"
    )
    np.testing.assert_array_equal(log.tau, np.zeros((1, 6)))
    np.testing.assert_array_equal(log.q_final, log.q[0])


_STATE_REMEDY = "the law drove the state beyond what MuJoCo integrates: lower its gains or its torques"


@pytest.mark.parametrize(
    ("warnings_raised", "reason"),
    [(["mjWARN_BADQPOS"], "MuJoCo found a non-finite or huge (> 1e10) joint position and reset the plant to its "
      f"home pose (mjWARN_BADQPOS) in step 2, ending at t = 0.030 s; the run is void from there: {_STATE_REMEDY}"),
     (["mjWARN_BADQVEL"], "MuJoCo found a non-finite or huge (> 1e10) joint velocity and reset the plant to its "
      f"home pose (mjWARN_BADQVEL) in step 2, ending at t = 0.030 s; the run is void from there: {_STATE_REMEDY}"),
     (["mjWARN_BADCTRL"], "MuJoCo found a non-finite or huge (> 1e10) actuator command and zeroed every actuator "
      "(mjWARN_BADCTRL) in step 2, ending at t = 0.030 s; the run is void from there: keep the commands within "
      "1e10 N m or limit the actuators (ctrllimited)"),
     (["mjWARN_BADQVEL", "mjWARN_BADCTRL"], "MuJoCo found a non-finite or huge (> 1e10) joint velocity and reset "
      f"the plant to its home pose (mjWARN_BADQVEL) in step 2, ending at t = 0.030 s; the run is void from there: "
      f"{_STATE_REMEDY}"),
     (["mjWARN_BADQACC", "mjWARN_BADQPOS"], "MuJoCo found non-finite accelerations at t = 0.030 s")],
)  # fmt: skip
def test_mujoco_warnings_on_a_stand_in_plant(model, monkeypatch, warnings_raised: list[str], reason: str) -> None:
    """A MuJoCo warning raised in step 2 (a stand-in for mj_step raises it) ends the run at t = 0.03 s
    naming the warning (the first of several; bad accelerations keep their own reason); reset
    clears the warnings and the run then goes to its end."""
    calls = []

    def stand_in(m: mujoco.MjModel, d: mujoco.MjData, nstep: int = 1) -> None:
        calls.append(nstep)
        if len(calls) == 3:
            for name in warnings_raised:
                d.warning[int(getattr(mujoco.mjtWarning, name))].number += 1

    loop = ClosedLoop(model, _Recorder(MujocoDynamics(model), 0.01), get_scenario("paper").trajectory(), 0.05)
    monkeypatch.setattr(mujoco, "mj_step", stand_in)
    log = loop.run()
    assert (loop.status, loop.k, log.t.size, loop.diverged_reason) == ("diverged", 3, 3, reason)
    loop.reset()
    assert not loop.data.warning.number.any()
    loop.run()
    assert (loop.status, loop.k, len(calls)) == ("ok", 5, 8)


@pytest.mark.parametrize(
    ("q0_0", "qd0_2", "message"),
    [(1e11, 0.0, "q0 must lie within +-1e+10 (MuJoCo would reset a larger entry to the home pose), got "
      "[ 1.0000e+11 -1.5708e+00  1.2346e-01  0.0000e+00  1.5708e+00  0.0000e+00]"),
     (0.0, -np.nextafter(1e10, np.inf), "qd0 must lie within +-1e+10 (MuJoCo would reset a larger entry to the "
      "home pose), got [ 0.e+00  0.e+00 -1.e+10  0.e+00  0.e+00  0.e+00]")],
)  # fmt: skip
def test_a_start_beyond_mujocos_range_is_refused(model, q0_0: float, qd0_2: float, message: str) -> None:
    """A finite start beyond MuJoCo's 1e10 (it would reset it to the home pose and the run report ok)
    is refused like a non-finite one."""
    q0 = np.array([q0_0, -np.pi / 2, 0.123456, 0.0, np.pi / 2, 0.0])
    qd0 = np.array([0.0, 0.0, qd0_2, 0.0, 0.0, 0.0])
    with pytest.raises(StateError) as info:
        ClosedLoop(model, _Recorder(MujocoDynamics(model), 0.01), get_scenario("paper").trajectory(), 0.1,
                   q0=q0, qd0=qd0)  # fmt: skip
    assert str(info.value) == message


def test_a_start_at_mujocos_bound_is_a_run_that_diverges(model) -> None:
    """A start entry of exactly 1e10 is one MuJoCo keeps: accepted, and the loop's own bound ends the run."""
    q0 = get_scenario("paper").q_start.copy()
    q0[0] = 1e10
    loop = ClosedLoop(model, _Recorder(MujocoDynamics(model), 0.01), get_scenario("paper").trajectory(), 0.1, q0=q0)
    log = loop.run()
    assert (loop.status, log.t.size) == ("diverged", 1)
    assert loop.diverged_reason == "state left |q| <= 50.0 rad, |qd| <= 100.0 rad/s at t = 0.010 s"


def test_a_rate_limited_plant_limits_what_the_actuator_model_delivers(model):
    """An arm with a torque-rate limit and an actuator model: the plant's rate limit acts on
    the actuator model's output, step by step (tau = rate(k, actuator(k, tau_cmd))), the
    limiter starting from the gravity torque that held the start pose."""
    from dataclasses import replace

    from irp6_mj.simulation.rate_limit import TorqueRateLimiter

    limits = replace(IRP6_LIMITS, torque_rate_limit=np.full(6, 2000.0)).validated()  # 20 N m per 10 ms step
    sc = get_scenario("limits")
    dyn = MujocoDynamics(model)
    cmd = np.array([120.0, -80.0, 60.0, 10.0, -5.0, 2.0])

    def actuator(k, tau):
        return tau + np.array([15.0 * k, 0.0, -7.0 * k, 0.0, 0.0, 0.0])

    loop = ClosedLoop(model, _Recorder(dyn, 0.01, tau=cmd), sc.trajectory(), 0.08, actuator=actuator, limits=limits)
    log = loop.run()
    expect = TorqueRateLimiter(limits, 0.01, dyn.gravity(sc.q_start))
    want = np.array([expect(k, actuator(k, cmd)) for k in range(log.t.size)])
    np.testing.assert_allclose(log.tau, np.clip(want, -PAPER.torque_limit, PAPER.torque_limit), rtol=0, atol=1e-9)
    np.testing.assert_array_equal(log.tau_cmd, np.tile(cmd, (log.t.size, 1)))
    assert np.abs(np.diff(log.tau, axis=0)).max() <= 20.0 + 1e-9


def test_limits_for_another_number_of_joints_than_the_plant_are_refused_in_one_line(model):
    """The loop's limits must name the plant's joints: five for the IRp-6's six is one line
    saying both counts, before anything runs."""
    from irp6_mj.model.limits import ArmLimits

    five = ArmLimits(names=tuple(f"j{i}" for i in range(1, 6)), torque_limit=np.ones(5), q_min=-np.ones(5),
                     q_max=np.ones(5), torque_rate_limit=np.full(5, np.inf))  # fmt: skip
    sc = get_scenario("limits")
    with pytest.raises(ParameterError, match=r"^limits name 5 joints; the plant has nv = 6$"):
        ClosedLoop(model, _Recorder(MujocoDynamics(model), 0.01), sc.trajectory(), 0.05, limits=five)

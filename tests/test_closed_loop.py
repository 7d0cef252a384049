"""The closed loop: physics-step convergence, saturation, determinism, divergence."""

from __future__ import annotations

import json

import numpy as np
import pytest
from conftest import without_timing

from irp6_mj.control import CONTROLLERS, make_controller
from irp6_mj.control.base import Controller
from irp6_mj.control.sets import parameter_set
from irp6_mj.errors import ParameterError
from irp6_mj.model.dynamics import MujocoDynamics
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

    def __init__(self, dynamics, Ts, k_bad):
        super().__init__(dynamics, Ts)
        self.k_bad = k_bad

    def compute(self, k, q, qd):
        return np.full(6, np.nan) if k >= self.k_bad else np.zeros(6)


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
    loop = ClosedLoop(unlimited, _Explode(MujocoDynamics(unlimited), 0.01), sc.trajectory(), 2.0)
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

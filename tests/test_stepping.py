"""The stepping API (irp6_mj.simulation.stepping), its frames (irp6_mj.visual.recording) and the ``irp6 view``
command (irp6_mj.visual.viewer)."""

from __future__ import annotations

import argparse
import contextlib
import sys

import mujoco
import numpy as np
import pytest

from irp6_mj.control.sets import parameter_set
from irp6_mj.errors import Irp6Error, ParameterError
from irp6_mj.simulation.run_log import RunLog
from irp6_mj.simulation.runner import run
from irp6_mj.simulation.scenarios import get_scenario
from irp6_mj.simulation.stepping import Simulation
from irp6_mj.visual.recording import FrameRecorder
from irp6_mj.visual.viewer import DisplayUnavailable, display_problem, run_viewer
from irp6_mj.visual.viewer_window import launch_viewer


def fast_params():
    return parameter_set("paper")


def assert_logs_equal(a: RunLog, b: RunLog) -> None:
    for name in ("t", "q", "qd", "q_d", "qd_d", "tau_cmd", "tau", "qp_iterations", "q_final", "qd_final"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)


# ----------------------------------------------------------------------- stepping
def test_step_n_equals_single_steps_equals_one_run():
    whole = run("ctc-pd", "paper").log
    sim = Simulation.from_scenario("paper", "ctc-pd")
    assert_logs_equal(sim.run(), whole)
    single = Simulation.from_scenario("paper", "ctc-pd")
    while not single.loop.done:
        single.step()
    assert_logs_equal(single.loop.log, whole)
    chunks = Simulation.from_scenario("paper", "ctc-pd")
    for n in (0, 1, 7, 50, 1000):  # the last one stops at the end
        chunks.step(n)
    assert chunks.loop.k == chunks.loop.n_steps == round(get_scenario("paper").duration / 0.01) and chunks.loop.done
    assert_logs_equal(chunks.loop.log, whole)


def test_readouts_follow_the_run():
    sim = Simulation.from_scenario("paper", "ctc-pd", duration=0.5)
    s0 = sim.snapshot()
    assert s0.k == 0 and s0.t == 0.0 and s0.tau is None and s0.tau_cmd is None
    np.testing.assert_array_equal(s0.q, sim.scenario.q_start)
    s = sim.step(20)
    assert s.k == 20 and s.t == pytest.approx(0.2) and sim.loop.time == pytest.approx(0.2)
    traj = sim.scenario.trajectory()(0.2)
    np.testing.assert_allclose(s.q_d, traj.q)
    np.testing.assert_allclose(sim.desired.qd, traj.qd)
    np.testing.assert_allclose(s.error, traj.q - sim.state.q)
    log = sim.loop.log
    assert log.t.shape == (20,)
    np.testing.assert_array_equal(s.tau, log.tau[-1])
    np.testing.assert_array_equal(s.tau_cmd, log.tau_cmd[-1])
    np.testing.assert_array_equal(log.q_final, s.q)
    with pytest.raises(ParameterError):
        sim.step(-1)
    assert sim.step_until(0.35).k == 35
    assert sim.metrics()["duration_s"] == pytest.approx(0.35)


def test_reset_reproduces():
    sim = Simulation.from_scenario("paper", "mpc", fast_params(), duration=0.6)
    sim.step(37)
    first = sim.loop.log
    sim.step(5)
    sim.reset()
    assert sim.loop.k == 0 and sim.loop.log.t.size == 0 and sim.tau is None
    sim.step(37)
    assert_logs_equal(sim.loop.log, first)


def test_reset_initial_restores_the_controller_and_params():
    sim = Simulation.from_scenario("paper", "ctc-pd", duration=0.5)
    reference = sim.run()
    sim.reset()
    sim.step(10)
    sim.set_params(kp=[300.0] * 6)
    sim.set_controller("computed-torque")
    sim.step(10)
    sim.reset()  # keeps the current controller and parameters
    assert sim.controller_name == "computed-torque" and sim.events == []
    np.testing.assert_array_equal(sim.params.ctc_pd.kp, [300.0] * 6)
    sim.reset(initial=True)
    assert sim.controller_name == "ctc-pd"
    assert_logs_equal(sim.run(), reference)


# ----------------------------------------------------------------------- parameters
def test_gain_change_takes_effect_from_the_next_step():
    base = Simulation.from_scenario("paper", "ctc-pd", duration=1.0)
    base.run()
    sim = Simulation.from_scenario("paper", "ctc-pd", duration=1.0)
    sim.step(40)
    ctrl = sim.loop.controller
    new = sim.set_params(kp=[650.0] * 6)
    assert sim.loop.controller is ctrl, "gains change in place"
    np.testing.assert_array_equal(new.ctc_pd.kp, [650.0] * 6)
    np.testing.assert_array_equal(sim.params.ctc_pd.kp, [650.0] * 6)
    np.testing.assert_array_equal(sim.loop.controller.gains.kp, [650.0] * 6)
    (event,) = sim.events
    assert (event.k, event.kind) == (40, "params") and "ctc-pd.kp" in event.detail
    sim.run()
    a, b = base.loop.log, sim.loop.log
    np.testing.assert_array_equal(a.tau_cmd[:40], b.tau_cmd[:40])
    assert not np.allclose(a.tau_cmd[40], b.tau_cmd[40])
    free = [0, 4, 5]  # joints whose torque stays inside eq. 5 (2 and 4 saturate in this move)
    rms = lambda log: np.sqrt(np.mean((log.q_d[40:, free] - log.q[40:, free]) ** 2, axis=0))  # noqa: E731
    assert np.all(rms(b) > 1.5 * rms(a)), "halving Kp roughly doubles the error of the unsaturated joints"


def test_dotted_keys_and_inactive_sections():
    sim = Simulation.from_scenario("paper", "ctc-pd", duration=0.3)
    sim.set_params({"mpc.psi": [1.0] * 6, "ctc-pd.kv": [30.0] * 6})
    np.testing.assert_array_equal(sim.params.mpc.psi, [1.0] * 6)
    np.testing.assert_array_equal(sim.loop.controller.gains.kv, [30.0] * 6)
    sim.set_controller("mpc")
    np.testing.assert_array_equal(sim.loop.controller.params.psi, [1.0] * 6)
    assert sim.set_params() is sim.params  # nothing to change


@pytest.mark.parametrize(
    "change",
    [
        {"kp": [-1.0] * 6},  # negative gain
        {"kp": [1.0, 2.0]},  # wrong length
        {"kv": "fast"},  # not numbers
        {"gain": 3.0},  # unknown key
        {"_": {"mpc.Nu": 50}},  # Nu > Np
        {"_": {"mpc.psi": [0.0] * 6}},  # psi must be > 0
        {"_": {"Ts": 0.005}},  # valid value, but Ts is fixed during a run
        {"_": {"hybrid.pd_joints": [0, 1, 2, 3, 4, 5]}},  # leaves the MPC no joint
    ],
)
def test_bad_parameters_raise_and_leave_the_simulation_unchanged(change):
    untouched = Simulation.from_scenario("paper", "ctc-pd", duration=0.4)
    untouched.run()
    sim = Simulation.from_scenario("paper", "ctc-pd", duration=0.4)
    sim.step(15)
    params, ctrl, gains, state = sim.params, sim.loop.controller, sim.loop.controller.gains, sim.state
    with pytest.raises(ParameterError):
        if "_" in change:
            sim.set_params(change["_"])
        else:
            sim.set_params(**change)
    assert sim.params is params and sim.loop.controller is ctrl and sim.loop.controller.gains is gains
    assert sim.loop.k == 15 and sim.events == []
    np.testing.assert_array_equal(sim.state.q, state.q)
    sim.run()
    assert_logs_equal(sim.loop.log, untouched.loop.log)


def test_mpc_parameter_change_in_place_or_rebuilt():
    sim = Simulation.from_scenario("paper", "mpc", fast_params(), duration=0.5)
    sim.step(10)
    ctrl = sim.loop.controller
    sim.set_params(psi=[600.0, 600.0, 700.0, 1000.0, 1000.0, 4000.0], Nu=4)
    assert sim.loop.controller is ctrl and ctrl.params.Nu == 4 and ctrl.params.psi[5] == 4000.0
    sim.set_params(Np=20)  # shorter horizon: the sampled reference suffices
    assert sim.loop.controller is ctrl and sim.loop.controller.horizon == 20
    u_last = sim.tau
    sim.set_params(Np=60)  # longer than the sampled reference: rebuilt, continues from u(k-1)
    assert sim.loop.controller is not ctrl and sim.loop.controller.horizon == 60
    np.testing.assert_array_equal(sim.loop.controller.mpc.u_prev, u_last)
    sim.run()
    assert sim.loop.status == "ok" and sim.loop.log.t.size == sim.loop.n_steps
    assert [e.kind for e in sim.events] == ["params"] * 3


def test_hybrid_gains_and_split_change_in_place():
    sim = Simulation.from_scenario("paper", "hybrid", fast_params(), duration=0.4)
    sim.step(10)
    ctrl = sim.loop.controller
    sim.set_params(gains__kp=[1700.0, 1700.0, 2000.0])
    np.testing.assert_array_equal(sim.params.hybrid.gains.kp, [1700.0, 1700.0, 2000.0])
    assert sim.loop.controller is ctrl and ctrl.params.gains.kp[2] == 2000.0
    with pytest.raises(ParameterError):  # gains must match the PD joints
        sim.set_params(pd_joints=[0, 1, 2, 3])
    assert sim.params.hybrid.pd_joints == (0, 1, 2) and ctrl.params.pd_joints == (0, 1, 2)
    # A validated set holds du_max per MPC joint (config fills the default in), so a new
    # split names it too.
    sim.set_params({"hybrid.pd_joints": [0, 1, 2, 3], "hybrid.gains.kp": [1700.0] * 4, "hybrid.gains.kv": [48.0] * 4,
                    "hybrid.mpc.psi": [1000.0] * 2, "hybrid.mpc.lam": [1e-4] * 2,
                    "hybrid.mpc.du_max": [67.0] * 2})  # fmt: skip
    assert sim.loop.controller is ctrl and ctrl.params.pd_joints == (0, 1, 2, 3) and ctrl.params.mpc_joints() == (4, 5)
    sim.set_params(mpc__Np=80)  # longer than the sampled reference: rebuilt
    assert sim.loop.controller is not ctrl and sim.loop.controller.horizon == 80
    sim.run()
    assert sim.loop.status == "ok" and sim.loop.log.t.size == sim.loop.n_steps
    assert len(sim.events) == 3


# ----------------------------------------------------------------------- controller swap
def test_controller_swap_continues_the_run():
    ctc = Simulation.from_scenario("paper", "ctc-pd", fast_params(), duration=0.8)
    ctc.run()
    sim = Simulation.from_scenario("paper", "ctc-pd", fast_params(), duration=0.8)
    sim.step(30)
    state, u_last = sim.state, sim.tau
    sim.set_controller("mpc")
    assert sim.controller_name == "mpc" and sim.loop.k == 30
    np.testing.assert_array_equal(sim.state.q, state.q)
    np.testing.assert_array_equal(sim.loop.controller.mpc.u_prev, u_last)  # u(k-1) handed over
    (event,) = sim.events
    assert (event.k, event.kind, event.detail) == (30, "controller", "ctc-pd -> mpc")
    sim.run()
    log = sim.loop.log
    assert log.t.size == sim.loop.n_steps and sim.loop.status == "ok"
    np.testing.assert_array_equal(log.q[:31], ctc.loop.log.q[:31])  # the state at the swap is the CTC's
    assert not np.allclose(log.tau_cmd[30], ctc.loop.log.tau_cmd[30])
    assert np.all(np.isfinite(log.q)) and np.all(log.qp_iterations[:30] == 0) and np.any(log.qp_iterations[30:] > 0)
    m = sim.metrics()
    assert m["controller"] == "ctc-pd>mpc" and m["qp_solver"] is not None and len(m["events"]) == 1
    with pytest.raises(ParameterError):
        sim.set_controller("pid")
    assert sim.controller_name == "mpc"


# ----------------------------------------------------------------------- frames
def test_rendered_frame_shape_and_content():
    sim = Simulation.from_scenario("paper", "ctc-pd", duration=0.5)
    with FrameRecorder(sim) as rec:
        sim.step(25)
        img = rec.render()
        assert img.shape == (240, 320, 3) and img.dtype == np.uint8
        assert img.std() > 10 and len(np.unique(img.reshape(-1, 3), axis=0)) > 100, "frame looks blank"
        bare = rec.render(ghost=False, overlay=False)
        assert bare.shape == img.shape and np.mean(bare != img) > 0.01, "ghost and overlay drawn"
        small = rec.render(160, 120)
        assert small.shape == (120, 160, 3)
        frames = rec.record(0.2, fps=25)  # t = 0.25 .. 0.45
        assert len(frames) == 6 and sim.loop.time == pytest.approx(0.45)
        assert all(f.shape == (240, 320, 3) for f in frames)
        assert not np.array_equal(frames[0], frames[-1])
        with pytest.raises(ParameterError):
            rec.record(0.1, fps=0)


# ----------------------------------------------------------------------- viewer
class _FakeViewer:
    """Stands in for mujoco.viewer's passive Handle; closes itself after ``frames`` syncs."""

    def __init__(self, model: mujoco.MjModel, frames: int) -> None:
        self.user_scn = mujoco.MjvScene(model, 2000)
        self.frames, self.syncs, self.closed = frames, 0, False

    def is_running(self) -> bool:
        return self.syncs < self.frames

    @contextlib.contextmanager
    def lock(self):
        yield

    def sync(self) -> None:
        self.syncs += 1

    def close(self) -> None:
        self.closed = True


class _FakeClock:
    def __init__(self) -> None:
        self.now = 0.0

    def __call__(self) -> float:
        return self.now

    def sleep(self, dt: float) -> None:
        self.now += max(dt, 1e-3)


def test_viewer_loop_steps_in_real_time_and_holds_the_end():
    sim = Simulation.from_scenario("paper", "ctc-pd", duration=0.3)
    clock, handles = _FakeClock(), []

    def launcher(model, data, **kwargs):
        assert data is sim.loop.data
        handles.append(_FakeViewer(model, frames=200))
        return handles[0]

    msgs: list[str] = []
    run_viewer(sim, speed=2.0, hold=True, launcher=launcher, clock=clock, sleep=clock.sleep, status=msgs.append)
    viewer = handles[0]
    assert sim.loop.done and sim.loop.status == "ok" and viewer.closed
    assert viewer.user_scn.ngeom > 0, "ghost of q_d drawn"
    assert any("holding the final pose" in m for m in msgs)
    assert clock.now >= 0.3 / 2.0 - 0.02, "paced against the wall clock at 2x"
    with pytest.raises(ParameterError):
        run_viewer(sim, speed=0.0, launcher=launcher)


def _no_display(monkeypatch):
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    monkeypatch.setattr(sys, "platform", "linux")


def test_no_display_is_one_line_error(monkeypatch, model):
    _no_display(monkeypatch)
    assert "DISPLAY" in display_problem()
    with pytest.raises(DisplayUnavailable) as info:
        launch_viewer(model, mujoco.MjData(model))
    assert isinstance(info.value, Irp6Error) and "\n" not in str(info.value)
    assert "DISPLAY" in str(info.value)


def test_unopenable_display_is_reported(monkeypatch, model):
    """A DISPLAY that cannot be opened fails in GLFW; it is reported, not left hanging."""
    if sys.platform != "linux":
        pytest.skip("X11 display check")
    monkeypatch.setenv("DISPLAY", ":987")
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    import glfw

    glfw.terminate()
    with pytest.raises(DisplayUnavailable) as info:
        launch_viewer(model, mujoco.MjData(model), timeout=10.0)
    assert "\n" not in str(info.value)


def _view_parser() -> argparse.ArgumentParser:
    """The CLI's parser; it registers ``view``."""
    from irp6_mj import cli

    parser = cli.build_parser()
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    assert "view" in sub.choices
    return parser


def test_view_command_without_display_exits_2(monkeypatch, capsys):
    from irp6_mj import cli

    _no_display(monkeypatch)
    parser = _view_parser()
    monkeypatch.setattr(cli, "build_parser", lambda: parser)
    code = cli.main(["view", "--controller", "ctc-pd", "--scenario", "paper"])
    err = capsys.readouterr().err
    assert code == 2
    assert err.count("\n") == 1 and "irp6 view: error:" in err and "DISPLAY" in err


def test_view_command_options():
    args = _view_parser().parse_args(["view", "--controller", "mpc", "--scenario", "limits", "--speed", "0.5",
                                      "--repeat", "--set", "mpc.Np=20"])  # fmt: skip
    assert (args.controller, args.scenario, args.speed, args.repeat, args.set) == ("mpc", "limits", 0.5, True,
                                                                                    ["mpc.Np=20"])  # fmt: skip
    with pytest.raises(SystemExit) as info:
        _view_parser().parse_args(["view", "--controller", "pid"])
    assert info.value.code == 2

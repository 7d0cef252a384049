"""A minute of back-and-forth moves: no drift of the tracking error, flat memory."""

from __future__ import annotations

import numpy as np
import pytest

from irp6_mj.control import CONTROLLERS
from irp6_mj.control.sets import parameter_set
from irp6_mj.errors import ParameterError
from irp6_mj.simulation.scenarios import get_scenario
from irp6_mj.simulation.trajectory import JointTrajectory
from irp6_mj.studies.robustness import PeriodicTrajectory, long_run

PARAMS = parameter_set("paper")


def test_periodic_trajectory():
    sc = get_scenario("paper")
    tr = PeriodicTrajectory(sc.q_start, sc.q_goal, t_move=1.0, t_dwell=2.0)
    one = JointTrajectory(sc.q_start, sc.q_goal, 1.0)
    assert tr.period == 6.0
    np.testing.assert_array_equal(tr.q_start, sc.q_start)
    np.testing.assert_array_equal(tr.q_goal, sc.q_goal)
    t = np.linspace(0.0, 3.0, 301)
    for a, b in zip(tr(t), one(t), strict=True):
        np.testing.assert_allclose(a, b, atol=1e-12)
    # The way back mirrors the way there; every cycle repeats the first.
    np.testing.assert_allclose(tr(3.0 + t).q, sc.q_start + sc.q_goal - one(t).q, atol=1e-12)
    np.testing.assert_allclose(tr(t + 5 * tr.period).q, tr(t).q, atol=1e-9)
    np.testing.assert_allclose(tr(-1.0).q, sc.q_start)
    np.testing.assert_allclose(tr(0.5).qd, one(0.5).qd)
    assert tr(0.5).q.shape == (6,) and tr(t).qdd.shape == (301, 6)
    # Continuous across the seams (position and velocity).
    seam = np.array([tr.half, tr.period])
    np.testing.assert_allclose(tr(seam - 1e-7).q, tr(seam + 1e-7).q, atol=1e-6)
    np.testing.assert_allclose(tr(seam - 1e-7).qd, tr(seam + 1e-7).qd, atol=1e-5)
    with pytest.raises(ParameterError, match="t_dwell"):
        PeriodicTrajectory(sc.q_start, sc.q_goal, 1.0, -1.0)
    with pytest.raises(ParameterError, match="t_f must be a positive"):
        PeriodicTrajectory(sc.q_start, sc.q_goal, 0.0, 1.0)


def test_long_run_needs_a_cycle():
    with pytest.raises(ParameterError, match="at least one cycle"):
        long_run("ctc-pd", "paper", duration=2.0)


@pytest.mark.slow
@pytest.mark.parametrize("controller", CONTROLLERS)
def test_one_minute_back_and_forth(controller):
    # The hybrid with the tuned gains: the paper's kp3 = 20000 holds joints 2-3 in a
    # bang-bang oscillation whose cycle RMS wanders by tens of per cent without a trend
    # (the wrist MPC's exact limits, hit every cycle as the move returns joint 4 to -pi,
    # feed it through the coupling), which says nothing about drift.
    params = parameter_set("tuned") if controller == "hybrid" else PARAMS
    res = long_run(controller, "paper", duration=60.0, t_dwell=2.0, params=params, trace_memory=True)
    assert res.status == "ok", res.diverged_reason
    assert res.cycles == 10 and res.period_s == 6.0  # 1 s move + 2 s hold, there and back
    rms = res.cycle_rms
    assert np.all(np.isfinite(res.cycle_rms_error_rad))
    # No drift: the last cycle tracks like the first, and no cycle stands out. Loose, because
    # the first cycle starts exactly at rest.
    assert rms[-1] == pytest.approx(rms[0], rel=0.25, abs=2e-3), rms
    assert np.max(rms) <= 1.25 * np.median(rms) + 1e-3, rms
    # Flat memory: after two cycles of warm-up (the MPC fills a bounded cache of QP working
    # sets; the second cycle starts from a slightly different state than the first, at rest),
    # Python memory grows by < 256 kB in eight cycles (4800 control steps), the process by
    # < 16 MB. (Each step appends one int to stats.qp_iterations: 8 B.)
    traced = np.array(res.traced_bytes)
    rss = np.array(res.rss_bytes)
    assert traced[-1] - traced[1] < 256 * 1024, np.diff(traced)
    assert rss[-1] - rss[1] < 16 * 1024 * 1024, np.diff(rss)
    if controller in ("mpc", "hybrid"):
        assert res.qp_fallbacks == 0

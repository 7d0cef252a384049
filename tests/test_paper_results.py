"""The paper's stated results and the scenarios' design goals, closed loop, loose tolerances."""

from __future__ import annotations

import numpy as np
import pytest

from irp6_mj.model.params import PAPER
from irp6_mj.simulation.runner import compare


@pytest.fixture(scope="module")
def paper():
    return compare("paper", "paper")


@pytest.fixture(scope="module")
def limits():
    return compare("limits", "paper")


def _rms(m, joints):
    return float(np.sqrt(np.mean(np.square(m["rms_error_rad"])[list(joints)])))


def test_ctc_pd_tracks_joints_1_3_closer_than_mpc(paper):
    assert _rms(paper["ctc-pd"].metrics, range(3)) < _rms(paper["mpc"].metrics, range(3))


def test_every_run_completes(paper, limits):
    for results in (paper, limits):
        for name, r in results.items():
            assert r.metrics["status"] == "ok", name


def test_mpc_commands_stay_within_eq5(paper, limits):
    for results in (paper, limits):
        for name in ("mpc",):
            assert max(results[name].metrics["saturation_fraction"]) == 0.0


def test_limits_scenario_binds_the_constraints(limits):
    ctc = limits["ctc-pd"].metrics
    assert max(ctc["limit_violation_max_rad"]) > 0.05 or max(ctc["saturation_fraction"]) > 0.0
    mpc = limits["mpc"].metrics
    assert max(mpc["limit_violation_max_rad"]) < 1e-3, mpc["limit_violation_max_rad"]
    # Endpoints inside Table 1.
    from irp6_mj.simulation.scenarios import get_scenario

    sc = get_scenario("limits")
    for q in (sc.q_start, sc.q_goal):
        assert np.all((q >= PAPER.q_min) & (q <= PAPER.q_max))

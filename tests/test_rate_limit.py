"""The actuators' torque-rate limit (irp6_mj.simulation.rate_limit), on a hand-made command
sequence against the clamp written out in the test."""

from __future__ import annotations

import numpy as np

from irp6_mj.model.limits import ArmLimits
from irp6_mj.simulation.rate_limit import TorqueRateLimiter, rate_limited


def _limits(rate: list[float]) -> ArmLimits:
    n = len(rate)
    return ArmLimits(names=tuple(f"q{i}" for i in range(n)), torque_limit=np.full(n, 10.0), q_min=np.full(n, -1.0),
                     q_max=np.full(n, 1.0), torque_rate_limit=np.array(rate, float)).validated()  # fmt: skip


def test_each_step_moves_the_torque_by_at_most_rate_times_ts_both_ways():
    """tau_k = clip(u_k, tau_{k-1} - r Ts, tau_{k-1} + r Ts), falling as well as rising; the
    remembered torque is clipped to the torque limit (the plant's saturation), also from below;
    a joint with an infinite rate passes the command through."""
    limits, Ts = _limits([100.0, np.inf]), 0.01  # r Ts = 1 N m per step on joint 0
    lim = TorqueRateLimiter(limits, Ts, np.array([-25.0, 3.0]))  # beyond -10: starts at -10
    commands = [[-30.0, -30.0], [5.0, 5.0], [5.0, 5.0], [-40.0, 0.0], [-40.0, 0.0], [9.0, 9.0]]
    prev = np.array([-10.0, 3.0])
    for k, u in enumerate(commands):
        u = np.array(u)
        expected = np.array([np.clip(u[0], prev[0] - 1.0, prev[0] + 1.0), u[1]])
        np.testing.assert_allclose(lim(k, u), expected, rtol=0, atol=1e-12, err_msg=f"step {k}")
        prev = np.clip(expected, -10.0, 10.0)
    assert rate_limited(limits) and not rate_limited(_limits([np.inf, np.inf]))


def test_a_falling_command_below_the_limit_is_remembered_at_the_limit():
    """After a step whose torque the plant saturates at -tau_max, the next step starts from
    -tau_max, not from the unsaturated value."""
    lim = TorqueRateLimiter(_limits([1e4]), 0.01, np.array([-9.5]))  # r Ts = 100 N m: no rate clamp here
    assert lim(0, np.array([-50.0]))[0] == -50.0  # passed on; the plant saturates it
    assert lim(1, np.array([200.0]))[0] == -10.0 + 100.0  # from the saturated -10, up by r Ts


def test_a_torque_beyond_plus_tau_max_is_remembered_at_plus_tau_max():
    """The rising mirror of the case above: a start torque above +tau_max starts the clamp
    at +tau_max, and a step the plant saturates at +tau_max is remembered there, so a
    command held above the limit gets tau_max + r Ts each step, not one more r Ts each step."""
    lim = TorqueRateLimiter(_limits([100.0]), 0.01, np.array([25.0]))  # r Ts = 1 N m; beyond +10: starts at +10
    prev = 10.0
    for k in range(3):
        expected = np.clip(30.0, prev - 1.0, prev + 1.0)
        assert lim(k, np.array([30.0]))[0] == expected == 11.0, f"step {k}"
        prev = min(expected, 10.0)

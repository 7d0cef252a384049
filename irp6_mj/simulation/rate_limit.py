"""The actuators' torque-rate limit: a property of the plant, for every controller.

Between two control steps the torque an actuator applies changes by at most the arm's
``torque_rate_limit`` times the control period (``[robot] torque_rate_limit``, N m/s; as
Franka's torque interface requires). The closed loop applies it after any actuator model and
before the plant's saturation at the torque limit:

.. math::

    \\tau_k = \\operatorname{clip}\\big(u_k,\\; \\tau_{k-1} - r T_s,\\; \\tau_{k-1} + r T_s\\big),
    \\qquad \\tau_{k-1} \\leftarrow \\operatorname{clip}(\\tau_k, -\\tau_{max}, \\tau_{max})

where u_k is the command, r the rate limit [N m/s] and tau_{k-1} the torque the plant
applied in the previous step (at k = 0 the gravity hold of the start pose, as the
controllers assume, within the torque limit). Joints whose rate limit is inf are left alone.
"""

from __future__ import annotations

import numpy as np

from irp6_mj.model.limits import ArmLimits


class TorqueRateLimiter:
    """``(k, command) -> torque``: the rate limit of the module, one instance per run.

    Args:
        limits: the arm's limits (``torque_rate_limit`` [N m/s], ``torque_limit`` [N m]).
        Ts: control period [s].
        tau0: the torque applied before the first step [N m], (n,).
    """

    def __init__(self, limits: ArmLimits, Ts: float, tau0: np.ndarray) -> None:
        self.step_max = np.asarray(limits.torque_rate_limit, float) * Ts  # [N m] per step, inf: none
        self.tau_max = np.asarray(limits.torque_limit, float)
        self.reset(tau0)

    def reset(self, tau0: np.ndarray) -> None:
        """Start again from the applied torque ``tau0`` [N m], (n,)."""
        self.prev = np.clip(np.asarray(tau0, float), -self.tau_max, self.tau_max)

    def __call__(self, k: int, command: np.ndarray) -> np.ndarray:
        """The torque [N m] written to the actuators at step ``k`` for ``command``."""
        tau = np.clip(command, self.prev - self.step_max, self.prev + self.step_max)
        self.prev = np.clip(tau, -self.tau_max, self.tau_max)
        return tau


def rate_limited(limits: ArmLimits) -> bool:
    """Whether any joint of ``limits`` has a finite torque-rate limit."""
    return bool(np.any(np.isfinite(limits.torque_rate_limit)))

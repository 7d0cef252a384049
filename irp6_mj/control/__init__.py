"""Controllers: CTC-PD (eq. 7), computed torque, linear MPC (eq. 8-13), hybrid (eq. 14)."""

from __future__ import annotations

from irp6_mj.control.base import Controller, ControllerStats, QpController
from irp6_mj.control.computed_torque import ComputedTorqueController
from irp6_mj.control.ctc_pd import CtcPdController
from irp6_mj.control.params import ControllerSet
from irp6_mj.errors import ParameterError
from irp6_mj.model.dynamics import MujocoDynamics

CONTROLLERS = ("ctc-pd", "computed-torque", "mpc", "hybrid")
"""Names accepted by :func:`make_controller` and the CLI."""


def make_controller(name: str, dynamics: MujocoDynamics, params: ControllerSet) -> Controller:
    """Build a controller by name from a (validated) parameter set.

    Raises:
        ParameterError: if the name is unknown.
    """
    if name == "ctc-pd":
        return CtcPdController(dynamics, params.Ts, params.ctc_pd)
    if name == "computed-torque":
        return ComputedTorqueController(dynamics, params.Ts, params.computed_torque)
    if name == "mpc":
        from irp6_mj.control.mpc import MpcController

        return MpcController(dynamics, params.Ts, params.mpc)
    if name == "hybrid":
        from irp6_mj.control.hybrid import HybridController

        return HybridController(dynamics, params.Ts, params.hybrid)
    raise ParameterError(f"unknown controller {name!r}; expected one of {list(CONTROLLERS)}")


__all__ = ["CONTROLLERS", "Controller", "ControllerStats", "QpController", "make_controller"]

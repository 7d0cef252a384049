"""irp6-mj: CTC-PD, linear MPC and their hybrid on the IRp-6 arm, simulated in MuJoCo.

The public API is importable from the package itself (``from irp6_mj import run``);
the layers below it (:mod:`irp6_mj.model`, :mod:`irp6_mj.control`,
:mod:`irp6_mj.simulation`, :mod:`irp6_mj.visual`, :mod:`irp6_mj.studies`,
:mod:`irp6_mj.cli`) may move things between their modules, this list does not change.
Names are imported on first use, so ``import irp6_mj`` stays light and the analytic
dynamics can be used without MuJoCo.

Importing the package changes no process-wide setting. Off-screen rendering without a
display needs ``MUJOCO_GL=egl`` (or ``osmesa``) in the environment before :mod:`mujoco`
is imported; the ``irp6`` command sets it, and one BLAS thread, for itself
(:func:`irp6_mj.cli.setup.process_settings`).
"""

from __future__ import annotations

import importlib
from typing import Any

__version__ = "0.1.0"

_EXPORTS: dict[str, str] = {
    # model: the robot, its MJCF, its dynamics terms
    "NJ": "irp6_mj.model.params",
    "PAPER": "irp6_mj.model.params",
    "KEYFRAMES": "irp6_mj.model.params",
    "RobotParameters": "irp6_mj.model.params",
    "load_model": "irp6_mj.model.mjcf",
    "load_spec": "irp6_mj.model.mjcf",
    "DynamicsTerms": "irp6_mj.model.terms",
    "MujocoDynamics": "irp6_mj.model.dynamics",
    "AnalyticDynamics": "irp6_mj.model.rne",
    "PlantPerturbation": "irp6_mj.model.plant",
    "perturbed_plant": "irp6_mj.model.plant",
    "cross_check": "irp6_mj.model.check",
    "CROSS_CHECK_ABS_TOL": "irp6_mj.model.check",
    "CROSS_CHECK_REL_TOL": "irp6_mj.model.check",
    # model: any arm a user brings (docs/your-own-arm.md)
    "resolve_robot": "irp6_mj.model.robot",
    "RobotOptions": "irp6_mj.model.arm_options",
    "robot_options": "irp6_mj.model.arm_options",
    "load_robot_options": "irp6_mj.model.arm_options",
    "Robot": "irp6_mj.model.robots",
    "load_robot": "irp6_mj.model.robots",
    "irp6_robot": "irp6_mj.model.robots",
    "ArmLimits": "irp6_mj.model.limits",
    "IRP6_LIMITS": "irp6_mj.model.limits",
    "TorqueArm": "irp6_mj.model.arm",
    "torque_arm": "irp6_mj.model.arm",
    "write_model": "irp6_mj.model.arm",
    "ChainInertia": "irp6_mj.model.rne_tree",
    "ChainDynamics": "irp6_mj.model.rne_tree",
    "chain_inertia": "irp6_mj.model.arm_check",
    "cross_check_arm": "irp6_mj.model.arm_check",
    # control: parameter sets and controllers
    "PdGains": "irp6_mj.control.params",
    "MpcParams": "irp6_mj.control.params",
    "HybridParams": "irp6_mj.control.params",
    "ControllerSet": "irp6_mj.control.params",
    "default_parameters": "irp6_mj.control.defaults",
    "PARAMETER_SET_NAMES": "irp6_mj.control.sets",
    "parameter_set": "irp6_mj.control.sets",
    "with_overrides": "irp6_mj.control.overrides",
    "load_overrides": "irp6_mj.control.overrides",
    "CONTROLLERS": "irp6_mj.control",
    "Controller": "irp6_mj.control",
    "QpController": "irp6_mj.control",
    "make_controller": "irp6_mj.control",
    "CtcPdController": "irp6_mj.control.ctc_pd",
    "ComputedTorqueController": "irp6_mj.control.computed_torque",
    "MpcController": "irp6_mj.control.mpc",
    "HybridController": "irp6_mj.control.hybrid",
    "TrajectoryPoint": "irp6_mj.control.reference",
    # simulation: scenarios, the closed loop, runs, stepping, metrics
    "JointTrajectory": "irp6_mj.simulation.trajectory",
    "Scenario": "irp6_mj.simulation.scenarios",
    "SCENARIOS": "irp6_mj.simulation.scenarios",
    "get_scenario": "irp6_mj.simulation.scenarios",
    "scenarios_for": "irp6_mj.simulation.scenarios",
    "load_scenario_file": "irp6_mj.simulation.scenarios",
    "ClosedLoop": "irp6_mj.simulation.closed_loop",
    "RunLog": "irp6_mj.simulation.run_log",
    "RunResult": "irp6_mj.simulation.runner",
    "run": "irp6_mj.simulation.runner",
    "compare": "irp6_mj.simulation.runner",
    "compute_metrics": "irp6_mj.simulation.metrics",
    "Contact": "irp6_mj.simulation.contacts",
    "first_contact": "irp6_mj.simulation.contacts",
    "Simulation": "irp6_mj.simulation.stepping",
    "Snapshot": "irp6_mj.simulation.snapshot",
    # visual: frames and videos of a run
    "FrameRecorder": "irp6_mj.visual.recording",
    "render_run": "irp6_mj.visual.video",
    "plot_run": "irp6_mj.visual.plots",
    # errors
    "Irp6Error": "irp6_mj.errors",
    "ModelError": "irp6_mj.errors",
    "ParameterError": "irp6_mj.errors",
    "StateError": "irp6_mj.errors",
}

_ALIASES = {"CROSS_CHECK_ABS_TOL": "ABS_TOL", "CROSS_CHECK_REL_TOL": "REL_TOL"}
"""Exported names that differ from the defining module's."""

__all__ = sorted(_EXPORTS)


def __getattr__(name: str) -> Any:
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module 'irp6_mj' has no attribute {name!r}")
    value = getattr(importlib.import_module(module), _ALIASES.get(name, name))
    globals()[name] = value  # later lookups skip this function
    return value


def __dir__() -> list[str]:
    return sorted([*globals(), *_EXPORTS])

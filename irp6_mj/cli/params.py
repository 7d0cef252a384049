"""The parameter and robot options every simulating sub-command shares: --robot, --params,
--params-file (its ``[robot]`` table completes the robot's model) and --set."""

from __future__ import annotations

import argparse
from typing import Any

from irp6_mj.control.overrides import load_overrides, parse_assignment, with_overrides
from irp6_mj.control.params import ControllerSet
from irp6_mj.control.sets import PARAMETER_SET_NAMES, parameter_set

ROBOT_TABLE = "robot"
"""The parameter file's table read by :func:`robot_from_args`, not a controller parameter."""


def add_robot_option(p: argparse.ArgumentParser) -> None:
    """Add ``--robot`` to a sub-command's parser."""
    p.add_argument("--robot", default=None, metavar="FILE|menagerie:NAME",
                   help="the arm: an MJCF file or menagerie:NAME[/ENTRY], converted to torque motors "
                   "(docs/your-own-arm.md); --params-file's [robot] table completes it (default: the IRp-6)")  # fmt: skip


def add_params_options(p: argparse.ArgumentParser, *, robot: bool = True) -> None:
    """Add ``--params``, ``--params-file`` and ``--set`` to a sub-command's parser
    (``robot``: the command also takes ``--robot``, :func:`add_robot_option`)."""
    arms = "; another arm runs with the defaults derived from its model" if robot else ""
    table = ", and [robot] (torque_limit, torque_rate_limit, joints, start) with --robot" if robot else (
        " (this command runs the IRp-6: no [robot] table)")  # fmt: skip
    p.add_argument("--params", default=None, choices=PARAMETER_SET_NAMES,
                   help=f"the IRp-6's parameter set (default: paper{arms})")  # fmt: skip
    p.add_argument("--params-file", help="TOML file of overrides: key joints, tables [ctc-pd], [computed-torque], "
                   f"[mpc], [hybrid]{table}")  # fmt: skip
    p.add_argument("--set", action="append", metavar="KEY=VALUE", help="override one parameter, e.g. mpc.Np=20")


def _file(args: argparse.Namespace) -> dict[str, Any]:
    return load_overrides(args.params_file) if getattr(args, "params_file", None) else {}


def check_named_set_for_arm(name: str, arm: str) -> None:
    """Refuse ``--params NAME`` (an IRp-6 set) for the arm ``arm``.

    Raises:
        ParameterError: always, in one line saying what the arm runs with.
    """
    from irp6_mj.errors import ParameterError

    raise ParameterError(f"--params {name} is a parameter set of the IRp-6; {arm!r} runs with the defaults "
                         "derived from its model (change them with --params-file or --set)")  # fmt: skip


def robot_from_args(args: argparse.Namespace) -> Any:
    """The :class:`~irp6_mj.model.robots.Robot` that ``--robot`` names (the IRp-6 without
    it), completed by the ``[robot]`` table of ``--params-file``.

    Raises:
        ModelError: a model that cannot be found or converted (one line naming it).
        ParameterError: a ``[robot]`` table that does not fit, or one given for the IRp-6.
    """
    from irp6_mj.model.arm_options import robot_options
    from irp6_mj.model.robots import load_robot

    robot = getattr(args, "robot", None)
    if robot not in (None, "irp6") and getattr(args, "params", None) is not None:
        check_named_set_for_arm(args.params, robot)  # before the model is converted
    options = robot_options(_file(args).get(ROBOT_TABLE))
    return load_robot(robot, options)


def params_from_args(args: argparse.Namespace, robot: Any = None) -> tuple[ControllerSet, str]:
    """The validated parameter set the options name for ``robot`` (None or the IRp-6: the
    named set, ``paper`` by default; any other arm: the defaults derived from its model,
    :func:`~irp6_mj.control.defaults.default_parameters`), and its label for the metrics.

    Raises:
        ParameterError: naming the key, the value and what is allowed.
    """
    from irp6_mj.errors import ParameterError

    irp6 = robot is None or robot.is_irp6
    if irp6:
        name = args.params or "paper"
        base = parameter_set(name)
    else:
        if args.params is not None:
            check_named_set_for_arm(args.params, robot.name)
        name = "defaults"
    given = _file(args)
    if irp6 and given.get(ROBOT_TABLE):  # a command without --robot never reads it (robot_from_args would refuse it)
        where = ("a [robot] table goes with --robot FILE|menagerie:NAME" if hasattr(args, "robot")
                 else "this command runs the IRp-6 only, which takes no [robot] table")  # fmt: skip
        raise ParameterError(f"--params-file {args.params_file!r}: {where}; the IRp-6's limits are the paper's (eq. 5, "
                             "Table 1): expected a file without [robot]")  # fmt: skip
    overrides = {k: v for k, v in given.items() if k != ROBOT_TABLE}
    for text in args.set or []:
        key, value = parse_assignment(text)
        if key == ROBOT_TABLE or key.startswith(ROBOT_TABLE + "."):
            raise ParameterError(f"--set {text!r}: the robot's options go in --params-file's [robot] table")
        overrides[key] = value
    if not irp6:  # another split gets the derived gains and weights of its joints
        from irp6_mj.control.defaults import default_parameters

        table = overrides.get("hybrid")
        split = overrides.get("hybrid.pd_joints", table.get("pd_joints") if isinstance(table, dict) else None)
        base = default_parameters(robot, split)
    label = name + ("+overrides" if overrides else "")
    joints = overrides.get("joints")
    if joints is not None and (not isinstance(joints, (list, tuple)) or list(joints) != list(base.joints)):
        # before the sections are checked against them (each would name its own length)
        raise ParameterError(f"joints = {joints!r} in the parameters; the robot "
                             f"{robot.name if robot is not None else 'irp6'!r} has joints {list(base.joints)} (the key "
                             "names them, it does not choose them)")  # fmt: skip
    return (with_overrides(base, overrides) if overrides else base), label


def robot_toml(args: argparse.Namespace, robot: Any) -> str:
    """The lines a run's ``params.toml`` gets for ``robot``: for an arm that is not the
    IRp-6, a comment naming ``--robot`` and the ``[robot]`` table ``--params-file`` gave
    (each key it set; none where it set none), so ``--robot ... --params-file params.toml`` repeats the run."""
    from dataclasses import fields

    from irp6_mj.control.overrides import toml_value
    from irp6_mj.model.arm_options import robot_options

    if robot is None or robot.is_irp6:
        return ""
    options = robot_options(_file(args).get(ROBOT_TABLE))
    keys = [f"{f.name} = {toml_value(getattr(options, f.name))}" for f in fields(options)
            if getattr(options, f.name) is not None]  # fmt: skip
    lines = ["", f"# the robot: --robot {robot.source}", *([f"[{ROBOT_TABLE}]", *keys] if keys else [])]
    return "\n".join(lines) + "\n"

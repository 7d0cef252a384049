"""The robot: the paper's parameters (:mod:`~irp6_mj.model.params`), the MJCF
(:mod:`~irp6_mj.model.mjcf`), the terms of eq. 1 read from MuJoCo
(:mod:`~irp6_mj.model.dynamics`) and computed by the analytic Newton-Euler
(:mod:`~irp6_mj.model.rne`, which imports no MuJoCo), their cross-check
(:mod:`~irp6_mj.model.check`), zero-torque equilibria (:mod:`~irp6_mj.model.equilibria`)
and perturbed plants (:mod:`~irp6_mj.model.plant`).

Any arm a user brings: the ``--robot`` value resolved to a model file
(:mod:`~irp6_mj.model.robot`), the ``[robot]`` table (:mod:`~irp6_mj.model.arm_options`),
the arm found in the model (:mod:`~irp6_mj.model.arm_chain`) and converted to torque motors
(:mod:`~irp6_mj.model.arm`, :mod:`~irp6_mj.model.arm_edit`), its Newton-Euler from a plain
record (:mod:`~irp6_mj.model.rne_tree`, which imports no MuJoCo) and the cross-check
against MuJoCo (:mod:`~irp6_mj.model.arm_check`).

This package imports nothing on its own: import its modules, or the names
:mod:`irp6_mj` exports.
"""

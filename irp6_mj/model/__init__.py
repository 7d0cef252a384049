"""The robot: the paper's parameters (:mod:`~irp6_mj.model.params`), the MJCF
(:mod:`~irp6_mj.model.mjcf`), the terms of eq. 1 read from MuJoCo
(:mod:`~irp6_mj.model.dynamics`) and computed by the analytic Newton-Euler
(:mod:`~irp6_mj.model.rne`, which imports no MuJoCo), their cross-check
(:mod:`~irp6_mj.model.check`), zero-torque equilibria (:mod:`~irp6_mj.model.equilibria`)
and perturbed plants (:mod:`~irp6_mj.model.plant`).

This package imports nothing on its own: import its modules, or the names
:mod:`irp6_mj` exports.
"""

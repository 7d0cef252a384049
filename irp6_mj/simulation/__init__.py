"""Runs: trajectories (:mod:`~irp6_mj.simulation.trajectory`), the paper's scenarios
(:mod:`~irp6_mj.simulation.scenarios`), the closed loop and its log
(:mod:`~irp6_mj.simulation.closed_loop`), metrics (:mod:`~irp6_mj.simulation.metrics`), contacts
along a run (:mod:`~irp6_mj.simulation.contacts`),
whole runs (:mod:`~irp6_mj.simulation.runner`), faults (:mod:`~irp6_mj.simulation.faults`)
and interactive stepping (:mod:`~irp6_mj.simulation.stepping`,
:mod:`~irp6_mj.simulation.readouts`, :mod:`~irp6_mj.simulation.snapshot`).

This package imports nothing on its own: import its modules, or the names
:mod:`irp6_mj` exports.
"""

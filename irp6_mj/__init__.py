"""irp6-mj: CTC-PD, linear MPC and their hybrid on the IRp-6 arm, simulated in MuJoCo.

Importing the package selects the headless EGL OpenGL backend unless the user already
chose one through ``MUJOCO_GL``; this must happen before :mod:`mujoco` is imported.
It also limits the BLAS thread pool to one thread unless the user chose otherwise
(``OPENBLAS_NUM_THREADS``, ``MKL_NUM_THREADS``, ``OMP_NUM_THREADS``): the controllers'
matrices are small, and a split matrix-vector product competes with the simulation loop
(``irp6 bench`` measured the MPC's p99 step time doubling with two threads). It takes
effect when this package is imported before numpy, as the ``irp6`` command does.
"""

from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "egl")
for _var in ("OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "OMP_NUM_THREADS"):
    os.environ.setdefault(_var, "1")
if os.environ["MUJOCO_GL"] in ("egl", "osmesa"):
    os.environ.setdefault("PYOPENGL_PLATFORM", os.environ["MUJOCO_GL"])

__version__ = "0.1.0"

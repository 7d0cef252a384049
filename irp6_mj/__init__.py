"""irp6-mj: CTC-PD, linear MPC and their hybrid on the IRp-6 arm, simulated in MuJoCo.

Importing the package selects the headless EGL OpenGL backend unless the user already
chose one through ``MUJOCO_GL``; this must happen before :mod:`mujoco` is imported.
"""

from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "egl")
if os.environ["MUJOCO_GL"] in ("egl", "osmesa"):
    os.environ.setdefault("PYOPENGL_PLATFORM", os.environ["MUJOCO_GL"])

__version__ = "0.1.0"

"""Loading the MJCF model and validating joint states."""

from __future__ import annotations

import sys
from pathlib import Path

import mujoco
import numpy as np

from irp6_mj.errors import ModelError
from irp6_mj.model.params import NJ


def _model_dir() -> Path:
    """``models/`` of the source tree (a clone or an editable install), else the copy a
    regular install puts under ``<prefix>/share/irp6-mj/models``."""
    source = Path(__file__).resolve().parents[2] / "models"
    installed = Path(sys.prefix) / "share" / "irp6-mj" / "models"
    return source if (source / "irp6.xml").is_file() or not (installed / "irp6.xml").is_file() else installed


MODEL_DIR = _model_dir()
"""Folder holding ``irp6.xml`` (the robot) and ``scene.xml`` (robot plus world)."""

ROBOT_XML = MODEL_DIR / "irp6.xml"
SCENE_XML = MODEL_DIR / "scene.xml"


def _one_line(exc: Exception, limit: int = 200) -> str:
    text = " ".join(str(exc).split()) or type(exc).__name__
    return text if len(text) <= limit else text[: limit - 3] + "..."


def load_spec(path: str | Path | None = None, *, hard_stops: bool = False) -> mujoco.MjSpec:
    """Parse an MJCF file into an editable :class:`mujoco.MjSpec`.

    Args:
        path: MJCF file; default ``models/scene.xml``.
        hard_stops: make the Table 1 ranges hard joint limits (default: controller
            constraints only, ``limited="false"``).

    Raises:
        ModelError: if the file is missing or is not a valid MJCF model.
    """
    path = Path(path) if path is not None else SCENE_XML
    if path.is_dir():
        raise ModelError(f"model file {str(path)!r} is a directory; expected an MJCF file such as {SCENE_XML}")
    if not path.is_file():
        raise ModelError(f"model file {str(path)!r} not found; expected an MJCF file such as {SCENE_XML}")
    try:
        spec = mujoco.MjSpec.from_file(str(path))
    except Exception as exc:  # mujoco raises ValueError with a multi-line message
        raise ModelError(f"model file {str(path)!r} is not valid MJCF: {_one_line(exc)}") from None
    if hard_stops:
        for joint in spec.joints:
            joint.limited = mujoco.mjtLimited.mjLIMITED_TRUE
    return spec


def compile_spec(spec: mujoco.MjSpec, source: str = "model") -> mujoco.MjModel:
    """Compile a spec and check it is the six-joint, six-actuator arm."""
    try:
        model = spec.compile()
    except Exception as exc:
        raise ModelError(f"{source} does not compile: {_one_line(exc)}") from None
    if model.nv != NJ or model.nu != NJ:
        raise ModelError(
            f"{source} has nv={model.nv}, nu={model.nu}; expected the IRp-6 with 6 hinge joints and 6 motors"
        )
    return model


def load_model(path: str | Path | None = None, *, hard_stops: bool = False) -> mujoco.MjModel:
    """Compile the IRp-6 model.

    Args:
        path: MJCF file; default ``models/scene.xml`` (robot plus floor, lights, cameras).
        hard_stops: make the Table 1 ranges hard joint limits.

    Returns:
        The compiled model with ``nv = nu = 6``.

    Raises:
        ModelError: if the file is missing, malformed, or not the six-joint arm.
    """
    spec = load_spec(path, hard_stops=hard_stops)
    return compile_spec(spec, source=f"model file {str(path or SCENE_XML)!r}")


def keyframe_qpos(model: mujoco.MjModel, name: str) -> np.ndarray:
    """Joint positions [rad] of the model's keyframe ``name``.

    Raises:
        ModelError: if the model has no such keyframe.
    """
    key_id = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_KEY, name)
    if key_id < 0:
        names = [model.key(i).name for i in range(model.nkey)]
        raise ModelError(f"unknown keyframe {name!r}; expected one of {names}")
    return model.key_qpos[key_id].copy()

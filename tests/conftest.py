from __future__ import annotations

import pytest

import irp6_mj  # noqa: F401  (selects MUJOCO_GL before mujoco is imported)
from irp6_mj.model.mjcf import load_model


@pytest.fixture(scope="session")
def model():
    return load_model()

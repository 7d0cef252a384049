"""The ``tuned`` parameter set (placeholder until the search of irp6_mj.tuning runs)."""

from __future__ import annotations

from irp6_mj.config import PARAMETER_SETS, ControllerSet

PARAMETER_SETS["tuned"] = ControllerSet()

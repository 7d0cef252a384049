"""Domain exceptions. Every message says what was expected, so a user can fix the input."""

from __future__ import annotations


class Irp6Error(ValueError):
    """Base class of every error this package raises on bad input."""


class ModelError(Irp6Error):
    """The MJCF model is missing, malformed, or disagrees with the parameter table."""


class StateError(Irp6Error):
    """A joint state has the wrong length or holds a non-finite value."""


class ParameterError(Irp6Error):
    """A controller, scenario or trajectory parameter is out of its allowed range."""


class RenderError(Irp6Error):
    """No OpenGL context could be created for off-screen rendering."""

"""Which model file ``--robot`` names: an MJCF file, or ``menagerie:NAME`` (optionally
``menagerie:NAME/ENTRY``) from MuJoCo Menagerie.

Menagerie robots come through the ``mujoco-menagerie`` package (the optional extra
``pip install "irp6-mj[menagerie]"``), which knows every robot's directory and entry points
(``scene``, the robot alone, ...). Nothing here downloads: a robot is found in a local
Menagerie checkout named by the package's own ``MENAGERIE_ROOT``, else in the package's cache
(``MENAGERIE_CACHE_DIR``, default ``~/.cache/mujoco_menagerie``; fill it once with
``mujoco-menagerie prefetch NAME``). Without the package, ``MENAGERIE_ROOT`` alone still
works (``$MENAGERIE_ROOT/NAME/ENTRY.xml``, ``ENTRY`` default ``scene``). Anything else is
one :class:`~irp6_mj.errors.ModelError` saying what was expected.
"""

from __future__ import annotations

import os
import xml.etree.ElementTree as ET
from pathlib import Path

from irp6_mj.errors import ModelError

MENAGERIE_PREFIX = "menagerie:"
"""``--robot`` values starting with this name a Menagerie robot."""

_EXPECTED = "expected an MJCF file (<mujoco> root) or menagerie:NAME"
_INSTALL = 'pip install "irp6-mj[menagerie]"'


def resolve_robot(text: str | os.PathLike[str]) -> Path:
    """The MJCF file that ``text`` (a ``--robot`` value) names, checked before any work.

    Args:
        text: a path to an MJCF file, or ``menagerie:NAME`` / ``menagerie:NAME/ENTRY``.

    Returns:
        The absolute path of the model file.

    Raises:
        ModelError: one line, if the file is missing, a folder, not a regular file (a FIFO, a
            device), unreadable or not MJCF; or if the Menagerie robot is unknown, or neither
            in a checkout (``MENAGERIE_ROOT``) nor in the package's cache.
    """
    value = os.fspath(text)
    if value.startswith(MENAGERIE_PREFIX):
        return menagerie_model(value[len(MENAGERIE_PREFIX) :])
    return check_mjcf_file(Path(value))


def check_mjcf_file(path: Path, option: str = "--robot") -> Path:
    """``path`` if it is a readable regular file whose XML root is ``<mujoco>``.

    Raises:
        ModelError: naming ``option``, the path and what is wrong with it.
    """
    name = f"{option} {str(path)!r}"
    if not path.exists():
        raise ModelError(f"{name} not found; {_EXPECTED}")
    if path.is_dir():
        raise ModelError(f"{name} is a folder; {_EXPECTED}")
    if not path.is_file():  # a FIFO, a socket, a device: reading it could block
        raise ModelError(f"{name} is not a regular file; {_EXPECTED}")
    if not os.access(path, os.R_OK):
        raise ModelError(f"{name} cannot be read (permission denied); {_EXPECTED}")
    try:
        root = next(ET.iterparse(path, events=("start",)))[1].tag
    except (ET.ParseError, StopIteration, UnicodeDecodeError):
        raise ModelError(f"{name} is not an XML file; {_EXPECTED}") from None
    except OSError as exc:
        raise ModelError(f"{name} cannot be read ({exc.strerror}); {_EXPECTED}") from None
    if root != "mujoco":
        raise ModelError(f"{name} has the XML root <{root}>; {_EXPECTED}")
    return path.resolve()


def _split(spec: str) -> tuple[str, str | None]:
    name, _, entry = spec.partition("/")
    if not name or "/" in entry or (_ and not entry):
        raise ModelError(f"--robot menagerie:{spec!r} is malformed; expected menagerie:NAME or menagerie:NAME/ENTRY")
    return name, entry or None


def menagerie_model(spec: str) -> Path:
    """The model file of the Menagerie robot ``spec`` (``NAME`` or ``NAME/ENTRY``); the
    entry defaults to the robot's default scene (floor and lights), else the robot alone.

    Raises:
        ModelError: as :func:`resolve_robot`.
    """
    name, entry = _split(spec)
    try:
        import mujoco_menagerie as mm
    except ImportError:
        return _from_checkout_alone(name, entry)
    try:
        robot = mm.get(name)
        entry_point = robot.entry(entry)
    except mm.MenagerieError as exc:  # unknown robot (with a near match), unknown entry point
        text = str(exc).strip()
        if "Did you mean" not in text and text.startswith("Unknown robot"):  # say what a name looks like
            text = text.rstrip(".") + "; expected a Menagerie robot name (`mujoco-menagerie names` lists them)"
        raise ModelError(f"--robot menagerie:{spec}: {text}") from None
    cache = mm.Cache()
    if cache.root is not None:
        path = cache.root / robot.name / entry_point.file
        if not path.is_file():
            raise ModelError(f"--robot menagerie:{spec}: {str(path)!r} not found in the checkout MENAGERIE_ROOT="
                             f"{cache.root}; expected a Menagerie checkout holding {robot.name}/")  # fmt: skip
    elif cache.is_cached(robot):
        path = cache.model_path(robot) / entry_point.file
    else:
        raise ModelError(f"--robot menagerie:{spec}: {name!r} is not in the Menagerie cache {cache.dir} and "
                         f"MENAGERIE_ROOT is unset; fetch it once with `mujoco-menagerie prefetch {name}` "
                         "or point MENAGERIE_ROOT at a Menagerie checkout")  # fmt: skip
    return check_mjcf_file(path, option=f"--robot menagerie:{spec}:")


def _from_checkout_alone(name: str, entry: str | None) -> Path:
    root = os.environ.get("MENAGERIE_ROOT")
    spec = name if entry is None else f"{name}/{entry}"
    if not root:
        raise ModelError(f"--robot menagerie:{spec} needs the mujoco-menagerie package ({_INSTALL}) or a "
                         "Menagerie checkout named by MENAGERIE_ROOT; neither is here")  # fmt: skip
    path = Path(root) / name / f"{entry or 'scene'}.xml"
    if not path.is_file():
        raise ModelError(f"--robot menagerie:{spec}: {str(path)!r} not found under MENAGERIE_ROOT={root}; "
                         "expected a Menagerie checkout holding that robot")  # fmt: skip
    return check_mjcf_file(path, option=f"--robot menagerie:{spec}:")

"""Files: atomic writes (a temporary name in the same folder, renamed when complete) and
reading the TOML files users hand in, each failure one :class:`~irp6_mj.errors.ParameterError`
naming the file and what was expected."""

from __future__ import annotations

import json
import os
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any


@contextmanager
def atomic_path(path: str | Path) -> Iterator[str]:
    """Yield a temporary path next to ``path``; rename it onto ``path`` on success.

    On an exception the temporary file is removed and ``path`` is left untouched.
    """
    path = Path(path)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=f".{path.stem}.", suffix=f".tmp{path.suffix}", dir=path.parent)
    except OSError as exc:  # name the file the caller asked for, not the temporary one
        raise OSError(exc.errno, exc.strerror, str(path)) from None
    os.close(fd)
    umask = os.umask(0)
    os.umask(umask)
    os.chmod(tmp, 0o666 & ~umask)  # mkstemp makes the file owner-only; use the usual mode
    try:
        yield tmp
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.remove(tmp)
        raise


def write_json(path: str | Path, obj: Any) -> None:
    """Write ``obj`` as indented JSON, atomically."""
    with atomic_path(path) as tmp:
        with open(tmp, "w") as fh:
            json.dump(obj, fh, indent=2)
            fh.write("\n")


def write_text(path: str | Path, text: str) -> None:
    """Write ``text``, atomically."""
    with atomic_path(path) as tmp:
        with open(tmp, "w") as fh:
            fh.write(text)


def read_toml(path: str | Path, what: str) -> dict[str, Any]:
    """The TOML file ``path``, a ``what`` (e.g. "parameter file") the user named.

    Raises:
        ParameterError: if it is missing, a directory, unreadable, not UTF-8 or not TOML.
    """
    import tomllib

    from irp6_mj.errors import ParameterError

    path = Path(path)
    name = repr(str(path))
    try:
        with path.open("rb") as fh:
            return tomllib.load(fh)
    except FileNotFoundError:
        raise ParameterError(f"{what} {name} not found; expected a TOML file") from None
    except IsADirectoryError:
        raise ParameterError(f"{what} {name} is a directory; expected a TOML file") from None
    except OSError as exc:
        raise ParameterError(f"{what} {name} cannot be read ({exc.strerror}); expected a readable TOML file") from None
    except UnicodeDecodeError:
        raise ParameterError(f"{what} {name} is not UTF-8 text; expected a TOML file") from None
    except tomllib.TOMLDecodeError as exc:
        raise ParameterError(f"{what} {name} is not valid TOML: {exc}") from None

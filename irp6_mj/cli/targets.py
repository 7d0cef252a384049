"""Which paths a command may write: not ``/``, a pseudo file system, the package, or a file
git tracks in the source checkout; what a path is, for a message. The checks of
:mod:`irp6_mj.cli.outputs`, made before any work."""

from __future__ import annotations

import os
import shutil
from pathlib import Path

from irp6_mj.errors import ParameterError

FORBIDDEN_ROOTS = ("/proc", "/sys", "/dev")
"""Pseudo file systems no command writes into."""

PACKAGE = Path(__file__).resolve().parents[1]
"""The installed package's folder (no command writes into it)."""

CHECKOUT = PACKAGE.parent if (PACKAGE.parent / "pyproject.toml").is_file() else None
"""The source checkout the package runs from (an editable install), or None: no command
replaces a file of it but under :data:`CHECKOUT_OUTPUTS` (its models, docs, videos and
README are what ``scripts/regenerate.py`` installs, from runs/)."""

CHECKOUT_OUTPUTS = ("runs", "out")
"""The checkout's folders for outputs (ignored by git)."""


def resolved_target(text: str, option: str) -> Path:
    """``text`` as an absolute path, symlinks resolved (one line naming ``option`` where it cannot be)."""
    if not text or not text.strip():
        raise ParameterError(f"{option} is empty; expected a folder path such as runs/x")
    if "\x00" in text:
        raise ParameterError(f"{option} {text!r} holds a NUL byte; expected a path")
    try:
        return Path(text).expanduser().resolve()
    except (OSError, RuntimeError) as exc:  # RuntimeError: a symlink loop on Python 3.11/3.12
        raise ParameterError(f"{option} {text!r} cannot be resolved ({exc}); expected a folder path") from None


def check_target(text: str, option: str = "--out") -> Path:
    """An output path the command may create or replace: not ``/``, not empty, not under
    /proc, /sys or /dev, not in the package, and its nearest existing parent a folder the
    user can write. Returns the resolved path.

    Raises:
        ParameterError: naming the option, the path and what is wrong with it.
    """
    path = resolved_target(text, option)
    if path == Path(path.anchor):
        raise ParameterError(f"{option} {text!r} is the file system's root; expected a folder below it such as runs/x")
    for root in FORBIDDEN_ROOTS:
        if path == Path(root) or Path(root) in path.parents:
            raise ParameterError(f"{option} {text!r} is under {root}, a pseudo file system; expected a folder on disk")
    if path == PACKAGE or PACKAGE in path.parents:
        raise ParameterError(f"{option} {text!r} is inside the installed package {str(PACKAGE)!r}; expected a folder "
                             "outside it such as runs/x")  # fmt: skip
    base = path if path.is_dir() or not path.exists() else path.parent  # a file there: the caller's to judge
    while not base.exists() and base != base.parent:
        base = base.parent
    if not base.is_dir():
        raise ParameterError(f"{option} {text!r}: {str(base)!r} is {kind_of(base)}, so no folder can be made below it")
    if not os.access(base, os.W_OK | os.X_OK):
        raise ParameterError(f"{option} {text!r}: {str(base)!r} is not writable; expected a folder you can write")
    return path


def check_not_checkout_file(text: str, option: str = "--out") -> None:
    """Refuse an output file that would replace a file of the source checkout
    (:data:`CHECKOUT`: ``models/irp6.xml``, ``README.md``, a committed video): one git
    tracks there (every file there where git cannot tell), or any file under a hidden
    folder of it (``.git``, ``.venv``), outside its output folders; a new file there, or
    any file elsewhere, is the user's to name.

    Raises:
        ParameterError: naming the option, the path and where to write instead.
    """
    path = resolved_target(text, option)
    if CHECKOUT is None or not path.is_file() or CHECKOUT not in path.parents:
        return
    rel = path.relative_to(CHECKOUT)
    if rel.parts[0] in CHECKOUT_OUTPUTS:
        return
    if not (len(rel.parts) > 1 and rel.parts[0].startswith(".")) and not _tracked(rel):
        return
    raise ParameterError(f"{option} {text!r} would replace {str(rel)!r}, a file of the irp6-mj checkout; expected a "
                         f"path under {' or '.join(d + '/' for d in CHECKOUT_OUTPUTS)} or outside the checkout")  # fmt: skip


def _tracked(rel: Path) -> bool:
    """Whether git tracks the checkout's file ``rel``: False only where git says it does
    not (``ls-files --error-unmatch`` exits 1); True where git cannot say (no ``.git``, no
    ``git``, an error of git's own), so that the file stays protected."""
    import subprocess

    git = shutil.which("git")
    if CHECKOUT is None or git is None or not (CHECKOUT / ".git").exists():
        return True
    env = {k: v for k, v in os.environ.items() if k not in ("GIT_DIR", "GIT_WORK_TREE", "GIT_INDEX_FILE")}
    try:
        done = subprocess.run([git, "-C", str(CHECKOUT), "--literal-pathspecs", "ls-files", "--error-unmatch", "--",
                               str(rel)], capture_output=True, timeout=10, check=False, env=env)  # fmt: skip
    except (OSError, subprocess.SubprocessError):
        return True
    return done.returncode != 1


def kind_of(path: Path) -> str:
    """What ``path`` is, for a message: "a folder", "a FIFO", "a device", "a socket" or "a file"."""
    if path.is_dir():
        return "a folder"
    if path.is_fifo():
        return "a FIFO"
    if path.is_char_device() or path.is_block_device():
        return "a device"
    if path.is_socket():
        return "a socket"
    return "a file"

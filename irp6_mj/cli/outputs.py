"""Output folders and files of the ``irp6`` commands: checked before any work, held by one
command at a time, written whole or not at all.

A command's output folder is built in a temporary sibling (``.NAME.irp6-tmp-XXXX``) and
renamed into place only when everything in it is written; an earlier output folder there
is replaced in the same step (two renames with the signals held back between them), so an
interrupted or failed run leaves the previous results untouched and no temporary file
anywhere. While a command holds a folder, a lock (``flock`` on ``.NAME.irp6-lock`` beside
it) makes a second command on the same folder fail in one line before it starts work; the
next command on it removes what a killed one (``SIGKILL``, which runs no clean-up) left.

A folder is only replaced if it is empty or was written by ``irp6`` (it holds
:data:`MARKER`): ``--out ~/Documents`` is refused instead of emptied.
"""

from __future__ import annotations

import errno
import fcntl
import os
import shutil
import signal
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from irp6_mj.cli.targets import check_not_checkout_file, check_target, kind_of, resolved_target
from irp6_mj.errors import ParameterError
from irp6_mj.io import signals_held

MARKER = ".irp6-output"
"""The file that marks a folder as an ``irp6`` command's output (its command line inside)."""


class Terminated(BaseException):
    """Raised in the main thread on SIGTERM, so that ``finally`` blocks and the atomic
    writes' clean-up run as they do for Ctrl-C (a ``BaseException``, like ``KeyboardInterrupt``)."""


_pending: list[int] = []
"""Signals received (SIGINT, SIGTERM) since the command started: a command that has had
one never commits its outputs, even where the exception it raised was swallowed by a
library (``Exception ignored in ...``)."""


def interrupted() -> int | None:
    """The first SIGINT or SIGTERM the command received, or None."""
    return _pending[0] if _pending else None


def note_signal(signum: int) -> None:
    """Record ``signum`` (called by the CLI's signal handlers)."""
    _pending.append(signum)


def clear_signals() -> None:
    """Forget the recorded signals (the start of a command; tests that call ``main`` twice)."""
    _pending.clear()


def _check_replaceable(path: Path, text: str, option: str,
                       earlier: str = "an earlier irp6 output folder (which is replaced)") -> None:  # fmt: skip
    """A folder an irp6 command may take: none yet, an empty one, or one an irp6 command
    wrote (it holds :data:`MARKER`); ``earlier`` says in the refusal what becomes of that."""
    if not path.exists():
        return
    if not path.is_dir():
        raise ParameterError(f"{option} {text!r} is {kind_of(path)}; expected a folder (new, empty or an earlier "
                             "irp6 output)")  # fmt: skip
    if (path / MARKER).is_file():
        return
    if any(path.iterdir()):
        raise ParameterError(f"{option} {text!r} holds files irp6 did not write; expected a new or empty folder, or "
                             f"{earlier}")  # fmt: skip


@contextmanager
def _locked(path: Path, text: str, option: str) -> Iterator[None]:
    """Hold ``.NAME.irp6-lock`` beside ``path`` (``flock``, non-blocking) for the block."""
    lock = path.parent / f".{path.name}.irp6-lock"
    fd = -1
    try:
        with signals_held():  # a signal between creating the lock and holding it would leave it behind
            fd = _acquire(lock, text, option)
        yield
    finally:
        if fd >= 0:
            try:
                os.unlink(lock)
            finally:
                os.close(fd)


def _acquire(lock: Path, text: str, option: str) -> int:
    """Create and ``flock`` ``lock``; its open descriptor."""
    while True:
        try:
            fd = os.open(lock, os.O_RDWR | os.O_CREAT, 0o644)
        except OSError as exc:
            raise ParameterError(f"{option} {text!r}: cannot create the lock {str(lock)!r} ({exc.strerror})") from None
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError as exc:
            os.close(fd)
            if exc.errno in (errno.EWOULDBLOCK, errno.EAGAIN):
                raise ParameterError(f"{option} {text!r} is being written by another irp6 command (lock "
                                     f"{str(lock)!r}); wait for it or choose another folder") from None  # fmt: skip
            raise
        try:  # the holder before us may have removed the file after we opened it: retry on the new one
            same = os.path.samestat(os.fstat(fd), os.stat(lock))
        except FileNotFoundError:
            same = False
        if same:
            return fd
        os.close(fd)


def _sweep_stale(path: Path, *, restore: bool = False) -> None:
    """Clear what a killed command left beside ``path`` (``SIGKILL`` runs no clean-up): its
    temporary folders and its replaced folder, whose earlier output (with ``restore``, an
    output folder's) is put back first if the kill came between :func:`_commit`'s two
    renames (``path`` gone, the output only there). Called with ``path``'s lock held, so
    no live command is writing them; only the names ``mkdtemp`` gives ``path``'s own
    (``.NAME.irp6-tmp-XXXX``, no further dot) are touched, and a folder that cannot be
    listed is left as it is."""
    mine = (f".{path.name}.irp6-tmp-", f".{path.name}.irp6-old-")
    try:
        with os.scandir(path.parent) as entries:
            names = sorted(e.name for e in entries if e.name.startswith(mine))
    except OSError:  # a folder one may write but not list: nothing to sweep that we can see
        return
    for name in names:
        rest = name[len(mine[0]) :] if name.startswith(mine[0]) else name[len(mine[1]) :]
        if not rest or "." in rest:  # another output's name that begins like ours (x.irp6-tmp-y)
            continue
        stale = path.parent / name
        kept = stale / path.name
        if restore and name.startswith(mine[1]) and not path.exists() and kept.is_dir() and not stale.is_symlink():
            os.rename(kept, path)  # the earlier output, which the killed command had moved aside
        if stale.is_dir() and not stale.is_symlink():
            shutil.rmtree(stale, ignore_errors=True)
        else:
            stale.unlink(missing_ok=True)


def _commit(tmp: Path, path: Path) -> None:
    with signals_held():  # the earlier folder's removal too: a signal there would leave it half removed
        if path.exists():
            old = Path(tempfile.mkdtemp(prefix=f".{path.name}.irp6-old-", dir=path.parent))
            os.rename(path, old / path.name)
            os.rename(tmp, path)
            shutil.rmtree(old, ignore_errors=True)
        else:
            os.rename(tmp, path)


def _umask() -> int:
    umask = os.umask(0)
    os.umask(umask)
    return umask


def _made_parents(path: Path) -> list[Path]:
    made = []
    p = path.parent
    while not p.exists():
        made.append(p)
        p = p.parent
    path.parent.mkdir(parents=True, exist_ok=True)
    return made


def _remove_made(made: list[Path]) -> None:
    """Remove the folders :func:`_made_parents` listed (deepest first) while they are empty."""
    for p in made:
        try:
            p.rmdir()
        except OSError:
            break


@contextmanager
def output_folder(text: str, option: str = "--out", command: str = "irp6") -> Iterator[Path]:
    """Check ``text`` (:func:`check_target`), lock it, and yield an empty temporary folder
    beside it to write the outputs into; on success it replaces ``text`` whole.

    On any exception, Ctrl-C or SIGTERM (also one a library swallowed: :func:`interrupted`)
    the temporary folder and the parents this made are removed and ``text`` is unchanged.

    Raises:
        ParameterError: a bad path, a folder irp6 did not write, or a folder another
            command holds.
    """
    path = check_target(text, option)
    _check_replaceable(path, text, option)
    made = _made_parents(path)
    try:
        with _locked(path, text, option):
            _sweep_stale(path, restore=True)
            _check_replaceable(path, text, option)  # again, now that no other command writes it
            tmp = None
            try:
                with signals_held():  # a signal between making the folder and naming it would leave it behind
                    tmp = Path(tempfile.mkdtemp(prefix=f".{path.name}.irp6-tmp-", dir=path.parent))
                os.chmod(tmp, 0o777 & ~_umask())  # mkdtemp makes it owner-only; use the usual mode
                (tmp / MARKER).write_text(f"{command}\n")
                yield tmp
                signum = interrupted()
                if signum is not None:  # a signal whose exception something swallowed
                    raise KeyboardInterrupt if signum == signal.SIGINT else Terminated(signum)
                _commit(tmp, path)
            finally:
                if tmp is not None and tmp.exists():
                    shutil.rmtree(tmp, ignore_errors=True)
    except BaseException:
        _remove_made(made)
        raise


@contextmanager
def output_file(text: str, option: str = "--out", suffix: str | None = None) -> Iterator[Path]:
    """Check and lock the output file ``text``; yield a temporary path, of the same name in
    a temporary folder beside it (so that what reports the file's name names the final
    one), that is renamed onto ``text`` on success (removed otherwise, ``text`` unchanged).

    Raises:
        ParameterError: a bad path or suffix, a folder, or a file another command holds.
    """
    if suffix is not None and Path(text).suffix != suffix:
        raise ParameterError(f"{option} must name a {suffix} file, got {text!r}")
    if not text or not text.strip():
        raise ParameterError(f"{option} is empty; expected a file name")
    path = resolved_target(text, option)
    if path.is_dir():
        raise ParameterError(f"{option} {text!r} is a folder; expected a file name")
    check_not_checkout_file(text, option)
    if path.parent.exists() and not path.parent.is_dir():
        raise ParameterError(f"{option} {text!r}: its folder {str(path.parent)!r} is {kind_of(path.parent)}; expected "
                             "a folder")  # fmt: skip
    check_target(str(path.parent), f"{option} {text!r}: its folder")
    made = _made_parents(path)
    try:
        with _locked(path, text, option):
            _sweep_stale(path)
            folder = None
            try:
                with signals_held():  # as in output_folder: no window where the file is made but not named
                    folder = Path(tempfile.mkdtemp(prefix=f".{path.name}.irp6-tmp-", dir=path.parent))
                    tmp = folder / path.name
                    tmp.touch()
                yield tmp
                signum = interrupted()
                if signum is not None:
                    raise KeyboardInterrupt if signum == signal.SIGINT else Terminated(signum)
                os.chmod(tmp, 0o666 & ~_umask())
                os.replace(tmp, path)
            finally:
                if folder is not None:
                    shutil.rmtree(folder, ignore_errors=True)
    except BaseException:
        _remove_made(made)
        raise


_RESUMED = "an earlier output folder of this command (whose saved records it resumes)"
"""What :func:`held_folder`'s refusal says becomes of an earlier output folder."""


@contextmanager
def held_folder(text: str, option: str = "--out", command: str = "irp6") -> Iterator[Path]:
    """Check ``text`` (:func:`check_target`; a folder of files irp6 did not write is
    refused, as by :func:`output_folder`) and hold its lock for the block, writing in
    place: for a command that resumes from what an interrupted run saved there (the
    leaderboard's ``runs/``), where a temporary folder would lose that; each file it writes
    must itself be atomic. The folder gets :data:`MARKER` (``command``) before the block.
    Yields the resolved folder.

    Raises:
        ParameterError: a bad path, a file there, a folder of files irp6 did not write, or
            a folder another command holds.
    """
    path = check_target(text, option)
    _check_replaceable(path, text, option, _RESUMED)
    made = _made_parents(path)
    try:
        with _locked(path, text, option):
            _check_replaceable(path, text, option, _RESUMED)  # again, now that no other command writes it
            path.mkdir(exist_ok=True)
            if not (path / MARKER).is_file():
                (path / MARKER).write_text(f"{command}\n")
            yield path
    except BaseException:
        _remove_made(made)
        raise

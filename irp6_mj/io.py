"""Files: atomic writes (a temporary name in the same folder, renamed when complete) and
reading the TOML files users hand in, each failure one :class:`~irp6_mj.errors.ParameterError`
naming the file and what was expected."""

from __future__ import annotations

import json
import os
import signal
import stat
import tempfile
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any


def set_handlers(handlers: dict[int, Any]) -> None:
    """Install each ``{signal: handler}``, all of them even if a signal comes meanwhile:
    ``signal.signal`` first runs the handlers of pending signals, and one of them may raise
    (Ctrl-C); the first such exception is raised once every handler is in place."""
    raised: BaseException | None = None
    for s, handler in handlers.items():
        if handler is None:  # installed outside Python: it cannot be put back from here
            continue
        for attempt in range(3):  # a pending signal's handler runs once; a second signal, once more
            try:
                signal.signal(s, handler)
                break
            except BaseException as exc:  # noqa: BLE001 (raised again below, once every handler is in place)
                raised = raised or exc
                if isinstance(exc, (TypeError, ValueError)) or attempt == 2:  # a bad handler, not a signal
                    raise
    if raised is not None:
        raise raised


@contextmanager
def signals_held() -> Iterator[None]:
    """SIGINT and SIGTERM held back while the block runs and delivered after it: for steps
    that must happen both or neither, such as making a temporary file and taking note of
    its name, or two renames.

    Python runs signal handlers in the main thread only, whichever thread the signal
    reaches (a process with a queue's feeder thread gets them there too), so the main
    thread's handlers are swapped for one that notes the signal, and the noted signals go
    to the handlers they were meant for when the block ends (one whose default action ends
    the process first). Every handler is put back even if a signal comes while they are
    swapped; an exception a handler raised then goes on once all are back. Outside the main
    thread no handler can interrupt the block; where a handler was installed outside Python,
    the signals are blocked for this thread instead (POSIX).
    """
    sigs = (signal.SIGINT, signal.SIGTERM)
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    before = {s: signal.getsignal(s) for s in sigs}
    if any(h is None for h in before.values()):  # pragma: no cover - a handler from C code
        try:
            mask = signal.pthread_sigmask(signal.SIG_BLOCK, set(sigs))
        except (AttributeError, OSError):
            yield
            return
        try:
            yield
        finally:
            signal.pthread_sigmask(signal.SIG_SETMASK, mask)
        return
    noted: list[int] = []

    def note(signum: int, frame: object) -> None:
        noted.append(signum)

    try:
        for s in sigs:
            signal.signal(s, note)  # a signal between two swaps reaches its own handler: the block does not run
        yield
    finally:
        try:
            set_handlers(before)
            raised: BaseException | None = None
        except BaseException as exc:  # noqa: BLE001 (raised again below, once the noted signals are delivered)
            raised = exc
        order = sorted(dict.fromkeys(noted), key=lambda signum: before[signum] is not signal.SIG_DFL)
        for signum in order:  # each signal once; the ones that end the process first
            handler = before[signum]
            try:
                if handler is signal.SIG_DFL:
                    signal.raise_signal(signum)  # what it would have done (SIGTERM's default ends the process)
                elif callable(handler):
                    handler(signum, None)
            except BaseException as exc:  # noqa: BLE001 (the first goes on; each handler still ran)
                raised = raised or exc
        if raised is not None:
            raise raised


@contextmanager
def atomic_path(path: str | Path) -> Iterator[str]:
    """Yield a temporary path next to ``path``; rename it onto ``path`` on success.

    On an exception (Ctrl-C and SIGTERM included, whenever they come) the temporary file is
    removed and ``path`` is left untouched.
    """
    path = Path(path)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:  # name the file the caller asked for, not the temporary one
        raise OSError(exc.errno, exc.strerror, str(path)) from None
    tmp = None
    try:
        with signals_held():  # a signal between making the file and knowing its name would leave it behind
            try:
                fd, tmp = tempfile.mkstemp(prefix=f".{path.stem}.", suffix=f".tmp{path.suffix}", dir=path.parent)
            except OSError as exc:
                raise OSError(exc.errno, exc.strerror, str(path)) from None
            os.close(fd)
        # a signal held back above is delivered here, inside the try: the temporary goes
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)  # mkstemp makes the file owner-only; use the usual mode
        yield tmp
        os.replace(tmp, path)
    except BaseException:
        if tmp is not None and os.path.exists(tmp):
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


MAX_INPUT_BYTES = 4 * 1024 * 1024
"""Largest TOML file a user may hand in [bytes] (a parameter file is a few hundred)."""


def check_input_file(path: str | Path, what: str, max_bytes: int = MAX_INPUT_BYTES, kind: str = "a file") -> None:
    """Check, with ``os.stat`` and without opening it, that ``path`` (a ``what`` the user
    named, expected to be a ``kind``) is a regular file of at most ``max_bytes``.

    Raises:
        ParameterError: missing, a directory, not a regular file (FIFO, socket, device),
            too large, or not resolvable (a symlink loop, a NUL byte).
    """
    from irp6_mj.errors import ParameterError

    name = repr(str(path))
    try:
        st = os.stat(path)
    except FileNotFoundError:
        raise ParameterError(f"{what} {name} not found; expected {kind}") from None
    except (OSError, ValueError) as exc:  # a symlink loop, a name too long, a NUL byte
        why = getattr(exc, "strerror", None) or str(exc)
        raise ParameterError(f"{what} {name} cannot be read ({why}); expected {kind} that can be read") from None
    if stat.S_ISDIR(st.st_mode):
        raise ParameterError(f"{what} {name} is a directory; expected {kind}")
    if not stat.S_ISREG(st.st_mode):
        raise ParameterError(f"{what} {name} is not a regular file (a FIFO, socket or device); expected {kind}")
    if st.st_size > max_bytes:
        raise ParameterError(f"{what} {name} is {st.st_size} bytes; expected {kind} of at most {max_bytes} bytes")


def read_input_bytes(path: str | Path, what: str, max_bytes: int = MAX_INPUT_BYTES) -> bytes:
    """The bytes of the regular file ``path`` of at most ``max_bytes``, a ``what`` the user named.

    The file is checked with ``os.stat`` before it is opened, and opened non-blocking, so a
    FIFO, a device (``/dev/zero``) or a huge file is refused in one line instead of hanging
    or filling the memory.

    Raises:
        ParameterError: if it is missing, not a regular file, too large or unreadable.
    """
    from irp6_mj.errors import ParameterError

    name = repr(str(path))
    check_input_file(path, what, max_bytes, "a TOML file")
    try:
        fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK | getattr(os, "O_NOCTTY", 0))
    except OSError as exc:
        raise ParameterError(f"{what} {name} cannot be read ({exc.strerror}); expected a readable TOML file") from None
    try:
        st = os.fstat(fd)  # the file opened, not one swapped in after the check
        if not stat.S_ISREG(st.st_mode):
            raise ParameterError(f"{what} {name} is not a regular file; expected a TOML file")
        data = os.read(fd, max_bytes + 1)
    except OSError as exc:
        raise ParameterError(f"{what} {name} cannot be read ({exc.strerror}); expected a readable TOML file") from None
    finally:
        os.close(fd)
    if len(data) > max_bytes:
        raise ParameterError(f"{what} {name} is over {max_bytes} bytes; expected a TOML file of at most that")
    return data


def read_toml(path: str | Path, what: str) -> dict[str, Any]:
    """The TOML file ``path``, a ``what`` (e.g. "parameter file") the user named
    (read by :func:`read_input_bytes`: a regular file of at most :data:`MAX_INPUT_BYTES`;
    UTF-8, a byte-order mark before it allowed).

    Raises:
        ParameterError: if it is missing, not a regular file, too large, unreadable, not
            UTF-8, binary or not TOML.
    """
    import tomllib

    from irp6_mj.errors import ParameterError

    name = repr(str(path))
    data = read_input_bytes(path, what)
    try:
        text = data.decode("utf-8-sig")  # a leading byte-order mark (Windows editors write one) is not TOML's
    except UnicodeDecodeError:
        raise ParameterError(f"{what} {name} is not UTF-8 text; expected a TOML file") from None
    if "\x00" in text:
        raise ParameterError(f"{what} {name} holds NUL bytes (a binary file); expected a TOML file")
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ParameterError(f"{what} {name} is not valid TOML: {exc}") from None
    except RecursionError:
        raise ParameterError(f"{what} {name} nests too deeply; expected a TOML parameter file") from None

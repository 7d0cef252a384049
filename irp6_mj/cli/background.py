"""Work done in a second process while the command goes on (the figures of ``irp6 compare``
are written while its videos render, on the second core).

The child is started fresh (``spawn``: no fork of a process holding OpenGL contexts, ffmpeg
pipes and the signal handlers of :func:`irp6_mj.cli.common.signals_raise`) and ignores
SIGINT: Ctrl-C reaches the whole process group, and the parent alone decides. Whenever the
block is left by an exception (Ctrl-C, SIGTERM, a failure of either process) the child is
stopped and reaped before the exception goes on, so nothing writes into an output folder
after it was removed (:func:`irp6_mj.cli.outputs.output_folder`).
"""

from __future__ import annotations

import signal
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import Any

from irp6_mj.io import signals_held


def _ignore_interrupts() -> None:
    # The child inherits the signal mask of the moment it was started (SIGINT and SIGTERM held
    # back): let SIGTERM through again, so that the parent can stop it, and ignore SIGINT.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT, signal.SIGTERM})


def _child(conn: Any, fn: Callable[..., Any], args: tuple) -> None:
    """The child's body: ``fn(*args)``'s result, or the exception it raised, sent back."""
    _ignore_interrupts()
    try:
        conn.send((True, fn(*args)))
    except Exception as exc:  # noqa: BLE001 (handed to the parent, which raises it)
        conn.send((False, exc))
    finally:
        conn.close()


@contextmanager
def in_background(fn: Callable[..., Any], *args: Any) -> Iterator[Callable[[], Any]]:
    """Run ``fn(*args)`` in a spawned child process during the block.

    ``fn`` and ``args`` must pickle (``fn`` a module-level function). Yields ``wait()``,
    which blocks until the child has finished and returns ``fn``'s result, or raises the
    exception ``fn`` raised. Leaving the block without having waited, or by an exception,
    terminates the child and waits for it to end (one process, no pool: nothing is
    started again behind the parent's back).
    """
    import multiprocessing

    ctx = multiprocessing.get_context("spawn")
    held = {signal.SIGINT, signal.SIGTERM}
    recv, send = ctx.Pipe(duplex=False)
    proc = None
    try:
        with signals_held():  # no signal while the child starts but is not yet ours (delivered after)
            old = signal.pthread_sigmask(signal.SIG_BLOCK, held)  # and the child starts with them blocked
            try:
                proc = ctx.Process(target=_child, args=(send, fn, args), daemon=True)
                proc.start()
            finally:
                signal.pthread_sigmask(signal.SIG_SETMASK, old)
        send.close()

        def wait() -> Any:
            try:
                ok, value = recv.recv()
            except EOFError:
                raise RuntimeError(f"the second process ended without a result (exit code {proc.exitcode})") from None
            if not ok:
                raise value
            return value

        yield wait
    finally:  # signals held: a Ctrl-C or SIGTERM now waits until the child is reaped
        with signals_held():
            if proc is not None and proc.pid is not None:  # started (a failed start leaves no process)
                proc.terminate()  # stops a child still at work (a finished one is unaffected)
                proc.join()  # and reaps it
            send.close()
            recv.close()

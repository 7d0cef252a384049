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


def _ignore_interrupts() -> None:
    # The child inherits the signal mask of the moment it was started (SIGINT and SIGTERM held
    # back): let SIGTERM through again, so that the parent can stop it, and ignore SIGINT.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT, signal.SIGTERM})


@contextmanager
def in_background(fn: Callable[..., Any], *args: Any) -> Iterator[Callable[[], Any]]:
    """Run ``fn(*args)`` in a spawned child process during the block.

    ``fn`` and ``args`` must pickle (``fn`` a module-level function). Yields ``wait()``,
    which blocks until the child has finished and returns ``fn``'s result, or raises the
    exception ``fn`` raised. Leaving the block without having waited, or by an exception,
    terminates the child and waits for it to end.
    """
    import multiprocessing

    pool = None
    try:
        held = {signal.SIGINT, signal.SIGTERM}
        old = signal.pthread_sigmask(signal.SIG_BLOCK, held)  # no signal while the child starts but is not yet ours
        try:
            pool = multiprocessing.get_context("spawn").Pool(1, initializer=_ignore_interrupts)
        finally:
            signal.pthread_sigmask(signal.SIG_SETMASK, old)
        result = pool.apply_async(fn, args)
        yield result.get
    finally:
        if pool is not None:  # signals held: a Ctrl-C or SIGTERM now waits until the child is reaped
            old = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT, signal.SIGTERM})
            try:
                pool.terminate()  # stops a child still at work
                pool.join()  # and reaps it
            finally:
                signal.pthread_sigmask(signal.SIG_SETMASK, old)

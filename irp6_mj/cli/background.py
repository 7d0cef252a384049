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
    signal.signal(signal.SIGINT, signal.SIG_IGN)


@contextmanager
def in_background(fn: Callable[..., Any], *args: Any) -> Iterator[Callable[[], Any]]:
    """Run ``fn(*args)`` in a spawned child process during the block.

    ``fn`` and ``args`` must pickle (``fn`` a module-level function). Yields ``wait()``,
    which blocks until the child has finished and returns ``fn``'s result, or raises the
    exception ``fn`` raised. Leaving the block without having waited, or by an exception,
    terminates the child and waits for it to end.
    """
    import multiprocessing

    pool = multiprocessing.get_context("spawn").Pool(1, initializer=_ignore_interrupts)
    try:
        result = pool.apply_async(fn, args)
        yield result.get
        pool.close()
    finally:
        pool.terminate()  # stops a child still at work; returns once it is reaped
        pool.join()

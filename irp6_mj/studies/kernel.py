"""One BLAS kernel for the reproduction's arithmetic, on every x86-64 machine.

numpy's bundled OpenBLAS picks its kernel (the code of its dot products and matrix
products) from the CPU at load time: SkylakeX, Haswell, Zen, Sandybridge, ... Each kernel
rounds differently (fused multiply-adds, summation order), and a closed loop that amplifies
round-off (the hybrid with the paper's gains, Reading 19) turns those last bits into
different runs; even stable runs differ in their 12th digit. So does the number of BLAS
threads. :func:`call_pinned` runs a function in a child process with one BLAS thread whose
OpenBLAS runs :data:`PINNED_KERNEL`, the baseline every x86-64 CPU accepts (OpenBLAS's
``OPENBLAS_CORETYPE``, the analogue of MKL's conditional numerical reproducibility): the
report's runs, ensembles included, are then the same bits on any x86-64 CPU with the same
numpy, whatever kernel and core count the machine has. Elsewhere (ARM, a numpy without
OpenBLAS) only the thread count is pinned; its ensembles' digits may differ within their
ranges.
"""

from __future__ import annotations

import os
import platform
import signal
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import Any, TypeVar

from irp6_mj.errors import Irp6Error

T = TypeVar("T")

PINNED_KERNEL = "Prescott"
"""The ``OPENBLAS_CORETYPE`` of the reproduction's arithmetic: OpenBLAS's baseline x86-64
kernel (SSE2/SSE3, no FMA), which every x86-64 CPU runs."""
PINNED_THREADS = ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS")
"""The BLAS thread counts pinned to 1: a product split over threads sums in another order
(with 2 threads the hybrid's ensemble members already differ from 1 thread's), and the
default count is the machine's core count."""


def pinning_applies() -> bool:
    """Whether this machine has OpenBLAS kernels to pin (x86-64)."""
    return platform.machine().lower() in ("x86_64", "amd64")


def pinned_environment() -> dict[str, str]:
    """The environment variables :func:`call_pinned`'s child computes under: one BLAS
    thread, and on x86-64 ``OPENBLAS_CORETYPE`` = :data:`PINNED_KERNEL`."""
    env = dict.fromkeys(PINNED_THREADS, "1")
    if pinning_applies():
        env["OPENBLAS_CORETYPE"] = PINNED_KERNEL
    return env


def runs_pinned() -> bool:
    """Whether this process already computes as :func:`call_pinned`'s child does (its
    environment holds :func:`pinned_environment`, read when numpy was imported)."""
    return all(os.environ.get(k) == v for k, v in pinned_environment().items())


@contextmanager
def child_environment(values: dict[str, str]) -> Iterator[None]:
    """Within the block, the environment holds ``values`` (child processes started then
    read them, e.g. OpenBLAS's settings when they import numpy); this process's
    environment is restored after."""
    old = {k: os.environ.get(k) for k in values}
    os.environ.update(values)
    try:
        yield
    finally:
        for k, v in old.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


def _child(conn: Any, fn: Callable[..., Any], args: tuple, kwargs: dict) -> None:
    try:
        result: tuple[bool, Any] = (True, fn(*args, **kwargs))
    except BaseException as exc:  # sent to the parent, which raises it (Ctrl-C included)
        result = (False, exc)
    # The result is ready: a second Ctrl-C (the parent's, after the terminal's) must not
    # interrupt sending it and print a traceback from multiprocessing.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        conn.send(result)
    except Exception as exc:  # a result or exception that does not pickle: said in one line
        conn.send((False, Irp6Error(f"the pinned child's result could not be sent back: {exc}")))
    finally:
        conn.close()


def call_pinned(fn: Callable[..., T], *args: Any, **kwargs: Any) -> T:
    """``fn(*args, **kwargs)`` computed under :func:`pinned_environment`: in a spawned child
    process (``fn`` and its arguments must pickle; ``fn`` by name, a module-level function),
    or here when :func:`runs_pinned`. The child's exception is raised here; an interrupt or
    failure here ends the child first.

    Raises:
        Irp6Error: if the child exits without a result.
    """
    if runs_pinned():
        return fn(*args, **kwargs)
    import multiprocessing as mp

    ctx = mp.get_context("spawn")
    receive, send = ctx.Pipe(duplex=False)
    try:
        with child_environment(pinned_environment()):
            child = ctx.Process(target=_child, args=(send, fn, args, kwargs), name="irp6-pinned-blas")
            child.start()
    except Exception as exc:  # e.g. an argument that does not pickle
        receive.close()
        raise Irp6Error(f"the child computing under OPENBLAS_CORETYPE={PINNED_KERNEL} did not start: {exc}") from None
    finally:
        send.close()
    try:
        try:
            ok, value = receive.recv()
        except EOFError:
            child.join()
            raise Irp6Error(f"the child computing under OPENBLAS_CORETYPE={PINNED_KERNEL} exited with "
                            f"status {child.exitcode} and no result") from None  # fmt: skip
        child.join()
    finally:
        if child.is_alive():  # interrupted here: the child unwinds as from Ctrl-C (its own pools too), else ends
            child.join(1.0)  # a terminal's Ctrl-C reached it too: let it unwind before a second one
        if child.is_alive():
            os.kill(child.pid, signal.SIGINT)
            child.join(5.0)
            if child.is_alive():
                child.terminate()
                child.join()
        receive.close()
    if not ok:
        raise value
    return value

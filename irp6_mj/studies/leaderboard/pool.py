"""Running the leaderboard's runs: in this process, a local pool that stops when asked, or Ray.

The local pool (:func:`run_all`) hands each finished record to ``on_result`` in this
process (which saves it atomically), so an interrupted sweep keeps every finished record
and leaves no partial one. Its workers ignore SIGINT (Ctrl-C reaches this process, not a
worker mid-run); on Ctrl-C, SIGTERM (once the command line turns it into an exception) or
any error, the pool's workers are terminated at once, so the sweep stops in well under
a second whatever run is in flight.

``--workers`` is at most :func:`available_cores` (more is refused, in one line).
"""

from __future__ import annotations

import os
import signal
import sys
from collections.abc import Callable, Sequence
from typing import Any

from irp6_mj.errors import ParameterError
from irp6_mj.validation import check_count

_THREAD_VARS = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")


def available_cores() -> int:
    """The CPU cores this process may run on."""
    if hasattr(os, "sched_getaffinity"):
        return len(os.sched_getaffinity(0))
    return os.cpu_count() or 1


def check_workers(workers: Any, backend: str = "local", address: str | None = None) -> int | None:
    """``workers`` validated: an integer in [1, :func:`available_cores`] (``None``: all cores).

    A Ray cluster (``address`` given) has its own CPUs: there the core limit does not apply.

    Raises:
        ParameterError: naming the value and the allowed range.
    """
    if workers is None:
        return None
    workers = check_count(workers, "workers", 1)
    cores = available_cores()
    if workers > cores and not (backend == "ray" and address):
        raise ParameterError(f"workers = {workers} is more than this machine's {cores} cores; expected 1 to {cores}")
    return workers


def _call(run: Any) -> dict[str, Any]:
    """:func:`irp6_mj.studies.leaderboard.tasks.execute_task`, looked up at call time (so a
    test that patches it in this process replaces the simulation)."""
    import irp6_mj.studies.leaderboard.tasks as tasks

    return tasks.execute_task(run)


def _ignore_sigint() -> None:
    signal.signal(signal.SIGINT, signal.SIG_IGN)


def _progress(total: int, enabled: bool | None):
    from tqdm import tqdm

    from irp6_mj.studies.robustness.backends import LineProgress

    if enabled is None and not sys.stderr.isatty():
        return LineProgress(total, "leaderboard")
    return tqdm(total=total, desc="leaderboard", unit="run", file=sys.stderr, disable=enabled is False, leave=False)


def run_all(
    runs: Sequence[Any],
    on_result: Callable[[dict[str, Any]], None],
    *,
    backend: str = "local",
    workers: int | None = None,
    address: str | None = None,
    progress: bool | None = None,
) -> None:
    """Run ``runs``, calling ``on_result(record)`` here as each finishes (in completion order).

    Args:
        runs: :class:`~irp6_mj.studies.leaderboard.tasks.Run` records.
        on_result: called in this process with each finished record.
        backend: ``local`` (a process pool; one worker: this process) or ``ray``.
        workers: processes, at most :func:`available_cores` (default: all of them).
        address: Ray cluster address (ray only).
        progress: a progress bar (default: a line per tenth of the runs without a terminal).
    """
    workers = check_workers(workers, backend, address)
    if not runs:
        return
    if backend == "ray":
        from irp6_mj.studies.robustness.backends import execute

        execute(list(runs), backend="ray", workers=workers, address=address, progress=progress, worker=_call,
                on_result=lambda _run, record: on_result(record), desc="leaderboard")  # fmt: skip
        return
    workers = min(workers or available_cores(), len(runs))
    with _progress(len(runs), progress) as bar:
        if workers == 1:
            for r in runs:
                on_result(_call(r))
                bar.update()
            return
        import multiprocessing as mp

        # One BLAS thread per worker; the children read the environment when they import numpy.
        saved = {v: os.environ.get(v) for v in _THREAD_VARS}
        os.environ.update(dict.fromkeys(_THREAD_VARS, "1"))
        try:
            pool = mp.get_context("spawn").Pool(workers, initializer=_ignore_sigint)
        finally:
            for v, old in saved.items():
                if old is None:
                    os.environ.pop(v, None)
                else:
                    os.environ[v] = old
        try:
            for record in pool.imap_unordered(_call, runs, chunksize=1):
                on_result(record)
                bar.update()
        except BaseException:  # Ctrl-C, SIGTERM, a failed run: stop every worker now
            pool.terminate()
            pool.join()
            raise
        pool.close()
        pool.join()

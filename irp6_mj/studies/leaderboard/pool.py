"""Running the leaderboard's runs: in this process, a local pool that stops when asked, or Ray.

The local pool (:func:`run_all`: spawned worker processes fed by a queue) hands each
finished record to ``on_result`` in this process (which saves it atomically), so an
interrupted sweep keeps every finished record and leaves no partial one. Its workers
ignore SIGINT (Ctrl-C reaches this process, not a worker mid-run); on Ctrl-C, SIGTERM
(once the command line turns it into an exception) or any error, the workers are
terminated at once, so the sweep stops in well under a second whatever run is in
flight. A worker that dies (killed, out of memory) or a run that raises stops the sweep
with a :class:`WorkerError`, never a hang.

``--workers`` is at most :func:`available_cores` (more is refused, in one line).
"""

from __future__ import annotations

import signal
import sys
from collections.abc import Callable, Sequence
from typing import Any

from irp6_mj.errors import Irp6Error
from irp6_mj.studies.robustness.backends import available_cores, check_workers, one_blas_thread_for_children


class WorkerError(Irp6Error):
    """A worker process died, or a run raised in it (the finished records are kept)."""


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
        _run_processes(runs, on_result, workers, bar)


def _worker(todo: Any, done: Any) -> None:
    """A worker process: run each ``(index, run)`` of ``todo`` until ``None``, put
    ``(index, record, error)`` on ``done``."""
    _ignore_sigint()
    while (item := todo.get()) is not None:
        i, run = item
        try:
            done.put((i, _call(run), None))
        except Exception as exc:  # reported in the main process, which stops the sweep
            done.put((i, None, f"{type(exc).__name__}: {' '.join(str(exc).split())}"[:300]))


def _run_processes(runs: Sequence[Any], on_result: Callable[[dict[str, Any]], None], workers: int, bar: Any) -> None:
    import multiprocessing as mp
    import queue

    ctx = mp.get_context("spawn")
    todo, done = ctx.Queue(), ctx.Queue()
    for item in enumerate(runs):
        todo.put(item)
    for _ in range(workers):
        todo.put(None)
    # One BLAS thread per worker; the children read the environment when they import numpy.
    procs = [ctx.Process(target=_worker, args=(todo, done), daemon=True) for _ in range(workers)]
    with one_blas_thread_for_children():
        for p in procs:
            p.start()
    try:
        for _ in range(len(runs)):
            while True:
                try:
                    i, record, error = done.get(timeout=0.2)
                    break
                except queue.Empty:
                    dead = [p.exitcode for p in procs if p.exitcode not in (None, 0)]
                    if dead:
                        raise WorkerError(f"a worker process died (exit status {dead[0]}); the records finished "
                                          "so far are kept") from None  # fmt: skip
            if error is not None:
                raise WorkerError(f"run {runs[i].key} failed: {error}")
            on_result(record)
            bar.update()
    finally:  # done, Ctrl-C, SIGTERM or a failure: no worker outlives the sweep
        for p in procs:
            if p.is_alive():
                p.terminate()
        for p in procs:
            p.join(timeout=5.0)
        for q in (todo, done):
            q.cancel_join_thread()  # what is still queued is dropped, not flushed at exit
            q.close()

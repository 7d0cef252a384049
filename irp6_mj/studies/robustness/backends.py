"""Where a study's tasks run: a local process pool (or this process) or a Ray cluster.

Results come back in task order, never in completion order, so both backends give the
same numbers for the same seeds."""

from __future__ import annotations

import os
import sys
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import Any

from irp6_mj.errors import Irp6Error, ParameterError
from irp6_mj.studies.kernel import child_environment
from irp6_mj.studies.robustness.tasks import Task
from irp6_mj.validation import check_count


class BackendError(Irp6Error):
    """The requested execution backend is unavailable (Ray missing, cluster unreachable)."""


RAY_HINT = 'the ray backend needs Ray, which is not installed; install it with: pip install -e ".[ray]"'

BACKENDS = ("local", "ray")


def _worker_function() -> Callable[[Task], dict[str, Any]]:
    """:func:`~irp6_mj.studies.robustness.tasks.execute_task`, looked up on its importable module
    :mod:`irp6_mj.studies.robustness.tasks` at call time (never a ``__main__`` copy), so other
    processes find it by name. Every backend, this process included, runs tasks through
    it: patch ``irp6_mj.studies.robustness.tasks.execute_task`` to replace the simulation."""
    import irp6_mj.studies.robustness.tasks as tasks

    return tasks.execute_task


_THREAD_VARS = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")


@contextmanager
def one_blas_thread_for_children() -> Iterator[None]:
    """Within the block, child processes started then get one BLAS thread each (they read
    the environment when they import numpy); this process's environment is restored after."""
    with child_environment(dict.fromkeys(_THREAD_VARS, "1")):
        yield


Worker = Callable[[Any], dict[str, Any]]
"""A module-level function (picklable by name) that runs one task and returns its record."""
OnResult = Callable[[Any, dict[str, Any]], None]
"""Called in this process with (task, record) as each task finishes, in completion order."""


class LineProgress:
    """Progress without a terminal: a line on stderr at every tenth of the runs."""

    def __init__(self, total: int, desc: str) -> None:
        self.total, self.desc, self.done, self._next = total, desc, 0, 1

    def __enter__(self) -> LineProgress:
        return self

    def __exit__(self, *exc: object) -> None:
        return None

    def update(self, n: int = 1) -> None:
        """Count ``n`` finished runs."""
        self.done += n
        if self.total and self.done * 10 >= self._next * self.total:
            self._next = self.done * 10 // self.total + 1
            print(f"{self.desc}: {self.done}/{self.total} runs", file=sys.stderr, flush=True)


def _progress(total: int, enabled: bool | None, desc: str = "robustness"):
    """A tqdm bar in a terminal; without one (``enabled`` None) :class:`LineProgress`;
    nothing when ``enabled`` is False."""
    from tqdm import tqdm

    if enabled is None:
        if not sys.stderr.isatty():
            return LineProgress(total, desc)
        enabled = True
    return tqdm(total=total, desc=desc, unit="run", file=sys.stderr, disable=not enabled, leave=False)


def _run_local(
    tasks: list[Task], workers: int, progress: bool | None, worker: Worker | None = None,
    on_result: OnResult | None = None, desc: str = "robustness",
) -> list[dict[str, Any]]:  # fmt: skip
    results: list[dict[str, Any] | None] = [None] * len(tasks)
    position = {id(t): i for i, t in enumerate(tasks)}
    with _progress(len(tasks), progress, desc) as bar:
        if workers == 1 or len(tasks) <= 1:
            fn = worker or _worker_function()
            for t in tasks:
                results[position[id(t)]] = fn(t)
                if on_result is not None:
                    on_result(t, results[position[id(t)]])
                bar.update()
            return results  # type: ignore[return-value]
        import multiprocessing as mp
        from concurrent.futures import ProcessPoolExecutor, as_completed

        # One BLAS thread per worker (as Ray gives its workers), so both backends do the
        # same arithmetic; the children read the environment when they import numpy.
        with one_blas_thread_for_children():
            with ProcessPoolExecutor(max_workers=min(workers, len(tasks)), mp_context=mp.get_context("spawn")) as pool:
                fn = worker or _worker_function()
                futures = {pool.submit(fn, t): position[id(t)] for t in tasks}
                for fut in as_completed(futures):
                    i = futures[fut]
                    results[i] = fut.result()
                    if on_result is not None:
                        on_result(tasks[i], results[i])
                    bar.update()
    return results  # type: ignore[return-value]


def _import_ray():
    try:
        import ray
    except ImportError:
        raise BackendError(RAY_HINT) from None
    return ray


def _one_line(exc: BaseException, limit: int = 200) -> str:
    text = " ".join(str(exc).split()) or type(exc).__name__
    return text if len(text) <= limit else text[: limit - 3] + "..."


def _run_ray(
    tasks: list[Task], workers: int | None, address: str | None, progress: bool | None,
    worker: Worker | None = None, on_result: OnResult | None = None, desc: str = "robustness",
) -> list[dict[str, Any]]:  # fmt: skip
    ray = _import_ray()
    started = False
    if not ray.is_initialized():
        kwargs: dict[str, Any] = {"include_dashboard": False, "log_to_driver": False}
        if address is None and workers is not None:
            kwargs["num_cpus"] = workers
        try:
            ray.init(address=address, **kwargs)
        except Exception as exc:  # ConnectionError, ValueError on a bad address, ...
            where = f"the Ray cluster at {address!r}" if address else "a local Ray instance"
            raise BackendError(f"could not start or reach {where}: {_one_line(exc)}") from None
        started = True
    try:
        remote = ray.remote(num_cpus=1)(worker or _worker_function())
        refs = [remote.remote(t) for t in tasks]
        task_of = {ref: t for ref, t in zip(refs, tasks, strict=True)}
        pending = list(refs)
        try:
            with _progress(len(tasks), progress, desc) as bar:
                while pending:
                    done, pending = ray.wait(pending, num_returns=1)
                    if on_result is not None:
                        for ref in done:
                            on_result(task_of[ref], ray.get(ref))
                    bar.update(len(done))
            return list(ray.get(refs))  # in task order, whatever finished first
        except ray.exceptions.RayTaskError as exc:
            cause = getattr(exc, "cause", None)
            if isinstance(cause, Irp6Error):
                raise cause from None
            raise
    finally:
        if started:
            ray.shutdown()


def execute(
    tasks: list[Task],
    *,
    backend: str = "local",
    workers: int | None = None,
    address: str | None = None,
    progress: bool | None = None,
    worker: Worker | None = None,
    on_result: OnResult | None = None,
    desc: str = "robustness",
) -> list[dict[str, Any]]:
    """Run ``tasks`` and return their records in task order.

    Args:
        tasks: from :func:`plan`.
        backend: ``"local"`` (a process pool; ``workers=1`` runs in this process) or
            ``"ray"`` (a Ray cluster at ``address``, or a local Ray instance).
        workers: processes (local) or CPUs of a local Ray instance; default all CPUs.
        address: Ray cluster address (``auto``, ``ray://host:10001``); ray only.
        progress: show a tqdm bar (default: when stderr is a terminal).
        worker: the function that runs one task (default
            :func:`irp6_mj.studies.robustness.tasks.execute_task`); a module-level function, so
            other processes find it by name.
        on_result: called here with (task, record) as each task finishes (e.g. to save
            it, so an interrupted study can resume).
        desc: label of the progress bar.
    """
    backend, workers, address = check_backend(backend, workers, address)
    if backend == "ray":
        return _run_ray(tasks, workers, address, progress, worker, on_result, desc)
    return _run_local(tasks, workers or (os.cpu_count() or 1), progress, worker, on_result, desc)


MAX_WORKERS = 256
"""Most parallel worker processes (or Ray CPUs) a study may ask for."""


def available_cores() -> int:
    """The CPU cores this process may run on."""
    if hasattr(os, "sched_getaffinity"):
        return len(os.sched_getaffinity(0))
    return os.cpu_count() or 1


def check_workers(workers: Any, backend: str = "local", address: str | None = None) -> int | None:
    """``workers`` validated: an integer in [1, :func:`available_cores`] (``None``: all cores).

    A Ray cluster (``address`` given) has its own CPUs: there the core limit does not apply,
    only :data:`MAX_WORKERS`.

    Raises:
        ParameterError: naming the value and the allowed range.
    """
    if workers is None:
        return None
    workers = check_count(workers, "workers", 1)
    if backend == "ray" and address:
        if workers > MAX_WORKERS:
            raise ParameterError(f"workers = {workers} is outside the allowed range: an integer in [1, {MAX_WORKERS}] "
                                 "(each is a process with its own model)")  # fmt: skip
        return workers
    cores = available_cores()
    if workers > cores:
        raise ParameterError(f"workers = {workers} is more than this machine's {cores} cores; expected 1 to {cores}")
    return workers


def check_backend(backend: str, workers: Any, address: Any) -> tuple[str, int | None, str | None]:
    """Validate the execution options (``workers``: :func:`check_workers`)."""
    if backend not in BACKENDS:
        raise ParameterError(f"backend must be one of {list(BACKENDS)}, got {backend!r}")
    if address is not None:
        if backend != "ray":
            raise ParameterError(f"address {address!r} is only used with backend 'ray', got backend {backend!r}")
        if not isinstance(address, str) or not address.strip():
            raise ParameterError(f"address must be a Ray address such as 'auto' or 'ray://host:10001', got {address!r}")
        address = address.strip()
    workers = check_workers(workers, backend, address)
    if backend == "ray":
        _import_ray()
    return backend, workers, address

"""The process-wide settings the ``irp6`` command makes for itself (importing :mod:`irp6_mj`
makes none): the headless OpenGL backend, one BLAS thread, and a line on stderr when numba
first compiles a kernel.

:func:`process_settings` must run before :mod:`numpy` and :mod:`mujoco` are imported, which
is why :mod:`irp6_mj.cli` imports its sub-commands only inside :func:`irp6_mj.cli.main`.
"""

from __future__ import annotations

import os
import sys
from typing import Any

BLAS_THREAD_VARS = ("OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "OMP_NUM_THREADS")
"""The BLAS thread-count variables; each left as the user set it, else 1."""


def process_settings(environ: Any = None) -> None:
    """Choose the headless EGL backend unless ``MUJOCO_GL`` is set (and the matching
    ``PYOPENGL_PLATFORM``), and one BLAS thread unless the user chose a count: the
    controllers' matrices are small, and a split matrix-vector product competes with the
    simulation loop. Takes effect for libraries imported after this call.
    """
    env = os.environ if environ is None else environ
    env.setdefault("MUJOCO_GL", "egl")
    if env["MUJOCO_GL"] in ("egl", "osmesa"):
        env.setdefault("PYOPENGL_PLATFORM", env["MUJOCO_GL"])
    for var in BLAS_THREAD_VARS:
        env.setdefault(var, "1")


class _NumbaNotice:
    """An import hook that, once :mod:`numba` is imported, prints one line at its first
    compilation (a cache miss: the first run after install or after a kernel changed)."""

    def __init__(self) -> None:
        self.said = False

    def find_spec(self, name: str, path: Any = None, target: Any = None) -> Any:
        if name != "numba.core.dispatcher":
            return None
        sys.meta_path.remove(self)
        import importlib.util

        spec = importlib.util.find_spec(name)
        if spec is None or spec.loader is None:
            return spec
        loader, notice = spec.loader, self

        class _Loader:
            def create_module(self, s: Any) -> Any:
                return loader.create_module(s)

            def exec_module(self, module: Any) -> None:
                loader.exec_module(module)  # type: ignore[union-attr]
                notice.install()

        spec.loader = _Loader()  # type: ignore[assignment]
        return spec

    def install(self) -> None:
        from numba.core import event

        notice = self

        class _Listener(event.Listener):
            def on_start(self, ev: Any) -> None:
                if not notice.said:
                    notice.said = True
                    print("irp6: numba is compiling the MPC kernels (once, then cached: about 5 s, 15 s with a time-varying model)",
                          file=sys.stderr, flush=True)  # fmt: skip

            def on_end(self, ev: Any) -> None:
                pass

        event.register("numba:compile", _Listener())


def announce_numba_compilation() -> None:
    """Print one line on stderr when numba first compiles in this process (nothing if its
    kernels load from the cache)."""
    if "numba.core.dispatcher" in sys.modules:
        _NumbaNotice().install()
    elif not any(isinstance(f, _NumbaNotice) for f in sys.meta_path):
        sys.meta_path.insert(0, _NumbaNotice())

"""The machine the bench runs on: CPU, software versions, BLAS and its threads
(:func:`machine_info`, :func:`blas_info`), and :func:`limit_blas_threads`."""

from __future__ import annotations

import importlib.metadata
import importlib.util
import os
import platform
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np


def _version(dist: str) -> str | None:
    try:
        return importlib.metadata.version(dist)
    except importlib.metadata.PackageNotFoundError:
        return None


def _cpu_model() -> str:
    try:
        with open("/proc/cpuinfo") as fh:
            for line in fh:
                if line.lower().startswith(("model name", "hardware", "processor\t: arm")):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine() or "unknown"


def load_average() -> list[float] | None:
    """The 1, 5 and 15 minute load averages (None where the OS has none)."""
    try:
        return [round(x, 2) for x in os.getloadavg()]
    except (OSError, AttributeError):
        return None


def machine_info(*, gl: bool = True) -> dict[str, Any]:
    """The machine and software the bench runs on.

    Args:
        gl: also create a small OpenGL context to name the GL renderer.
    """
    from irp6_mj.visual.gl import gl_backend

    try:
        usable = len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - not on Linux
        usable = os.cpu_count()
    info: dict[str, Any] = {
        "cpu_model": _cpu_model(),
        "cpu_count": os.cpu_count(),
        "cpu_usable": usable,
        "platform": platform.platform(),
        "python": platform.python_version(),
        "python_implementation": platform.python_implementation(),
        "numpy": _version("numpy"),
        "scipy": _version("scipy"),
        "mujoco": _version("mujoco"),
        "osqp": _version("osqp"),
        "daqp": _version("daqp"),
        "peers": {d: _version(d) for d in ("quadprog", "clarabel", "proxsuite", "piqp", "numba")},
        "mujoco_gl": gl_backend(),
        "blas": blas_info(),
        "gl_renderer": None,
        "load_average_start": load_average(),
    }
    if gl:
        from irp6_mj.errors import RenderError
        from irp6_mj.visual.gl import check_gl

        try:
            line = check_gl()  # "MUJOCO_GL=egl: <renderer> / OpenGL <version>"
            info["gl_renderer"] = line.split(": ", 1)[1] if ": " in line else None
        except RenderError as exc:
            info["gl_renderer"] = f"unavailable: {exc}"
    return info


_OPENBLAS_SYMBOLS = (
    ("scipy_openblas_get_num_threads64_", "scipy_openblas_set_num_threads64_", "scipy_openblas_get_config64_"),
    ("scipy_openblas_get_num_threads", "scipy_openblas_set_num_threads", "scipy_openblas_get_config"),
    ("openblas_get_num_threads64_", "openblas_set_num_threads64_", "openblas_get_config64_"),
    ("openblas_get_num_threads", "openblas_set_num_threads", "openblas_get_config"),
)


def _openblas_libraries() -> list[tuple[str, Any, Any, str, str]]:
    """The OpenBLAS builds bundled with numpy and SciPy: (file name, get, set, config,
    kernel: the core type it runs, which ``OPENBLAS_CORETYPE`` overrides)."""
    import ctypes
    import glob

    found = []
    for pkg in ("numpy", "scipy"):
        try:
            spec = importlib.util.find_spec(pkg)
        except (ImportError, ValueError):
            continue
        if spec is None or not spec.origin:
            continue
        libdir = Path(spec.origin).parent.parent / f"{pkg}.libs"
        for path in sorted(glob.glob(str(libdir / "*openblas*.so*"))):
            try:
                lib = ctypes.CDLL(path)
            except OSError:
                continue
            for get, set_, cfg in _OPENBLAS_SYMBOLS:
                if hasattr(lib, get) and hasattr(lib, set_):
                    config = ""
                    if hasattr(lib, cfg):
                        f = getattr(lib, cfg)
                        f.restype = ctypes.c_char_p
                        config = (f() or b"").decode(errors="replace").strip()
                    kernel = ""
                    core = get.replace("get_num_threads", "get_corename")
                    if hasattr(lib, core):
                        g = getattr(lib, core)
                        g.restype = ctypes.c_char_p
                        kernel = (g() or b"").decode(errors="replace").strip()
                    found.append((Path(path).name, getattr(lib, get), getattr(lib, set_), config, kernel))
                    break
    return found


def blas_info() -> dict[str, Any]:
    """The BLAS numpy uses, the thread count of each bundled OpenBLAS, and the thread variables."""
    info: dict[str, Any] = {"numpy_blas": None, "openblas": {}, "env": {}}
    try:
        cfg = np.show_config(mode="dicts")  # type: ignore[call-arg]
        blas = cfg.get("Build Dependencies", {}).get("blas", {})
        info["numpy_blas"] = f"{blas.get('name')} {blas.get('version')}".strip()
    except Exception:  # an older numpy without mode="dicts": the name stays unknown
        pass
    for name, get, _set, config, kernel in _openblas_libraries():
        info["openblas"][name] = {"threads": int(get()), "config": config, "kernel": kernel}
    for var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_CORETYPE"):
        info["env"][var] = os.environ.get(var)
    return info


@contextmanager
def limit_blas_threads(n: int | None) -> Iterator[None]:
    """Run the block with every bundled OpenBLAS set to ``n`` threads (None: unchanged)."""
    if n is None:
        yield
        return
    libs = _openblas_libraries()
    before = [(get(), set_) for _name, get, set_, _cfg, _kernel in libs]
    for _old, set_ in before:
        set_(int(n))
    try:
        yield
    finally:
        for old, set_ in before:
            set_(int(old))

"""Importing the package changes no process-wide setting; the ``irp6`` command makes its own."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

PROBE = """
import json, os, sys
from threadpoolctl import threadpool_info
import numpy
before_env, before_pools = dict(os.environ), [p["num_threads"] for p in threadpool_info()]
import irp6_mj, irp6_mj.cli
from irp6_mj import parameter_set, PAPER  # the lazy exports load numpy-side modules too
parameter_set("paper"), PAPER
after_env, after_pools = dict(os.environ), [p["num_threads"] for p in threadpool_info()]
changed = sorted(k for k in set(before_env) | set(after_env) if before_env.get(k) != after_env.get(k))
print(json.dumps({"changed": changed, "pools": [before_pools, after_pools]}))
"""


def test_importing_irp6_mj_changes_no_environment_or_thread_pool():
    """In a fresh interpreter without MUJOCO_GL or BLAS thread variables, importing irp6_mj
    (and its CLI module, and using its exports) leaves os.environ and every BLAS/OpenMP
    thread pool as they were."""
    pytest.importorskip("threadpoolctl")
    env = {k: v for k, v in __import__("os").environ.items()
           if k not in ("MUJOCO_GL", "PYOPENGL_PLATFORM", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "OMP_NUM_THREADS")}  # fmt: skip
    proc = subprocess.run([sys.executable, "-c", PROBE], capture_output=True, text=True, env=env, check=True)
    out = json.loads(proc.stdout)
    assert out["changed"] == [] and out["pools"][0] == out["pools"][1]


def test_the_cli_sets_what_it_needs_unless_the_user_chose():
    """process_settings: EGL and one BLAS thread by default, the user's choice kept."""
    from irp6_mj.cli.setup import process_settings

    env: dict[str, str] = {}
    process_settings(env)
    assert env == {"MUJOCO_GL": "egl", "PYOPENGL_PLATFORM": "egl", "OPENBLAS_NUM_THREADS": "1",
                   "MKL_NUM_THREADS": "1", "OMP_NUM_THREADS": "1"}  # fmt: skip
    env = {"MUJOCO_GL": "glfw", "OMP_NUM_THREADS": "4"}
    process_settings(env)
    assert env["MUJOCO_GL"] == "glfw" and "PYOPENGL_PLATFORM" not in env and env["OMP_NUM_THREADS"] == "4"


def test_version_option(capsys):
    """``irp6 --version`` prints the package version and exits 0."""
    from irp6_mj import __version__
    from irp6_mj.cli import main

    with pytest.raises(SystemExit) as exc:
        main(["--version"])
    assert exc.value.code == 0 and capsys.readouterr().out.strip() == f"irp6 {__version__}"


def test_first_numba_compilation_is_announced_once(tmp_path):
    """With an empty numba cache, the first compilation prints one line on stderr; a
    second process that loads the cache prints none."""
    script = ("from irp6_mj.cli.setup import announce_numba_compilation\nannounce_numba_compilation()\n"
              "from numba import njit\n@njit(cache=True)\ndef f(x):\n    return x + 1\n@njit(cache=True)\n"
              "def g(x):\n    return x * 2\nf(1); g(1)\n")  # fmt: skip
    (tmp_path / "k.py").write_text(script)
    env = {**__import__("os").environ, "NUMBA_CACHE_DIR": str(tmp_path / "cache"), "PYTHONPATH": str(tmp_path)}
    runs = [subprocess.run([sys.executable, "-c", "import k"], capture_output=True, text=True, env=env, cwd=tmp_path,
                           check=True).stderr for _ in range(2)]  # fmt: skip
    assert runs[0].count("numba is compiling") == 1 and "numba" not in runs[1]

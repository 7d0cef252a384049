"""The package's architecture: layered imports pointing down only, no import cycle, no
private name imported from another module, the analytic dynamics free of MuJoCo, and a
public API that the README and the notebook use alone."""

from __future__ import annotations

import ast
import json
import re
import subprocess
import sys
from pathlib import Path

import pytest

import irp6_mj

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "irp6_mj"
LAYERS = {"errors": 0, "io": 0, "validation": 0, "model": 1, "control": 2, "simulation": 3, "visual": 4,
          "studies": 5, "cli": 6}  # fmt: skip
"""Layer of each top-level module or subpackage: imports may point to the same or a lower one."""


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _is_module(dotted: str) -> bool:
    p = ROOT / dotted.replace(".", "/")
    return p.with_suffix(".py").is_file() or (p / "__init__.py").is_file()


def _imports() -> dict[str, list[tuple[str, str]]]:
    """Module -> [(imported module, imported name)], function-level imports included."""
    out: dict[str, list[tuple[str, str]]] = {}
    for path in sorted(PACKAGE.rglob("*.py")):
        edges = []
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ImportFrom) and node.module and node.module.startswith("irp6_mj"):
                for alias in node.names:
                    sub = f"{node.module}.{alias.name}"
                    edges.append((sub, "") if _is_module(sub) else (node.module, alias.name))
            elif isinstance(node, ast.Import):
                edges += [(a.name, "") for a in node.names if a.name.startswith("irp6_mj")]
        out[_module_name(path)] = edges
    return out


def _layer(module: str) -> int | None:
    parts = module.split(".")
    return LAYERS[parts[1]] if len(parts) > 1 else None


def test_every_module_has_a_layer():
    assert {_module_name(p).split(".")[1] for p in PACKAGE.rglob("*.py") if p.parent != PACKAGE or
            p.name != "__init__.py"} <= set(LAYERS)  # fmt: skip


def test_imports_point_down_only():
    upward = [f"{m} -> {d}" for m, edges in _imports().items() for d, _ in edges
              if _layer(m) is not None and _layer(d) is not None and _layer(d) > _layer(m)]  # fmt: skip
    assert not upward, upward


def test_no_import_cycle():
    imports = _imports()
    graph = {m: {d for d, _ in edges if d in imports and d != m} for m, edges in imports.items()}
    state: dict[str, int] = {}  # 1 on the stack, 2 done

    def visit(m: str, path: list[str]) -> None:
        state[m] = 1
        for d in sorted(graph[m]):
            if state.get(d) == 1:
                pytest.fail("import cycle: " + " -> ".join([*path[path.index(d) :], d]))
            if d not in state:
                visit(d, [*path, d])
        state[m] = 2

    for m in sorted(graph):
        if m not in state:
            visit(m, [m])


def test_no_private_name_is_imported_from_another_module():
    private = [f"{m} <- {d}.{name}" for m, edges in _imports().items() for d, name in edges
               if name.startswith("_") and not name.startswith("__")]  # fmt: skip
    assert not private, private


def test_analytic_dynamics_imports_no_mujoco():
    code = ("import sys; import irp6_mj.model.rne as rne; import numpy as np; "
            "rne.AnalyticDynamics()(np.zeros(6), np.zeros(6)); "
            "assert 'mujoco' not in sys.modules, sorted(m for m in sys.modules if 'mujoco' in m)")  # fmt: skip
    subprocess.run([sys.executable, "-c", code], check=True, cwd=ROOT)


def test_public_api_resolves_and_is_documented():
    for name in irp6_mj.__all__:
        assert getattr(irp6_mj, name) is not None, name
    with pytest.raises(AttributeError):
        irp6_mj.no_such_name  # noqa: B018
    readme = (ROOT / "README.md").read_text()
    section = readme[readme.index("## Python API") :]
    missing = [n for n in irp6_mj.__all__ if f"`{n}`" not in section]
    assert not missing, f"README's Python API section does not list {missing}"


def _code_of_notebook() -> str:
    nb = json.loads((ROOT / "notebooks" / "irp6_stepping.ipynb").read_text())
    return "\n".join("".join(c["source"]) for c in nb["cells"] if c["cell_type"] == "code")


def _code_of_readme() -> str:
    return "\n".join(re.findall(r"```python\n(.*?)```", (ROOT / "README.md").read_text(), re.S))


@pytest.mark.parametrize("source", ["README", "notebook"])
def test_examples_use_the_public_api_only(source):
    code = _code_of_readme() if source == "README" else _code_of_notebook()
    assert "irp6_mj" in code
    deep = [line for line in code.splitlines() if re.search(r"\birp6_mj\.\w", line)]
    assert not deep, deep


OUTSIDE = re.compile("|".join(re.escape(a) + re.escape(b) for a, b in (("../", "shared"), ("shared/", "paper"),
                                                                      ("NOTES", ".md"))) + r"|\bNOTES \d")  # fmt: skip
"""Citations of the reading notes that live outside the repository (spelled in two parts
here, so that this file does not cite them itself)."""


def _tracked_text_files() -> list[Path]:
    out = subprocess.run(["git", "ls-files"], cwd=ROOT, capture_output=True, text=True, check=True).stdout.split()
    return [ROOT / f for f in out if Path(f).suffix in (".py", ".md", ".xml", ".toml", ".ipynb", ".txt")]


def test_the_repository_cites_nothing_outside_itself():
    reading = (ROOT / "docs" / "reading-the-paper.md").read_text()
    items = {int(n) for n in re.findall(r"^(\d+)\. ", reading, re.M)}
    assert items == set(range(1, max(items) + 1))
    outside, unknown = [], []
    for path in _tracked_text_files():
        text = path.read_text(errors="replace")
        if OUTSIDE.search(text):
            outside.append(str(path.relative_to(ROOT)))
        for group in re.findall(r"\bReading ((?:\d+(?:, )?)+)", text):
            unknown += [f"{path.name}: Reading {n}" for n in re.findall(r"\d+", group) if int(n) not in items]
    assert not outside, outside
    assert not unknown, unknown

"""Mutation testing of the control laws, dynamics, arm limits, trajectory, metrics and MPC; writes docs/testing.md.

The modules (``[tool.mutmut] source_paths``): the control laws, the dynamics terms and the
arm's limits, the trajectory, the metrics, the closed loop, and the MPC's problem, terms,
engines (their Python logic) and QP backends. Not part of CI (it takes hours on two cores).

    pip install -e ".[dev,mutation]"
    python scripts/mutation.py            # mutmut run, then the report
    python scripts/mutation.py --report   # the report from the last run only

mutmut (configured in pyproject.toml, ``[tool.mutmut]``) changes one operator, constant or
call at a time in the listed modules and runs the tests that cover the changed function.
A mutant the tests do not notice "survives". Each survivor is either killed by a new
test or explained as equivalent in ``docs/mutation_equivalents.toml``; the report lists
the rest as open.

An explanation is keyed by what survives edits elsewhere in the code: the module, the
function (``Class.method`` or ``function``) and the mutated line's text (the mutant's
changed lines, comments dropped and white space collapsed), not by mutmut's ordinal name
(``...__mutmut_11``), which changes whenever the function gains or loses a mutation site.
An explanation that matches no survivor any more is reported as stale.
"""

from __future__ import annotations

import argparse
import re
import subprocess
import sys
import tomllib
from collections import Counter, defaultdict
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
EQUIVALENTS = ROOT / "docs" / "mutation_equivalents.toml"
REPORT = ROOT / "docs" / "testing.md"


def mutmut(*args: str) -> str:
    out = subprocess.run([sys.executable, "-m", "mutmut", *args], cwd=ROOT, capture_output=True, text=True)
    if out.returncode != 0 and args[0] != "run":
        raise SystemExit(f"mutmut {' '.join(args)} failed: {out.stderr.strip().splitlines()[-1:]}")
    return out.stdout


def module_of(name: str) -> str:
    """``irp6_mj.simulation.metrics.x_compute_metrics__mutmut_3`` -> ``irp6_mj.simulation.metrics``."""
    head = name.split("__mutmut_")[0]
    return head.rsplit(".", 1)[0]


def function_of(name: str) -> str:
    """``...xǁCtcPdControllerǁ__init____mutmut_11`` -> ``CtcPdController.__init__``;
    ``...x_compute_metrics__mutmut_3`` -> ``compute_metrics``."""
    tail = name.split("__mutmut_")[0].rsplit(".", 1)[1]
    if tail.startswith("xǁ"):
        _, cls, method = tail.split("ǁ", 2)
        return f"{cls}.{method}"
    return tail[2:] if tail.startswith("x_") else tail


def _code_only(line: str) -> str:
    """``line`` without its comment, white space collapsed (a quote-aware cut at ``#``)."""
    quote = None
    for i, ch in enumerate(line):
        if quote:
            if ch == quote:
                quote = None
        elif ch in "'\"":
            quote = ch
        elif ch == "#":
            line = line[:i]
            break
    return " ".join(line.split())


def mutated_text(diff: str) -> str:
    """The mutant's changed lines (the ``+`` side of ``mutmut show``'s diff), each without
    its comment and with white space collapsed, joined by newlines ("" for a deletion)."""
    lines = [ln[1:] for ln in diff.splitlines() if ln.startswith("+") and not ln.startswith("+++")]
    return "\n".join(t for t in (_code_only(ln) for ln in lines) if t)


def key_of(name: str, diff: str) -> tuple[str, str, str]:
    """The key of mutant ``name`` whose diff is ``diff``: (module, function, mutated text)."""
    return module_of(name), function_of(name), mutated_text(diff)


def load_equivalents(path: Path = EQUIVALENTS) -> dict[tuple[str, str, str], str]:
    """``docs/mutation_equivalents.toml``: ``[[equivalent]]`` tables of module, function,
    mutated (the text :func:`mutated_text` gives) and why -> {key: why}."""
    if not path.exists():
        return {}
    out = {}
    for e in tomllib.loads(path.read_text()).get("equivalent", []):
        key = (e["module"], e["function"], "\n".join(_code_only(ln) for ln in e["mutated"].splitlines()))
        if key in out:
            raise SystemExit(f"{path.name}: two explanations of {key}")
        out[key] = e["why"]
    return out


def diff_cell(diff: str) -> str:
    """A mutant's changed lines as one table cell."""
    lines = [ln for ln in diff.splitlines() if ln.startswith(("-", "+")) and ln[:3] not in ("---", "+++")]
    return " / ".join(ln.strip() for ln in lines)[:240].replace("|", "\\|")  # inside a table cell


def report() -> str:
    statuses: dict[str, str] = {}
    for line in mutmut("results", "--all", "true").splitlines():
        m = re.match(r"\s*(\S+): (.+)$", line)
        if m:
            statuses[m.group(1)] = m.group(2).strip()
    equivalents = load_equivalents()
    by_module: dict[str, Counter] = defaultdict(Counter)
    for name, status in statuses.items():
        by_module[module_of(name)][status] += 1
    survivors = [n for n, s in statuses.items() if s in ("survived", "no tests")]
    diffs = {n: mutmut("show", n) for n in survivors}
    why = {n: equivalents.get(key_of(n, diffs[n])) for n in survivors}
    why = {n: w for n, w in why.items() if w is not None}
    # An explanation of a module the last run did not finish may match a mutant not yet run:
    # stale only where every mutant of its module was checked.
    unfinished = {module_of(n) for n, st in statuses.items() if st == "not checked"}
    unmatched = set(equivalents) - {key_of(n, diffs[n]) for n in why}
    stale = sorted(k for k in unmatched if k[0] not in unfinished)
    pending = len(unmatched) - len(stale)
    killed = sum(1 for s in statuses.values() if s in ("killed", "timeout"))
    explained = [n for n in survivors if n in why]
    unchecked = sum(1 for s in statuses.values() if s == "not checked")
    open_ = [n for n in survivors if n not in why]
    lines = [
        "# Testing",
        "",
        "Generated by `python scripts/mutation.py` (mutmut, configured in `pyproject.toml`); do not edit by hand.",
        "",
        "The suite (`python -m pytest -q`) checks every control law against its equation at random states "
        "(`tests/test_control_laws.py`, `tests/test_mpc.py`, `tests/test_hybrid.py`), every metric on a "
        "hand-made log (`tests/test_metrics.py`), the dynamics terms against an independent Newton-Euler "
        "model (`tests/test_dynamics.py`). Mutation testing checks the checks: each mutant changes one "
        "operator, constant or call in the modules below, and the tests that cover the changed function "
        "must fail. The compiled kernels of the varying-model engine (`irp6_mj/control/mpc/kernels.py` and `cholesky.py`, numba) "
        "are not mutated (mutmut rewrites Python functions, and numba compiles them before a mutant could run); "
        "`tests/test_kernels.py` checks each kernel against numpy at random inputs, and every step of both engines "
        "is checked against a cold solve of the step's QP (`tests/test_mpc_fixed.py`, `tests/test_mpc_varying.py`).",
        "",
        f"Mutants: {len(statuses)}; killed {killed} ({100.0 * killed / max(len(statuses), 1):.1f} % of all, "
        f"{100.0 * killed / max(len(statuses) - unchecked, 1):.1f} % of those checked; timeouts counted as killed); survived {len(survivors)}, of which {len(explained)} are explained as equivalent "
        f"and {len(open_)} are open; not checked {unchecked}.",
        "",
    ]
    if unchecked:
        mods = sorted({module_of(n) for n, st in statuses.items() if st == "not checked"})
        lines += [f"{unchecked} mutants are not checked: the last run was stopped before them ("
                  + ", ".join(f"`{m}`" for m in mods) + "; each of their mutants runs most of the closed-loop "
                  "tests); `python scripts/mutation.py` resumes it where it stopped.", ""]  # fmt: skip
    lines += [
        "| module | mutants | killed | timeout | survived | explained | not checked |",
        "|---|---:|---:|---:|---:|---:|---:|",
    ]
    for module in sorted(by_module):
        c = by_module[module]
        n = sum(c.values())
        surv = [s for s in survivors if module_of(s) == module]
        lines.append(f"| `{module}` | {n} | {c['killed']} | {c['timeout']} | {len(surv)} "
                     f"| {sum(1 for s in surv if s in why)} | {c['not checked']} |")  # fmt: skip
    lines += ["", "## Survivors explained as equivalent", "", "| mutant | change | why no test can tell |",
              "|---|---|---|"]  # fmt: skip
    for name in sorted(explained):
        lines.append(f"| `{name}` | `{diff_cell(diffs[name])}` | {why[name]} |")
    lines += ["", "## Open survivors", ""]
    if open_:
        lines += ["| mutant | change |", "|---|---|"] + [f"| `{n}` | `{diff_cell(diffs[n])}` |" for n in sorted(open_)]
    else:
        lines.append("None.")
    if pending:
        lines += ["", f"{pending} entries of `docs/mutation_equivalents.toml` match no survivor yet: their modules "
                  "have mutants the last run did not check."]  # fmt: skip
    if stale:
        lines += ["", "## Stale explanations", "", "Entries of `docs/mutation_equivalents.toml` that match no "
                  "survivor (the line was changed, or its mutant is now killed): remove or re-key them.", "",
                  "| module | function | mutated |", "|---|---|---|"]  # fmt: skip
        lines += [f"| `{m}` | `{f}` | `{t}` |".replace("\n", " / ") for m, f, t in stale]
    return "\n".join(lines) + "\n"


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--report", action="store_true", help="only write the report of the last run")
    args = parser.parse_args()
    if not args.report:
        print("+ mutmut run (hours: it resumes where a run stopped)", flush=True)
        subprocess.run([sys.executable, "-m", "mutmut", "run"], cwd=ROOT, check=False)
    text = report()
    tmp = REPORT.with_suffix(".md.tmp")
    tmp.write_text(text)
    tmp.replace(REPORT)
    print(f"wrote {REPORT.relative_to(ROOT)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

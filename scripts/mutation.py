"""Mutation testing of the control laws, dynamics, arm limits, trajectory, metrics and MPC; writes docs/testing.md.

The modules (``[tool.mutmut] source_paths``): the control laws, the dynamics terms and the
arm's limits, the trajectory, the metrics, the closed loop, and the MPC's problem, terms,
engines (their Python logic) and QP backends. Not part of CI (it takes hours on two cores).

    pip install -e ".[dev,mutation]"
    python scripts/mutation.py            # mutmut run, then the report
    python scripts/mutation.py --modules irp6_mj.control.ctc_pd irp6_mj.simulation.rate_limit
                                          # only these modules' mutants, then the report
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

The results of each module are kept in ``docs/mutation_record.json`` (its mutants'
counts by status, its survivors' diffs and the SHA-256 of the module's source they were
found on), so a run of some modules (``--modules``) replaces their results and keeps the
others'. The report marks a module whose source changed after its results were recorded,
and a module with no results.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import re
import subprocess
import sys
import tomllib
from collections import Counter, defaultdict
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
EQUIVALENTS = ROOT / "docs" / "mutation_equivalents.toml"
REPORT = ROOT / "docs" / "testing.md"
RECORD = ROOT / "docs" / "mutation_record.json"
KILLED = ("killed", "timeout")
SURVIVED = ("survived", "no tests")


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


def source_paths() -> dict[str, Path]:
    """The mutated modules (``[tool.mutmut] source_paths``): {dotted module name: source path}."""
    paths = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["mutmut"]["source_paths"]
    return {p.removesuffix(".py").removesuffix("/__init__").replace("/", "."): ROOT / p for p in paths}


def source_sha(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def load_record(path: Path = RECORD) -> dict[str, dict]:
    """``docs/mutation_record.json``: {module: {"source_sha256", "counts": {status: n},
    "survivors": {mutant name: diff}}}."""
    return json.loads(path.read_text())["modules"] if path.exists() else {}


def merged(record: dict[str, dict], statuses: dict[str, str], diffs: dict[str, str], shas: dict[str, str],
           modules: set[str] | None = None) -> dict[str, dict]:  # fmt: skip
    """``record`` with the results of the last run (mutant -> status, survivor -> diff) in
    place of the recorded ones of each module the run checked any mutant of (of ``modules``
    only, where given); the other modules' results are kept as recorded."""
    by_module: dict[str, dict[str, str]] = defaultdict(dict)
    for name, status in statuses.items():
        by_module[module_of(name)][name] = status
    out = dict(record)
    for module, st in by_module.items():
        if (modules is not None and module not in modules) or all(s == "not checked" for s in st.values()):
            continue
        out[module] = {"source_sha256": shas[module], "counts": dict(sorted(Counter(st.values()).items())),
                       "survivors": {n: diffs[n] for n in sorted(st) if st[n] in SURVIVED}}  # fmt: skip
    return dict(sorted(out.items()))


def last_run() -> tuple[dict[str, str], dict[str, str]]:
    """mutmut's results of the last run: mutant -> status, and each survivor's diff."""
    statuses: dict[str, str] = {}
    for line in mutmut("results", "--all", "true").splitlines():
        m = re.match(r"\s*(\S+): (.+)$", line)
        if m:
            statuses[m.group(1)] = m.group(2).strip()
    return statuses, {n: _diff_only(mutmut("show", n)) for n, s in statuses.items() if s in SURVIVED}


def _diff_only(shown: str) -> str:
    """``mutmut show``'s text without its first line (the mutant's name and status)."""
    return shown.split("\n", 1)[1] if shown.startswith("# ") else shown


def report(record: dict[str, dict], shas: dict[str, str]) -> str:
    """docs/testing.md from the record, for the modules ``shas`` names (module -> the
    SHA-256 of its current source)."""
    equivalents = load_equivalents()
    run = {m: record[m] for m in shas if m in record}
    never = sorted(m for m in shas if m not in record)
    edited = sorted(m for m in run if run[m]["source_sha256"] != shas[m])
    diffs = {n: d for m in run for n, d in run[m]["survivors"].items()}
    why = {n: equivalents.get(key_of(n, d)) for n, d in diffs.items()}
    why = {n: w for n, w in why.items() if w is not None}
    counts = {m: Counter(run[m]["counts"]) for m in run}
    total = sum(sum(c.values()) for c in counts.values())
    killed = sum(c[s] for c in counts.values() for s in KILLED)
    unchecked = sum(c["not checked"] for c in counts.values())
    survivors = sorted(diffs)
    explained = [n for n in survivors if n in why]
    open_ = [n for n in survivors if n not in why]
    # An explanation of a module not run, not finished or edited since may match a mutant
    # not yet run: stale only where every mutant of the module's current source was checked.
    current = {m for m in run if m not in edited and counts[m]["not checked"] == 0}
    unmatched = set(equivalents) - {key_of(n, diffs[n]) for n in why}
    stale = sorted(k for k in unmatched if k[0] in current)
    pending = len(unmatched) - len(stale)
    lines = [
        "# Testing",
        "",
        "Generated by `python scripts/mutation.py` (mutmut, configured in `pyproject.toml`; each module's results "
        "kept in `docs/mutation_record.json`); do not edit by hand.",
        "",
        "The suite (`python -m pytest -q`) checks every control law against its equation at random states "
        "(`tests/test_control_laws.py`, `tests/test_mpc.py`, `tests/test_hybrid.py`), every metric on a "
        "hand-made log (`tests/test_metrics.py`), the dynamics terms against an independent Newton-Euler "
        "model (`tests/test_dynamics.py`). Mutation testing checks the checks: each mutant changes one "
        "operator, constant or call in the modules below, and the tests that cover the changed function "
        "must fail. The compiled kernels (`irp6_mj/control/mpc/kernels.py`, `horizon_kernels.py`, `cholesky.py` "
        "and the fixed-model engine's `active_set.py`, numba) are not mutated (mutmut rewrites Python functions, and numba compiles them before a mutant "
        "could run); `tests/test_kernels.py` and `tests/test_mpc_cholesky.py` check each kernel against numpy at random "
        "inputs, `tests/test_active_set.py` the working set's steps, and every step of both engines "
        "is checked against a cold solve of the step's QP (`tests/test_mpc_fixed.py`, `tests/test_mpc_varying.py`).",
        "",
        f"Mutants of the {len(run)} modules with results: {total}; killed {killed} "
        f"({100.0 * killed / max(total, 1):.1f} % of all, "
        f"{100.0 * killed / max(total - unchecked, 1):.1f} % of those checked; timeouts counted as killed); survived "
        f"{len(survivors)}, of which {len(explained)} are explained as equivalent and {len(open_)} are open; "
        f"not checked {unchecked}.",
        "",
    ]
    if never:
        lines += [f"{len(never)} modules have no results (no mutant of theirs checked yet): "
                  + ", ".join(f"`{m}`" for m in never)
                  + "; `python scripts/mutation.py --modules ...` runs them.", ""]  # fmt: skip
    if edited:
        lines += [f"{len(edited)} modules were edited after their results were recorded (their rows are the "
                  "results of the earlier source, marked *edited since*; a survivor's name may now denote "
                  "another mutant): " + ", ".join(f"`{m}`" for m in edited) + ".", ""]  # fmt: skip
    if unchecked:
        mods = sorted(m for m in run if counts[m]["not checked"])
        lines += [f"{unchecked} mutants are not checked: the run of their module was stopped before them ("
                  + ", ".join(f"`{m}`" for m in mods) + "; each of their mutants runs most of the closed-loop "
                  "tests); `python scripts/mutation.py --modules ...` resumes it where it stopped.", ""]  # fmt: skip
    lines += [
        "| module | mutants | killed | timeout | survived | explained | not checked | results |",
        "|---|---:|---:|---:|---:|---:|---:|---|",
    ]
    for module in sorted(shas):
        if module in never:
            lines.append(f"| `{module}` | | | | | | | none |")
            continue
        c = counts[module]
        surv = [s for s in survivors if module_of(s) == module]
        state = "edited since" if module in edited else "current"
        lines.append(f"| `{module}` | {sum(c.values())} | {c['killed']} | {c['timeout']} | {len(surv)} "
                     f"| {sum(1 for s in surv if s in why)} | {c['not checked']} | {state} |")  # fmt: skip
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
                  "were not run, not finished or edited since."]  # fmt: skip
    if stale:
        lines += ["", "## Stale explanations", "", "Entries of `docs/mutation_equivalents.toml` that match no "
                  "survivor (the line was changed, or its mutant is now killed): remove or re-key them.", "",
                  "| module | function | mutated |", "|---|---|---|"]  # fmt: skip
        lines += [f"| `{m}` | `{f}` | `{t}` |".replace("\n", " / ") for m, f, t in stale]
    return "\n".join(lines) + "\n"


def _write(path: Path, text: str) -> None:
    tmp = path.with_suffix(path.suffix + ".tmp")
    tmp.write_text(text)
    tmp.replace(path)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--report", action="store_true", help="only record the last run and write the report")
    parser.add_argument("--modules", nargs="+", metavar="MODULE",
                        help="run only these modules' mutants (dotted names of [tool.mutmut] source_paths)")  # fmt: skip
    args = parser.parse_args()
    paths = source_paths()
    unknown = sorted(set(args.modules or ()) - set(paths))
    if unknown:
        print(f"--modules: {unknown} are not mutated; expected names from [tool.mutmut] source_paths: {list(paths)}",
              file=sys.stderr)  # fmt: skip
        return 2
    if not args.report:
        globs = [f"{m}.x*" for m in args.modules or ()]  # mutmut's names: module.x_function or module.xǁClassǁ...
        print("+ mutmut run (hours: it resumes where a run stopped)", flush=True)
        subprocess.run([sys.executable, "-m", "mutmut", "run", *globs], cwd=ROOT, check=False)
    shas = {m: source_sha(p) for m, p in paths.items()}
    statuses, diffs = last_run()
    record = merged(load_record(), statuses, diffs, shas, set(args.modules) if args.modules else None)
    _write(RECORD, json.dumps({"modules": record}, indent=1, ensure_ascii=False) + "\n")
    _write(REPORT, report(record, shas))
    print(f"wrote {RECORD.relative_to(ROOT)}, {REPORT.relative_to(ROOT)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

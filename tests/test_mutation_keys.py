"""The mutation record's keys (scripts/mutation.py): a mutant is named by its module, its
function and the mutated line's text, so an explanation still finds its mutant after the
function gains lines or mutation sites elsewhere, and never finds a different mutant."""

from __future__ import annotations

import difflib
import importlib.util
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def _mutation_script():
    spec = importlib.util.spec_from_file_location("mutation_script", ROOT / "scripts" / "mutation.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


M = _mutation_script()


def _show(original: str, mutant: str) -> str:
    """What ``mutmut show`` prints for a mutant: the unified diff of the two functions."""
    return "\n".join(difflib.unified_diff(original.split("\n"), mutant.split("\n"), "m.py", "m.py", lineterm=""))


SMALL = """def gain(x, k):
    y = x * 2  # double it
    return y + k"""


def test_function_names_from_mutmut_names():
    """Top-level functions and methods, as mutmut spells them."""
    assert M.function_of("pkg.mod.x_gain__mutmut_3") == "gain"
    assert M.function_of("pkg.mod.x_rest_disturbance__mutmut_12") == "rest_disturbance"
    assert M.function_of("pkg.mod.xǁLoopǁ__init____mutmut_7") == "Loop.__init__"
    assert M.module_of("pkg.mod.xǁLoopǁ_advance__mutmut_54") == "pkg.mod"


def test_an_explanation_survives_edits_elsewhere_and_matches_nothing_else(tmp_path):
    """Explained on one version of a small module, the mutant ``y = x / 2`` is found again
    after the function gained a statement (so its ordinal changed) and its comment and
    spacing changed; the other mutant of the same line (``y = x * 3``) is not explained."""
    before = M.key_of("pkg.small.x_gain__mutmut_1", _show(SMALL, SMALL.replace("x * 2", "x / 2")))
    assert before == ("pkg.small", "gain", "y = x / 2")
    record = tmp_path / "eq.toml"
    record.write_text('[[equivalent]]\nmodule = "pkg.small"\nfunction = "gain"\nmutated = "y = x / 2"\n'
                      'why = "a planted reason"\n')  # fmt: skip
    explained = M.load_equivalents(record)
    edited = SMALL.replace("    y = x * 2  # double it", "    k = k + 0\n    y  =  x * 2   # twice")
    same = M.key_of("pkg.small.x_gain__mutmut_4", _show(edited, edited.replace("x * 2", "x / 2")))
    other = M.key_of("pkg.small.x_gain__mutmut_5", _show(edited, edited.replace("x * 2", "x * 3")))
    assert explained.get(same) == "a planted reason" and other not in explained
    moved = M.key_of("pkg.small.x_other__mutmut_1", _show(edited, edited.replace("x * 2", "x / 2")))
    assert moved not in explained  # the same text in another function is another mutant


def test_comments_and_strings_in_the_line_text():
    """A ``#`` inside a string is code, after it a comment; white space is collapsed."""
    assert M.mutated_text("+    s = 'a # b'   # note\n+    t  = 1") == "s = 'a # b'\nt = 1"
    assert M.mutated_text("--- m.py\n+++ m.py\n-    x = 1\n+    x = 2") == "x = 2"


def test_the_committed_record_is_keyed_by_text_within_the_mutated_modules():
    """Every entry of docs/mutation_equivalents.toml names a module mutmut mutates, a
    function, a non-empty line text and a reason; no key appears twice."""
    explained = M.load_equivalents()
    mutated = {p.removesuffix(".py").replace("/", ".")
               for p in tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["mutmut"]["source_paths"]}  # fmt: skip
    mutated |= {m.removesuffix(".__init__") for m in mutated}
    assert explained and all(m in mutated and f and t and w for (m, f, t), w in explained.items())
    assert "__mutmut_" not in (ROOT / "docs" / "mutation_equivalents.toml").read_text()


def test_the_committed_record_holds_mutated_modules_with_consistent_counts():
    """Every module of docs/mutation_record.json is one mutmut mutates; its survivors are
    as many as its counts of survived and untested mutants, each named inside the module."""
    paths = M.source_paths()
    record = M.load_record()
    assert record and set(record) <= set(paths)
    for module, r in record.items():
        c = r["counts"]
        assert len(r["survivors"]) == c.get("survived", 0) + c.get("no tests", 0), module
        assert all(M.module_of(n) == module for n in r["survivors"]) and len(r["source_sha256"]) == 64


def test_a_run_of_some_modules_replaces_their_results_and_keeps_the_others():
    """The record keeps each module's results: a run that checked mutants of one module
    replaces that module's counts, survivors and source hash; a module the run did not
    check (every mutant "not checked") or did not name keeps its recorded results."""
    record = {"pkg.a": {"source_sha256": "old", "counts": {"killed": 5}, "survivors": {}},
              "pkg.b": {"source_sha256": "b0", "counts": {"killed": 2, "survived": 1},
                        "survivors": {"pkg.b.x_f__mutmut_1": "+    y = 1"}}}  # fmt: skip
    statuses = {"pkg.a.x_f__mutmut_1": "killed", "pkg.a.x_f__mutmut_2": "survived", "pkg.a.x_f__mutmut_3": "timeout",
                "pkg.b.x_f__mutmut_1": "not checked", "pkg.c.x_g__mutmut_1": "killed"}  # fmt: skip
    diffs = {"pkg.a.x_f__mutmut_2": "+    y = 2"}
    shas = {"pkg.a": "new", "pkg.b": "b1", "pkg.c": "c1"}
    out = M.merged(record, statuses, diffs, shas)
    assert out["pkg.a"] == {"source_sha256": "new", "counts": {"killed": 1, "survived": 1, "timeout": 1},
                            "survivors": {"pkg.a.x_f__mutmut_2": "+    y = 2"}}  # fmt: skip
    assert out["pkg.b"] == record["pkg.b"] and out["pkg.c"]["counts"] == {"killed": 1}
    only_c = M.merged(record, statuses, diffs, shas, modules={"pkg.c"})
    assert only_c["pkg.a"] == record["pkg.a"] and "pkg.c" in only_c

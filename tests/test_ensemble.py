"""Ensembles of runs under a round-off-level perturbation (irp6_mj.studies.ensemble): the
rounding rule on hand-made ranges, the move test, the settling of runs that do not move,
the merge of the members' texts, the perturbation reaching a run, and the affected rows
rendered identically under two OpenBLAS kernels."""

from __future__ import annotations

import os
import platform
import subprocess
import sys

import numpy as np
import pytest

from irp6_mj.errors import ParameterError
from irp6_mj.simulation.runner import initial_state_offset, run
from irp6_mj.simulation.scenarios import get_scenario
from irp6_mj.studies import ensemble as ens
from irp6_mj.studies.numbers import numbers_markdown, results_markdown
from irp6_mj.studies.reproduction import ensemble_samples


@pytest.mark.parametrize(
    ("values", "text"),
    [
        # width 0.01: hundredths; median 0.0937 -> 0.09, range 0.0884 .. 0.0984 outwards -> 0.08 .. 0.10
        ([0.0884, 0.0968, 0.0906, 0.0984], "0.09 (0.08 to 0.10)"),
        # width 10: tens; median 56 -> 60 (round half to even of 5.6 is 6)
        ([51, 61], "60 (50 to 70)"),
        # width 1e-5 on a median of 1: never finer than 4 significant digits (r = 1e-3)
        ([1.0, 1.00001], "1.000 (1.000 to 1.001)"),
        # width 0.3 -> r = 0.1; median -0.25 -> -0.2 (half to even), range -0.4 .. -0.1
        ([-0.4, -0.1], "-0.2 (-0.4 to -0.1)"),
        ([0.5, 0.5, 0.5], "0.5"),
    ],
)
def test_spread_text_prints_the_digits_the_range_allows(values, text):
    """The median to the first digit in which the range is nonzero (at most 4 significant
    digits), the range rounded outwards to that digit."""
    assert ens.spread_text(values) == text


def test_spread_text_refuses_nothing_and_non_finite():
    """No values, or a NaN, is an error naming what it got."""
    with pytest.raises(ParameterError, match="finite values"):
        ens.spread_text([])
    with pytest.raises(ParameterError, match="finite values"):
        ens.spread_text([1.0, float("nan")])


def test_largest_move_in_units_of_the_tolerance_and_skips_timings():
    """A change is measured against MOVE_ATOL + MOVE_RTOL |x|; timings never count; a change
    of structure or word is infinite."""
    a = {"controller": "x", "v": [1.0, 0.0], "wall_time_s": 1.0}
    b = {"controller": "x", "v": [1.0 + 2e-3, 0.0], "wall_time_s": 9.0}
    assert ens.largest_move(a, b) == pytest.approx(2e-3 / (ens.MOVE_ATOL + ens.MOVE_RTOL * (1 + 2e-3)))
    assert ens.largest_move(a, {**a, "wall_time_s": 5.0}) == 0.0
    assert ens.largest_move(a, {**a, "v": [1.0, 1e-8]}) == pytest.approx(1e-8 / (ens.MOVE_ATOL + ens.MOVE_RTOL * 1e-8))
    assert ens.largest_move(a, {**a, "v": [1.0]}) == float("inf")
    assert ens.largest_move({"s": "ok"}, {"s": "diverged"}) == float("inf")


def test_settled_keeps_the_nominal_runs_that_did_not_move_and_nominal_timings():
    """A run record within tolerance prints as the nominal; a moved one keeps its metrics
    but the nominal's timings."""
    nominal = {"a": {"controller": "a", "v": 1.0, "wall_time_s": 1.0},
               "b": {"controller": "b", "v": 1.0, "wall_time_s": 1.0}}  # fmt: skip
    member = {"a": {"controller": "a", "v": 1.0 + 1e-9, "wall_time_s": 2.0},
              "b": {"controller": "b", "v": 1.5, "wall_time_s": 2.0}}  # fmt: skip
    out = ens.settled(nominal, member)
    assert out["a"] is nominal["a"]
    assert out["b"] == {"controller": "b", "v": 1.5, "wall_time_s": 1.0}


def test_merge_texts_numbers_words_and_table_cells():
    """Equal text stays; differing numbers become median (range); differing words list each
    reading; table rows merge cell by cell."""
    texts = ["RMS 0.0884 rad, run 3: reproduced", "RMS 0.0984 rad, run 3: differs", "RMS 0.0906 rad, run 3: differs"]
    assert ens.merge_texts(texts) == "RMS 0.09 (0.08 to 0.10) rad, run 3: differs or reproduced (varies with round-off)"
    assert ens.merge_texts(["0", "8.5 (1 of 4 fail)"]) == "0 or 8.5 (1 of 4 fail) (varies with round-off)"
    table = ["| hybrid | 0.1 | yes |", "| hybrid | 0.3 | no |"]
    assert ens.merge_texts(table) == "| hybrid | 0.2 (0.1 to 0.3) | no or yes (varies with round-off) |"
    assert ens.merge_texts(["same\nj1-3 line"] * 3) == "same\nj1-3 line"
    with pytest.raises(ParameterError, match="equal line counts"):
        ens.merge_texts(["a", "a\nb"])


def test_perturbation_is_deterministic_round_off_sized_and_reaches_the_run():
    """Each seed gives the same +-1e-9 rad offset every time, seeds differ, and a run under
    ``initial_state_offset`` starts the plant there (the reference does not move)."""
    p3 = ens.perturbation(3)
    assert np.array_equal(p3, ens.perturbation(3)) and not np.array_equal(p3, ens.perturbation(4))
    assert np.allclose(np.abs(p3), ens.PERTURBATION_RAD)
    sc = get_scenario("paper").with_duration(0.05)
    with initial_state_offset(p3):
        r = run("ctc-pd", sc, "paper")
    assert np.array_equal(r.log.q[0], sc.q_start + p3) and np.array_equal(r.log.q_d[0], sc.q_start)
    assert r.metrics["initial_state_offset_rad"] == p3.tolist()
    with pytest.raises(ParameterError, match="integer >= 0"):
        ens.perturbation(-1)


def test_a_stable_run_is_a_single_number():
    """CTC-PD does not move under the perturbation: no members, the nominal alone is shown."""
    sc = get_scenario("paper").with_duration(0.3)
    e = ens.ensemble(lambda: {"ctc-pd": run("ctc-pd", sc, "paper").metrics})
    assert not e.moves and e.samples == (e.nominal,) and e.moved_by <= 1.0


def _record(hybrid_rms: list[float]) -> dict:
    def m(name, rms):
        return {"controller": name, "status": "ok", "rms_error_rad": [rms] * 6, "saturation_fraction": [0.0] * 6,
                "controller_time_us": {"median": 1.0, "p99": 2.0}, "qp_solver": None, "qp_iterations": None,
                "qp_fallbacks": 0}  # fmt: skip

    nominal = {"paper-paper": {"ctc-pd": m("ctc-pd", 0.01), "hybrid": m("hybrid", 0.09)}}
    members = [{"paper-paper": {"ctc-pd": nominal["paper-paper"]["ctc-pd"], "hybrid": m("hybrid", v)}}
               for v in hybrid_rms]  # fmt: skip
    return {"results": nominal, "ensembles": {"results": members}}


def test_readme_results_and_numbers_section_from_an_ensemble_record():
    """The README's results print the moved run as median (range), the still one as a number,
    and the numbers section names which run is which."""
    data = _record([0.0884, 0.0984, 0.0906])
    assert len(ensemble_samples(data)) == 3
    text = results_markdown(data)
    assert "| ctc-pd | ok | 0.01 | 0.01 |" in text
    assert "| hybrid | ok | 0.09 (0.08 to 0.10) | 0.09 (0.08 to 0.10) |" in text
    words = numbers_markdown(data)
    assert "ensemble" in words.lower() and "(hybrid on `paper`, parameter set `paper` among" in words
    assert "(ctc-pd on `paper`, parameter set `paper` among" in words


_KERNEL_SCRIPT = """
from irp6_mj.studies.kernel import call_pinned


def hybrid_metrics():
    from irp6_mj.simulation.runner import run
    from irp6_mj.simulation.scenarios import get_scenario

    return {"hybrid": run("hybrid", get_scenario("paper").with_duration(0.8), "paper").metrics}


def rows():
    from irp6_mj.studies.ensemble import ensemble, merge_texts
    from irp6_mj.studies.tables import summary_table

    e = ensemble(hybrid_metrics, 4)
    cells = [summary_table(s).splitlines()[-1].split(" | ") for s in e.samples]
    raw = [s["hybrid"]["rms_error_rad"] for s in e.samples]
    return repr(raw), len(e.members), merge_texts([" | ".join(c[:5] + c[6:]) for c in cells])


if __name__ == "__main__":
    print(repr((repr(hybrid_metrics()["hybrid"]["rms_error_rad"]), call_pinned(rows))))
"""


@pytest.mark.skipif(platform.machine() not in ("x86_64", "AMD64"), reason="OPENBLAS_CORETYPE names x86 kernels")
def test_ensemble_rows_identical_under_two_openblas_kernels(tmp_path):
    """The hybrid with the paper's gains (0.8 s of the paper scenario, an ensemble of 4):
    run directly, its numbers differ between OpenBLAS's Haswell and Sandybridge kernels; run
    through the report's ``call_pinned``, its ensemble's raw numbers and its rendered row
    (timings left out) are the same under both."""
    import ast

    script = tmp_path / "kernel_rows.py"
    script.write_text(_KERNEL_SCRIPT)
    procs = {
        k: subprocess.Popen(
            [sys.executable, str(script)],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
            env={**os.environ, "OPENBLAS_CORETYPE": k},
        )  # fmt: skip
        for k in ("Haswell", "Sandybridge")
    }
    out = {}
    for k, p in procs.items():
        stdout, stderr = p.communicate(timeout=120)
        assert p.returncode == 0, stderr
        out[k] = ast.literal_eval(stdout.strip().splitlines()[-1])
    if out["Haswell"][0] == out["Sandybridge"][0]:
        pytest.skip("this numpy's BLAS gives the same arithmetic under both OPENBLAS_CORETYPE values")
    assert out["Haswell"][1] == out["Sandybridge"][1]
    members, text = out["Haswell"][1][1:]
    assert members == 4 and text.startswith("| hybrid | ok | ") and " to " in text, text


def test_a_number_that_ends_a_sentence_is_merged_as_a_number():
    """A number in scientific notation before a full stop (``max 1.252e+03.``) merges as a
    number, the full stop kept; a dotted version (``4.2.0``) is text, not a number."""
    from irp6_mj.studies.ensemble import merge_piece

    merged = merge_piece([f"max {x:.4g}." for x in (1252.0, 1345.0, 1490.0)])
    assert merged == "max 1300 (1200 to 1500).", merged
    assert merge_piece(["mujoco 4.2.0, 12.", "mujoco 4.2.0, 14."]) == "mujoco 4.2.0, 13 (12 to 14)."


def _acceptance_rows(hybrid_violation: float) -> list[dict]:
    """One hybrid cell on `limits` (two T_ref, each an exact run and a penalty run)."""
    rows = []
    for T in (0.0, 1.0):
        cell = {"scenario": "limits", "controller": "hybrid", "linearisation": "initial", "coupling": "estimated",
                "T_ref": T, "psi_scale": 1.0}  # fmt: skip
        rows += [{**cell, "form": "exact", "violation_tol": 1e-5, "tracking_rad": 0.0105, "qp_fallbacks": 0,
                  "violation_after_entry_rad": hybrid_violation if T == 0.0 else 0.0, "never_inside": []},
                 {**cell, "form": "penalty", "slack_penalty": 1e6, "tracking_rad": 0.01, "qp_fallbacks": 0,
                  "violation_after_entry_rad": 0.0, "never_inside": []}]  # fmt: skip
    return rows


def test_acceptance_table_judged_on_the_ensemble():
    """A cell whose members differ prints each number as median (range), how many T_ref
    cells fail in single runs and in how many members, then how many fail on the ensemble
    (each run's median over the members); the verdict is the ensemble's. A cell whose
    members agree prints as the single run does."""
    from irp6_mj.studies.acceptance import acceptance_markdown

    def hybrid_row(members):
        return next(ln for ln in acceptance_markdown(members[0], members) if ln.startswith("| hybrid"))

    # violations 0.5, 0.8, 2, 4 mrad: width 3.5 -> units; median 1.4 -> 1, range 0 to 4; the median run crosses 1 mrad
    members = [_acceptance_rows(v) for v in (0.5e-3, 0.8e-3, 2e-3, 4e-3)]
    assert hybrid_row(members) == ("| hybrid | initial | 1 (0 to 4); x1.05 (single runs: 0 to 1 of 2 fail, in 2 of 4; "
                                   "on the ensemble 1 of 2 fail) | no |"), hybrid_row(members)  # fmt: skip
    # 0.5, 0.8, 0.9, 4 mrad: one member crosses, the median run (0.85 mrad) does not: the variant passes
    members = [_acceptance_rows(v) for v in (0.5e-3, 0.8e-3, 0.9e-3, 4e-3)]
    assert hybrid_row(members) == ("| hybrid | initial | 1 (0 to 4); x1.05 (single runs: 0 to 1 of 2 fail, in 1 "
                                   "of 4; on the ensemble none fails) | yes |"), hybrid_row(members)  # fmt: skip
    # 0.1 to 0.4 mrad: every run passes, the numbers move: no count to show
    members = [_acceptance_rows(v) for v in (1e-4, 2e-4, 4e-4)]
    assert hybrid_row(members) == "| hybrid | initial | 0.2 (0.1 to 0.4); x1.05 | yes |", hybrid_row(members)
    agree = [_acceptance_rows(2e-3)] * 3
    assert hybrid_row(agree) == "| hybrid | initial | 2; x1.05 (1 of 2 fail) | no |", hybrid_row(agree)


def test_ensemble_rows_are_each_runs_median_with_any_members_fallback_or_joint_never_inside():
    """The ensemble's run of each grid run: the median of its violation and tracking over
    the members; the most fallbacks of any member and every joint that never entered in
    any; members that do not hold the same runs in the same order are refused."""
    from irp6_mj.studies.acceptance import ensemble_rows

    members = [_acceptance_rows(v) for v in (1e-3, 3e-3, 2e-3)]
    members[1][0] = {**members[1][0], "qp_fallbacks": 2, "never_inside": [4], "tracking_rad": 0.03}
    members[2][0] = {**members[2][0], "never_inside": [5], "tracking_rad": 0.02}
    out = ensemble_rows(members)
    assert out[0]["violation_after_entry_rad"] == 2e-3 and out[0]["tracking_rad"] == 0.02
    assert out[0]["qp_fallbacks"] == 2 and out[0]["never_inside"] == [4, 5]
    assert out[1:] == members[0][1:]  # runs that agree are themselves
    with pytest.raises(ValueError, match="same runs in the same order"):
        ensemble_rows([members[0], members[1][::-1]])


def test_call_pinned_runs_in_a_child_under_the_pinned_kernel(monkeypatch):
    """Where this process computes otherwise (another kernel, here), the function runs in a
    child whose environment is the pinned one (the kernel, one BLAS thread) and its result
    comes back; the child's exception is raised here; this process's environment is
    unchanged; in a process already pinned it runs here."""
    from irp6_mj.studies import kernel

    if not kernel.pinning_applies():
        pytest.skip("nothing to pin off x86-64")
    monkeypatch.setenv("OPENBLAS_CORETYPE", "Haswell")
    monkeypatch.setenv("OPENBLAS_NUM_THREADS", "4")
    assert kernel.call_pinned(os.getenv, "OPENBLAS_CORETYPE") == kernel.PINNED_KERNEL
    assert kernel.call_pinned(os.getenv, "OPENBLAS_NUM_THREADS") == "1"
    assert os.environ["OPENBLAS_CORETYPE"] == "Haswell" and os.environ["OPENBLAS_NUM_THREADS"] == "4"
    with pytest.raises(ValueError, match="invalid literal"):
        kernel.call_pinned(int, "not a number")
    for k, v in kernel.pinned_environment().items():
        monkeypatch.setenv(k, v)
    assert kernel.call_pinned(os.getpid) == os.getpid()


def test_numbers_section_names_the_acceptance_runs_that_are_ensembles():
    """The README's numbers section counts the acceptance grid's runs whose members differ
    and names their variants; a record without members names none."""
    rows = _acceptance_rows(2e-3)
    members = [_acceptance_rows(v) for v in (2e-3, 3e-3)]
    data = {**_record([0.09, 0.1]), "acceptance": rows, "ensembles": {"acceptance": members}}
    assert "in the acceptance grid, 1 of its 4 runs, of hybrid on `limits`)" in numbers_markdown(data)
    assert "in the acceptance grid, none)" in numbers_markdown({**data, "ensembles": {"acceptance": []}})


def test_acceptance_rows_rerun_as_the_grid_ran_them():
    """A row of the acceptance grid run again from its own fields is the same run, bit for
    bit (the ensemble's perturbed runs are the grid's runs, only perturbed)."""
    from irp6_mj.studies.acceptance import acceptance_grid
    from irp6_mj.studies.acceptance_ensemble import rerun_rows

    rows = acceptance_grid(scenarios=("limits",), t_refs=(1.0,), psi_scales=(1.0,), variants=(("mpc", "initial", None),),
                           violation_tols=(1e-4,), penalties=())  # fmt: skip
    assert len(rows) == 1 and rerun_rows(rows) == rows


def test_a_sweep_row_whose_timing_alone_differs_has_not_moved():
    """The T_ref sweep's rows carry the controller's median step time: a timing, so two
    rows that differ only there have not moved and the nominal's is kept."""
    row = {"controller": "hybrid", "rms_error_rad": 0.02, "step_us_median": 300.0}
    later = {**row, "step_us_median": 400.0}
    assert ens.largest_move(row, later) == 0.0 and ens.settled(row, later) is row


def test_acceptance_rows_rerun_under_their_own_parameter_set():
    """A grid row names its parameter set and is run again under it: the hybrid's row under
    `tuned` reruns bit for bit, and differs from the same cell run under `paper` (other PD
    gains), which the rerun of the row relabelled `paper` reproduces."""
    from irp6_mj.studies.acceptance import acceptance_grid
    from irp6_mj.studies.acceptance_ensemble import rerun_rows

    grid = dict(scenarios=("limits",), t_refs=(1.0,), psi_scales=(1.0,), variants=(("hybrid", "current", "estimated"),),
                violation_tols=(1e-4,), penalties=())  # fmt: skip
    (tuned,) = acceptance_grid(params="tuned", **grid)
    assert tuned["params"] == "tuned" and rerun_rows([tuned]) == [tuned]
    (paper,) = rerun_rows([{**tuned, "params": "paper"}])
    assert paper["params"] == "paper" and paper["tracking_rad"] != tuned["tracking_rad"]
    assert (
        rerun_rows([{k: v for k, v in tuned.items() if k != "params"}], "tuned")[0]["tracking_rad"]
        == tuned["tracking_rad"]
    )

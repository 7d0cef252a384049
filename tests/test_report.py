"""The generators of REPRODUCTION.md and the README on planted inputs: each verdict rule
on both sides of its threshold, each table and section from a small JSON record."""

from __future__ import annotations

import json
from copy import deepcopy

import numpy as np
import pytest

from irp6_mj.model.params import PAPER
from irp6_mj.simulation.scenarios import get_scenario
from irp6_mj.studies import claims, docs, tables
from irp6_mj.studies.claims import ACCURACY_FACTOR, PAPER_SAVING_CLAIM, REACH_TOL, limits_claims, paper_claims

SC = get_scenario("paper")
INSIDE = [j for j in range(6) if PAPER.q_min[j] <= SC.q_goal[j] <= PAPER.q_max[j]]


def _metrics(name: str, **change) -> dict:
    """A metrics record of ``name`` with every key the generators read."""
    m = {
        "controller": name, "status": "ok", "qp_fallbacks": 0, "qp_solver": None, "qp_iterations": None,
        "rms_error_rad": [0.01] * 6, "max_error_rad": [0.02] * 6, "final_error_rad": [0.0] * 6,
        "overshoot_rad": [0.0] * 6, "max_abs_torque_nm": [10.0] * 6, "rms_torque_nm": [5.0] * 6,
        "saturation_fraction": [0.0] * 6, "limit_violation_max_rad": [0.0] * 6, "limit_violation_time_s": [0.0] * 6,
        "limit_violation_after_entry_rad": [0.0] * 6, "controller_time_us": {"median": 10.0, "p99": 20.0},
        "controller_time_total_s": 0.006, "wall_time_s": 0.1,
    }  # fmt: skip
    m.update(change)
    return m


def _paper_res() -> dict[str, dict]:
    """A run set on which every claim of the paper holds."""
    return {
        "ctc-pd": _metrics("ctc-pd", rms_error_rad=[0.01] * 6, rms_torque_nm=[50.0] * 6,
                           controller_time_us={"median": 3.0, "p99": 5.0}),
        "mpc": _metrics("mpc", rms_error_rad=[0.05] * 6, rms_torque_nm=[20.0] * 6,
                        controller_time_us={"median": 40.0, "p99": 500.0}),
        "hybrid": _metrics("hybrid", rms_error_rad=[0.015] * 6, controller_time_us={"median": 10.0, "p99": 300.0}),
    }  # fmt: skip


def _verdicts(res: dict[str, dict]) -> list[str]:
    return [row[2] for row in paper_claims(res, SC)]


def test_every_claim_holds_on_the_planted_runs():
    assert _verdicts(_paper_res()) == ["reproduced"] * 5


def test_claim_1_ctc_pd_closer_than_mpc_both_sides():
    res = _paper_res()
    res["mpc"]["rms_error_rad"] = [0.01 * 0.999] * 6
    assert _verdicts(res)[0] == "differs"


@pytest.mark.parametrize(
    ("change", "verdict"),
    [({"limit_violation_after_entry_rad": "at tol"}, "reproduced"),
     ({"limit_violation_after_entry_rad": "above tol"}, "differs"),
     ({"limit_violation_after_entry_rad": "never entered"}, "differs"),
     ({"saturation_fraction": [0.0, 0.01, 0.0, 0.0, 0.0, 0.0]}, "differs")],
)  # fmt: skip
def test_claim_2_mpc_keeps_its_constraints_both_sides(change, verdict):
    res = _paper_res()
    key, value = next(iter(change.items()))
    if isinstance(value, str):
        v = [0.0] * 6
        v[INSIDE[0]] = {"at tol": REACH_TOL, "above tol": REACH_TOL * 1.01, "never entered": None}[value]
        value = v
    res["mpc"][key] = value
    assert _verdicts(res)[1] == verdict


def test_claim_3_hybrid_accuracy_threshold_both_sides():
    res = _paper_res()
    limit = ACCURACY_FACTOR * 0.01 + 1e-3  # joints 1-3: the factor times CTC-PD's RMS, plus 1 mrad
    res["hybrid"]["rms_error_rad"] = [limit * 0.999] * 3 + [0.0] * 3
    assert _verdicts(res)[2] == "reproduced"
    res["hybrid"]["rms_error_rad"] = [limit * 1.001] * 3 + [0.0] * 3
    assert _verdicts(res)[2] == "differs"
    res = _paper_res()
    wrist = [j for j in INSIDE if j >= 3][0]
    res["hybrid"]["limit_violation_after_entry_rad"] = [REACH_TOL * 1.01 if j == wrist else 0.0 for j in range(6)]
    assert _verdicts(res)[2] == "differs"


def test_claim_4_torque_sum_both_sides():
    res = _paper_res()
    res["mpc"]["rms_torque_nm"] = (np.array(res["ctc-pd"]["rms_torque_nm"]) * 1.001).tolist()
    assert _verdicts(res)[3] == "differs"


def test_claim_5_saving_judged_on_per_step_medians():
    res = _paper_res()
    mpc = res["mpc"]["controller_time_us"]["median"]
    res["hybrid"]["controller_time_us"]["median"] = mpc * (1 - PAPER_SAVING_CLAIM) * 0.99  # saves a bit more
    res["hybrid"]["controller_time_total_s"] = 100.0  # one slow step dominates the sum: no effect
    assert _verdicts(res)[4] == "reproduced"
    res["hybrid"]["controller_time_us"]["median"] = mpc * (1 - PAPER_SAVING_CLAIM) * 1.01  # saves a bit less
    assert _verdicts(res)[4] == "differs"
    res = _paper_res()
    res["mpc"]["controller_time_us"]["median"] = res["ctc-pd"]["controller_time_us"]["median"]  # MPC not slower
    res["hybrid"]["controller_time_us"]["median"] = 1.0
    assert _verdicts(res)[4] == "differs"


def test_paper_constants_are_quoted_from_their_definitions():
    text = paper_claims(_paper_res(), SC)[4][0]
    assert f"{100 * PAPER_SAVING_CLAIM:.0f} %" in text
    for value in claims.PAPER_TIMES_S.values():
        assert f"{value:.2f} s" in text


@pytest.mark.parametrize(
    ("name", "viol", "sat", "verdict"),
    [("ctc-pd", 0.0, 0.0, "not as designed"), ("ctc-pd", 0.0, 0.1, "as designed"), ("ctc-pd", 0.1, 0.0, "as designed"),
     ("mpc", REACH_TOL, 0.0, "as designed"), ("mpc", REACH_TOL * 1.01, 0.0, "not as designed"),
     ("hybrid", REACH_TOL, 0.0, "as designed"), ("hybrid", REACH_TOL * 1.01, 0.0, "not as designed"),
     ("computed-torque", 1.0, 1.0, "-")],
)  # fmt: skip
def test_limits_design_goals_both_sides(name, viol, sat, verdict):
    joint = 4  # a wrist joint: counts for the hybrid and for the whole arm alike
    m = _metrics(name, limit_violation_max_rad=[viol if j == joint else 0.0 for j in range(6)],
                 saturation_fraction=[sat] * 6)  # fmt: skip
    ((ctrl, _goal, measured, got),) = limits_claims({name: m})
    assert ctrl == name and got == verdict
    assert f"joint {joint + 1}" in measured or viol == 0.0


def test_console_table_has_units_and_the_controllers_own_violation():
    start_outside = _metrics("mpc", limit_violation_max_rad=[0, 0, 0, 1.571, 0, 0],
                             limit_violation_after_entry_rad=[0.0, 0.0, 0.0, 2e-4, 0.0, 0.0])  # fmt: skip
    never = _metrics("ctc-pd", limit_violation_after_entry_rad=[None] * 6)
    text = tables.comparison_table([start_outside, never])
    head, units, _, row_mpc, row_ctc = text.splitlines()
    assert "[rad]" in units and "[us]" in units and "[%]" in units
    assert "0.0002" in row_mpc and "1.571" not in row_mpc  # what the controller did, not the start pose
    assert row_ctc.split()[6] == "-"  # no joint entered its range


@pytest.mark.parametrize(
    ("n", "groups"), [(6, ("j1-3", "j4-6")), (2, ("j1", "j2")), (3, ("j1", "j2-3")), (7, ("j1-4", "j5-7"))]
)
def test_console_table_names_its_joint_groups_for_any_arm(n, groups):
    """The RMS columns split the joints as the hybrid's default does (all but the last
    min(3, n - 1), then those): a group of one joint is named as one (j1, not j1-1)."""
    m = _metrics("mpc", **{k: [0.0] * n for k in ("rms_error_rad", "max_abs_torque_nm", "saturation_fraction",
                                                  "limit_violation_after_entry_rad")})  # fmt: skip
    m["torque_limit_nm"] = [1.0] * n
    head = tables.comparison_table([m]).splitlines()[0]
    assert f"RMS err {groups[0]}" in head and f"RMS err {groups[1]}" in head
    assert "j1-1" not in head and "j2-2" not in head


def test_summary_and_per_joint_tables_from_small_records():
    res = {"mpc": _metrics("mpc", rms_error_rad=[0.3, 0.4, 0.0, 0.0, 0.0, 0.0], qp_solver="active-set (daqp)",
                           qp_iterations={"median": 2.0, "max": 9.0})}  # fmt: skip
    summary = tables.summary_table(res).splitlines()
    assert summary[2].startswith("| mpc | ok | 0.2887 | 0 |")  # sqrt((0.09 + 0.16 + 0) / 3)
    assert "| active-set (daqp) | 2 / 9 | 0 |" in summary[2]
    per_joint = tables.per_joint_table(res)
    assert "| mpc | RMS error [rad] | 0.3 | 0.4 | 0 | 0 | 0 | 0 |" in per_joint


def _robustness_record(params: str) -> dict:
    tol = {"payload": {"tolerated": 3.0, "untested_or_failed_beyond": {"payload_kg": 5.0}},
           "friction": {"tolerated": [0.5, 2.0], "untested_or_failed_beyond": {}},
           "mass": {"tolerated": 0.1, "untested_or_failed_beyond": {"mass_spread": 0.2}}}  # fmt: skip
    fault = {"axis": "fault", "level": "torque-pulse", "controller": "mpc", "status": "ok", "rms_error_rad": 0.0123,
             "max_error_rad": 0.0456, "max_torque_ratio": 0.5, "qp_fallbacks": 0}  # fmt: skip
    return {"study": {"scenario": "paper", "params": params, "seeds": 1, "tolerance_rule": "a planted rule",
                      "skipped_faults": []},
            "tolerance": {"mpc": tol, "hybrid": {"nominal": "diverged"}}, "summary": [fault]}  # fmt: skip


def test_readme_robustness_section_renders_from_the_json(tmp_path):
    for params, folder in (("paper", "robustness"), ("tuned", "robustness-tuned")):
        (tmp_path / folder).mkdir()
        (tmp_path / folder / "robustness.json").write_text(json.dumps(_robustness_record(params)))
    text = docs.robustness_section(tmp_path)
    assert "| mpc | <= 3 kg (not at 5 kg) | 0.5x-2x | +-10 % (not at +-20 %) |" in text
    assert "| hybrid | diverges at nominal | | |" in text
    assert "| torque-pulse | mpc | ok | 12.30 | 45.60 | 0.500 | 0 |  |" in text
    assert "Rule: a planted rule." in text and "(`tuned`)" in text


def test_readme_results_section_renders_from_the_record_with_ensembles(tmp_path):
    """The README's one table: the paper scenario, both sets, RMS over j1-3 and j4-6 of each
    run, from reproduction.json; a run whose ensemble members differ prints as median (range),
    a run that does not move as one number."""
    results = {}
    for params in ("paper", "tuned"):
        rows = [_metrics(c) for c in ("ctc-pd", "mpc")]
        rows[1]["rms_error_rad"] = [0.5] * 3 + [0.2] * 3 if params == "tuned" else [0.01] * 6
        results[f"paper-{params}"] = {m["controller"]: m for m in rows}
    members = []
    for rms in (0.3, 0.1, 0.2):  # the paper set's ctc-pd moves: j1-3 RMS 0.1 to 0.3, median 0.2
        member = deepcopy(results)
        member["paper-paper"]["ctc-pd"]["rms_error_rad"] = [rms] * 3 + [0.04] * 3
        members.append(member)
    (tmp_path / "reproduction.json").write_text(json.dumps({"results": results, "ensembles": {"results": members}}))
    text = docs.results_section(tmp_path)
    assert "| mpc | 0.01 | 0.01 | 0.5 | 0.2 |" in text and text.count("\n| ctc-pd |") == 1
    assert "| ctc-pd | 0.2 (0.1 to 0.3) | 0.04 |" in text, text
    assert text.splitlines()[0].startswith("| controller | `paper` set: RMS j1-3 [rad]")


def test_generated_sections_are_rebased_for_pages_in_docs(tmp_path):
    """update_docs writes each section into its document; a page in docs/ gets links that
    resolve from docs/ (``../videos/...``), the README keeps them as written."""
    for doc, names in docs.DOCUMENTS.items():
        (tmp_path / doc).parent.mkdir(parents=True, exist_ok=True)
        (tmp_path / doc).write_text("".join(f"<!-- BEGIN {n} -->\nold\n<!-- END {n} -->\n" for n in names))
    body = "![fig](videos/figures/x.png) [web](https://example.org) [here](#a)"
    written = docs.update_docs(tmp_path, {"leaderboard": lambda: body, "media": lambda: body})
    assert sorted(p.name for p in written) == ["README.md", "robustness.md"]
    page = (tmp_path / "docs" / "robustness.md").read_text()
    assert "](../videos/figures/x.png)" in page and "(https://example.org)" in page and "(#a)" in page
    assert "](videos/figures/x.png)" in (tmp_path / "README.md").read_text()
    with pytest.raises(KeyError):
        docs.update_docs(tmp_path, {"nowhere": lambda: ""})


def test_generators_leave_their_inputs_alone():
    res = _paper_res()
    before = deepcopy(res)
    paper_claims(res, SC)
    tables.summary_table(res)
    assert res == before


def test_every_generated_section_has_its_markers_in_its_document():
    """Each section of studies.docs.SECTIONS lives in exactly one document of DOCUMENTS,
    and that document holds its BEGIN/END markers once (so update_docs can rewrite it)."""
    homes = [n for names in docs.DOCUMENTS.values() for n in names]
    assert sorted(homes) == sorted(docs.SECTIONS)
    for document, names in docs.DOCUMENTS.items():
        text = (docs.ROOT / document).read_text()
        for n in names:
            assert text.count(f"<!-- BEGIN {n} -->") == 1 and text.count(f"<!-- END {n} -->") == 1, (document, n)

"""The reference comparison of REPRODUCTION.md (irp6_mj/studies/reference_choice.py): the
MPC's runs under each reference, and their table."""

from __future__ import annotations

import numpy as np
import pytest

from irp6_mj.studies.reference_choice import reference_markdown, reference_runs


def test_the_references_differ_only_where_a_reference_leaves_table_1():
    """On `paper` (joint 3's goal and joint 4's start outside Table 1) the two references
    give different runs, the clipped one tracking better against the clipped reference
    and returning joint 4 sooner; on `limits` (start and goal inside, a joint on its limit
    by a fraction of a mrad at times) the runs agree to 1e-6."""
    rows = {(r["scenario"], r["reference"]): r for r in reference_runs()}
    assert set(rows) == {(s, ref) for s in ("paper", "limits") for ref in ("desired", "clipped")}
    assert rows["paper", "clipped"]["outside"] == {"goal": [3], "start": [4]}
    assert rows["limits", "desired"]["outside"] == {"goal": [], "start": []}
    clipped, desired = rows["paper", "clipped"], rows["paper", "desired"]
    assert clipped["tracking_clipped_rad"] < desired["tracking_clipped_rad"]
    assert clipped["rms_error_rad"][3] < desired["rms_error_rad"][3]
    assert all(r["qp_fallbacks"] == 0 and r["violation_after_entry_rad"] < 1e-3 for r in rows.values())
    a, b = rows["limits", "clipped"], rows["limits", "desired"]
    np.testing.assert_allclose(a["rms_error_rad"], b["rms_error_rad"], rtol=1e-6)
    assert a["tracking_clipped_rad"] == pytest.approx(b["tracking_clipped_rad"], rel=1e-6)


def test_the_reference_table_marks_the_default_and_names_identical_scenarios():
    """One row per run, RMS to three digits, the score to four, the violation in mrad (0
    printed as 0), the default marked."""

    def row(scenario, reference, rms4, score, viol):
        return {"scenario": scenario, "reference": reference, "rms_error_rad": [0.01, 0.02, 1.13682, rms4, 0.005, 0.02],
                "tracking_clipped_rad": score, "violation_after_entry_rad": viol, "qp_fallbacks": 0,
                "outside": {"goal": [3] if scenario == "paper" else [], "start": [4] if scenario == "paper" else []}}  # fmt: skip

    rows = [row("paper", "desired", 0.0996, 0.16694, 4e-5), row("paper", "clipped", 0.0377, 0.15137, 0.0),
            row("limits", "desired", 0.0176, 0.0821, 2e-5), row("limits", "clipped", 0.0176, 0.0821, 2e-5)]  # fmt: skip
    text = "\n".join(reference_markdown(rows, "clipped"))
    assert "| `paper` | `desired` | 0.01, 0.02, 1.14, 0.0996, 0.005, 0.02 | 0.1669 | 0.04 | 0 |" in text
    assert "| `paper` | `clipped` (default) | 0.01, 0.02, 1.14, 0.0377, 0.005, 0.02 | 0.1514 | 0 | 0 |" in text
    assert text.count("(default)") == 2
    assert "(`paper`: goal of joint(s) 3, start of joint(s) 4; `limits`: none)" in text
    assert reference_markdown([], "clipped") == []

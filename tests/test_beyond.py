"""The "Beyond the paper" study: its per-run numbers, tables and figure from planted data."""

from __future__ import annotations

import numpy as np
import pytest

from irp6_mj.control.sets import parameter_set
from irp6_mj.simulation.scenarios import get_scenario
from irp6_mj.studies.acceptance import acceptance_cells, acceptance_grid, acceptance_markdown
from irp6_mj.studies.beyond import (
    SWEEP_SOFT_LIMITS,
    VARIANTS,
    judged_joints,
    soft_limit_forms,
    sweep_row,
    variant_params,
)
from irp6_mj.studies.beyond_output import beyond_markdown, plot_pressure, robustness_table, sweep_table, worst


def _metrics(rms, after, fallbacks=0):
    return {"rms_error_rad": rms, "limit_violation_after_entry_rad": after, "qp_fallbacks": fallbacks,
            "status": "ok", "controller_time_us": {"median": 12.5, "p99": 40.0}}  # fmt: skip


def test_judged_joints_are_the_mpcs_with_goals_inside_table_1():
    paper = get_scenario("paper")  # q_g(3) = -pi/2 lies outside Table 1
    np.testing.assert_array_equal(judged_joints("mpc", paper), [0, 1, 3, 4, 5])
    np.testing.assert_array_equal(judged_joints("hybrid", paper), [3, 4, 5])


def test_sweep_row_on_a_hand_made_log():
    m = _metrics([0.1, 0.2, 9.0, 0.4, 0.0, 0.3], [0.0, 1e-4, 0.5, 2e-4, 0.0, None])
    row = sweep_row(m, np.array([0, 1, 3]))
    assert row["rms_error_rad"] == pytest.approx((0.1 + 0.2 + 0.4) / 3)
    assert row["violation_after_entry_rad"] == pytest.approx(2e-4)
    assert row["step_us_median"] == 12.5 and row["qp_fallbacks"] == 0
    assert sweep_row(m, np.array([5]))["violation_after_entry_rad"] == np.inf  # never entered


def test_variant_params_set_the_right_section():
    base = parameter_set("paper")
    p = variant_params(base, "hybrid", "predicted", "penalty", 0.2)
    assert (p.hybrid.mpc.linearisation, p.hybrid.mpc.soft_limits, p.hybrid.mpc.T_ref) == ("predicted", "penalty", 0.2)
    assert (p.mpc.linearisation, p.mpc.soft_limits, p.mpc.T_ref) == ("initial", "exact", 1.0)
    assert variant_params(base, "hybrid", "current", "exact", 0.0, "predicted").hybrid.coupling == "predicted"
    assert variant_params(base, "hybrid", "current", "exact", 0.0).hybrid.coupling == "estimated"
    with pytest.raises(ValueError, match="coupling is the hybrid's"):
        variant_params(base, "mpc", "current", "exact", 0.0, "predicted")
    q = variant_params(base, "mpc", "current", "exact", 0.0)
    assert (q.mpc.linearisation, q.mpc.T_ref) == ("current", 0.0)
    assert (q.hybrid.mpc.linearisation, q.hybrid.mpc.T_ref) == ("initial", 1.0)


@pytest.fixture()
def planted():
    rows = []
    for scenario in ("paper", "limits"):
        for i, (controller, lin, coupling) in enumerate(VARIANTS):
            for soft in soft_limit_forms(coupling):
                for T in (0.0, 1.0):
                    viol = 0.0123 if soft == "penalty" else 4.56e-4 * T
                    if coupling == "predicted":
                        viol = {"initial": 7.0e-3, "current": 0.0, "predicted": 2.0e-4}[lin] * T
                    rows.append({"scenario": scenario, "controller": controller, "linearisation": lin,
                                 "coupling": coupling, "soft_limits": soft, "T_ref": T,
                                 "rms_error_rad": 0.001 * (i + 1) + 0.01 * T, "violation_after_entry_rad": viol,
                                 "qp_fallbacks": 2 if (lin, soft, T) == ("current", "penalty", 0.0) else 0,
                                 "status": "ok", "step_us_median": 10.0})  # fmt: skip
    tol = {"tolerated": 5.0, "untested_or_failed_beyond": {}}
    robustness = {"initial/exact": {"linearisation": "initial", "soft_limits": "exact", "nominal_limit_excess_rad": 1e-4,
                                    "tolerance": {"payload": tol, "friction": {"tolerated": [0.5, 2.0],
                                                  "untested_or_failed_beyond": {}},
                                                  "mass": {"tolerated": 0.1,
                                                           "untested_or_failed_beyond": {"above": 0.2}}}}}  # fmt: skip
    return {"t_refs": [0.0, 1.0], "sweep": rows, "robustness": robustness}


def test_tables_render_the_planted_numbers(planted):
    table = sweep_table(planted, "paper")
    assert "| T_ref 0 s: RMS [mrad] / viol. [mrad] | T_ref 1 s: RMS [mrad] / viol. [mrad] |" in table
    assert "| mpc | initial | penalty | 1 / 12.3 | 11 / 12.3 |" in table
    assert "| mpc | initial | exact | 1 / 0 | 11 / 0.456 |" in table
    assert "2 fallbacks" in table
    assert len(table.splitlines()) == 2 + sum(len(soft_limit_forms(cp)) for _, _, cp in VARIANTS)
    assert len(VARIANTS) == 9 and SWEEP_SOFT_LIMITS == ("penalty", "exact")
    assert "| hybrid (coupling predicted) | current | exact | 8 / 0 | 18 / 0 |" in table
    assert "| hybrid (coupling predicted) | initial | penalty |" not in table
    rob = robustness_table(planted)
    assert "| initial | exact | <= 5 kg | 0.5x-2x | +-10 % (not at +-20 %) | 0.1 |" in rob
    assert worst(planted, "penalty", "mpc") == pytest.approx(0.0123)
    assert worst(planted, "exact", "hybrid", "limits") == pytest.approx(4.56e-4)  # the paper's coupling
    assert worst(planted, "exact", "hybrid", "limits", coupling="predicted") == pytest.approx(7.0e-3)
    text = "\n".join(beyond_markdown(planted, "fig.png"))
    assert "![tracking pressure against limit violation](fig.png)" in text
    assert "MPC 12.3 mrad with the fixed penalty, 0.456 mrad with the exact soft limits" in text
    assert "on `limits` 12.3 mrad (penalty) and 0.456 mrad (exact)" in text
    assert "on `limits`: 7 mrad (initial), 0 mrad (current), 0.2 mrad (predicted)" in text


def test_figure_is_written_atomically(planted, tmp_path):
    path = plot_pressure(planted, tmp_path / "beyond.png")
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert [p.name for p in tmp_path.iterdir()] == ["beyond.png"]


def test_acceptance_table_from_planted_rows():
    """Per variant and (scenario, psi) column: the worst violation over T_ref and
    violation_tol, the worst tracking ratio to the best fixed penalty, the failing cells
    counted (above 1 mrad, a fallback, or tracking above 1.1x), and whether all pass."""
    rows = []
    for controller, lin, coupling in VARIANTS:
        for scenario in ("paper", "limits"):
            for scale in (1.0, 10.0):
                for T in (0.0, 1.0):
                    cell = {"scenario": scenario, "controller": controller, "linearisation": lin,
                            "coupling": coupling, "T_ref": T, "psi_scale": scale}  # fmt: skip
                    bad = (controller, coupling, scenario, scale, T) == ("hybrid", "estimated", "limits", 10.0, 0.0)
                    slow = (controller, lin, scenario, T) == ("mpc", "predicted", "paper", 1.0)
                    for tol in (1e-6, 1e-3):
                        rows.append({**cell, "form": "exact", "violation_tol": tol, "never_inside": [],
                                     "violation_after_entry_rad": 0.174 if bad else 2e-4 * T,
                                     "tracking_rad": 0.05 if slow else 0.0105,
                                     "qp_fallbacks": 1 if (controller, lin, T, tol) == ("mpc", "current", 1.0, 1e-3)
                                     else 0})  # fmt: skip
                    for pen, track in ((1e5, 0.02), (1e6, 0.01)):
                        rows.append({**cell, "form": "penalty", "slack_penalty": pen, "tracking_rad": track, "never_inside": [],
                                     "violation_after_entry_rad": 0.01, "qp_fallbacks": 0})  # fmt: skip
    text = "\n".join(acceptance_markdown(rows))
    assert "| controller | linearisation | `paper`, psi x1 | `paper`, psi x10 | `limits`, psi x1 | `limits`, psi x10 " \
           "| all pass |" in text  # fmt: skip
    assert "| mpc | initial | 0.2; x1.05 | 0.2; x1.05 | 0.2; x1.05 | 0.2; x1.05 | yes |" in text
    assert "| mpc | current | 0.2; x1.05, 1 fallbacks (1 of 2 fail) |" in text
    assert "| mpc | predicted | 0.2; x5.00 (1 of 2 fail) |" in text
    assert "| hybrid | initial | 0.2; x1.05 | 0.2; x1.05 | 0.2; x1.05 | 174; x1.05 (1 of 2 fail) | no |" in text
    assert text.count("| no |") == 5
    assert acceptance_markdown([]) == []
    cells = acceptance_cells(rows)
    assert len(cells) == len(VARIANTS) * 2 * 2 * 2
    c = next(c for c in cells if (c["controller"], c["linearisation"], c["T_ref"]) == ("mpc", "initial", 1.0))
    assert c["best_penalty_tracking_rad"] == 0.01 and c["tracking_ratio"] == pytest.approx(1.05) and c["passes"]


def test_acceptance_holds_the_exact_form_to_the_best_penalty_that_keeps_the_limits():
    """(b) against the best fixed penalty that itself meets (a) (within 1 mrad after entry,
    no fallback, every joint entered): neither the penalty that tracks best by crossing
    50 mrad nor the one that leaves joint 4 outside throughout is the comparison
    (its ratio is kept as tracking_ratio_all and printed beside); where no penalty keeps the
    limits, the best of all is."""
    cell = {"scenario": "paper", "controller": "mpc", "linearisation": "initial", "coupling": None, "T_ref": 0.0,
            "psi_scale": 10.0}  # fmt: skip
    exact = {**cell, "form": "exact", "violation_tol": 1e-5, "violation_after_entry_rad": 3e-4, "tracking_rad": 0.105,
             "qp_fallbacks": 0, "never_inside": []}  # fmt: skip

    def penalty(pen: float, track: float, viol: float, fb: int = 0, never: tuple = ()) -> dict:
        return {**cell, "form": "penalty", "slack_penalty": pen, "tracking_rad": track, "violation_after_entry_rad": viol,
                "qp_fallbacks": fb, "never_inside": list(never)}  # fmt: skip

    rows = [exact, penalty(1e5, 0.07, 0.05), penalty(1e6, 0.08, 2e-4, fb=1), penalty(1e7, 0.1, 9e-4),
            penalty(1e8, 0.12, 1e-4), penalty(2e8, 0.09, 0.0, never=(4,))]  # fmt: skip
    (c,) = acceptance_cells(rows)
    assert c["best_penalty_tracking_rad"] == 0.07 and c["limit_keeping_penalty_tracking_rad"] == 0.1
    assert c["tracking_ratio"] == pytest.approx(1.05) and c["tracking_ratio_all"] == pytest.approx(1.5)
    assert c["passes"]
    assert "| mpc | initial | 0.3; x1.05 (x1.50 to all penalties) | yes |" in "\n".join(acceptance_markdown(rows))
    crossing = [exact] + [penalty(p, 0.1, 0.05) for p in (1e5, 1e6)]  # no penalty keeps (a): the best of all
    (c,) = acceptance_cells(crossing)
    assert np.isnan(c["limit_keeping_penalty_tracking_rad"]) and c["tracking_ratio"] == pytest.approx(1.05)
    (c,) = acceptance_cells([exact, penalty(1e7, 0.09, 0.0)])  # x1.17 against a limit-keeping penalty: fails
    assert not c["passes"] and c["tracking_ratio"] == c["tracking_ratio_all"] == pytest.approx(0.105 / 0.09)


def test_acceptance_grid_runs_each_cell():
    """One row per form and value in a cell: the exact form at each violation_tol, the
    fixed penalty at each slack_penalty; the MPC's joints judged, with the tracking score."""
    rows = acceptance_grid(scenarios=("limits",), t_refs=(1.0,), psi_scales=(1.0,), variants=(("mpc", "initial", None),),
                           violation_tols=(1e-5,), penalties=(1e6,))  # fmt: skip
    assert [(r["form"], r.get("violation_tol"), r.get("slack_penalty")) for r in rows] == [
        ("exact", 1e-5, None), ("penalty", None, 1e6)]  # fmt: skip
    assert all(r["qp_fallbacks"] == 0 for r in rows) and rows[0]["violation_after_entry_rad"] <= 1e-3
    assert all(r["tracking_rad"] > 0 for r in rows)
    assert acceptance_cells(rows)[0]["passes"]


def test_variant_grid_rows_carry_the_variant_the_cell_and_the_judged_joints():
    """variant_grid: one row per (scenario, variant, cell), in that order, each with the
    variant's names, the cell's fields, the judged joints (1-based) and what row_of makes
    of the run's metrics (here, the run's own scenario check: the hybrid judges its wrist)."""
    from irp6_mj.studies.beyond import variant_grid

    seen = []

    def cells(base, controller, lin, coupling):
        for T_ref in (1.0, 0.5):
            seen.append((controller, lin, coupling, T_ref))
            yield {"T_ref": T_ref}, variant_params(base, controller, lin, "exact", T_ref, coupling)

    def row_of(metrics, joints):
        return {"n_judged": len(joints), "status": metrics["status"]}

    rows = variant_grid(cells, row_of, scenarios=("paper",), variants=(("hybrid", "initial", "estimated"),))
    assert seen == [("hybrid", "initial", "estimated", 1.0), ("hybrid", "initial", "estimated", 0.5)]
    wrist = [int(j) + 1 for j in judged_joints("hybrid", get_scenario("paper"))]
    assert rows == [
        {"scenario": "paper", "controller": "hybrid", "linearisation": "initial", "coupling": "estimated",
         "T_ref": T, "joints": wrist, "n_judged": len(wrist), "status": "ok"}
        for T in (1.0, 0.5)
    ]  # fmt: skip


def test_acceptance_judges_and_prints_each_parameter_set_as_its_own_rows():
    """The same variant and cell under two parameter sets are two cells: each judged on its
    own runs, each its own row of the table (the paper set's first, the other labelled with
    its PD gains), and a note names the other set; rows without a set are the paper's."""
    cell = {"scenario": "limits", "controller": "hybrid", "linearisation": "current", "coupling": "estimated",
            "T_ref": 0.2, "psi_scale": 1.0}  # fmt: skip

    def runs(params: str | None, viol: float) -> list[dict]:
        tag = {} if params is None else {"params": params}
        return [{**cell, **tag, "form": "exact", "violation_tol": 1e-5, "violation_after_entry_rad": viol,
                 "tracking_rad": 0.0105, "qp_fallbacks": 0, "never_inside": []},
                {**cell, **tag, "form": "penalty", "slack_penalty": 1e6, "violation_after_entry_rad": 0.0,
                 "tracking_rad": 0.01, "qp_fallbacks": 0, "never_inside": []}]  # fmt: skip

    rows = runs("tuned", 0.0) + runs(None, 0.02)
    cells = acceptance_cells(rows)
    assert [(c["params"], c["passes"]) for c in cells] == [("tuned", True), ("paper", False)]
    lines = acceptance_markdown(rows)
    table = [ln for ln in lines if ln.startswith("| hybrid")]
    assert table == ["| hybrid | current | 20; x1.05 (1 of 1 fail) | no |",
                     "| hybrid, PD gains `tuned` | current | 0; x1.05 | yes |"], table  # fmt: skip
    assert any("The rows marked PD gains `tuned` run the hybrid with that parameter set" in ln for ln in lines)
    assert not any("PD gains" in ln for ln in acceptance_markdown(runs(None, 0.0)))


def test_acceptance_record_runs_the_grid_once_per_parameter_set_in_order(monkeypatch):
    """acceptance_record: acceptance_grid for each (set, variants) of ACCEPT_SETS, the paper's
    every variant first, then the hybrid's alone under `tuned`, the other arguments passed on."""
    import irp6_mj.studies.acceptance as acc

    calls = []

    def grid(**kw):
        calls.append(kw)
        return [{"params": kw["params"], "n": len(kw["variants"])}]

    monkeypatch.setattr(acc, "acceptance_grid", grid)
    out = acc.acceptance_record(t_refs=(1.0,))
    assert [c["params"] for c in calls] == ["paper", "tuned"] and all(c["t_refs"] == (1.0,) for c in calls)
    assert calls[0]["variants"] == VARIANTS and {v[0] for v in calls[1]["variants"]} == {"hybrid"}
    assert len(calls[1]["variants"]) == sum(v[0] == "hybrid" for v in VARIANTS)
    assert out == [{"params": "paper", "n": len(VARIANTS)}, {"params": "tuned", "n": len(calls[1]["variants"])}]

"""``irp6 bench``: the quick run completes and its JSON holds every field. Speed is never
asserted here (timings depend on the machine and its load); the targets are only recorded."""

from __future__ import annotations

import argparse
import copy
import json

import numpy as np
import pytest

from irp6_mj.cli import bench as bench_cli
from irp6_mj.errors import ParameterError
from irp6_mj.studies import bench as B

STEP_KEYS = ("ctc_pd_step_us", "computed_torque_step_us", "mpc_step_us", "hybrid_step_us")
TOP_KEYS = (*STEP_KEYS, "qp_solve_us", "dynamics_terms_us", "analytic_rne_us", "realtime_factor", "render_fps",
            "qp_iterations", "qp_fallbacks", "hybrid_over_mpc_controller_time", "machine", "targets", "yardsticks_us",
            "peers", "peers_skipped", "target_ratios", "mpc_sizes")  # fmt: skip
MACHINE_KEYS = ("cpu_model", "cpu_count", "python", "numpy", "mujoco", "osqp", "daqp", "mujoco_gl", "peers")


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="irp6")
    sub = parser.add_subparsers(dest="command", required=True)
    bench_cli.add_parser(sub)
    return parser


@pytest.fixture(scope="module")
def quick(tmp_path_factory):
    """One ``bench --quick`` through the command function; its JSON, table and performance markdown."""
    out = tmp_path_factory.mktemp("bench")
    args = _parser().parse_args(["bench", "--quick", "--json", str(out / "b.json"), "--table", str(out / "b.md")])
    assert args.func(args) == 0
    bench = json.loads((out / "b.json").read_text())
    return {"json": bench, "table": (out / "b.md").read_text(), "section": B.performance_markdown(bench)}


@pytest.mark.slow  # the quick bench runs every controller and linearisation (CI runs it)
def test_quick_json_has_every_field(quick):
    b = quick["json"]
    for key in TOP_KEYS:
        assert key in b, key
    for key in (*STEP_KEYS, "qp_solve_us", "dynamics_terms_us", "analytic_rne_us"):
        assert set(b[key]) >= {"median", "p99"}, key
        assert b[key]["median"] is not None and b[key]["median"] > 0, key
    for key in STEP_KEYS:
        assert {"p50", "p99.9", "max", "deadline_misses", "longest_miss_run"} <= set(b[key]), key
    assert set(b["yardsticks_us"]) == {"mj_step", "cholesky_solve", "matvec_W_xi", "matvec_rows"}
    assert all(v["median"] > 0 for v in b["yardsticks_us"].values())
    assert "daqp-warm" in b["peers"] and b["peers"]["daqp-warm"]["median"] > 0
    assert b["target_ratios"]["fixed_step_over_daqp_warm"] > 0 and b["target_ratios"]["successive_over_fixed"] > 0
    rounds = b["mpc_step_us_by_linearisation"]["rounds"]  # one median per round and mode, DAQP warm beside
    assert set(rounds) == {"initial", "current", "predicted", "daqp-warm", "dynamics-call"}
    assert all(len(v) == b["settings"]["repeats"] and all(x > 0 for x in v) for v in rounds.values())
    assert b["target_ratios"]["fixed_step_over_daqp_warm_range"][0] > 0
    assert b["target_ratios"]["successive_over_fixed_range"][0] > 0
    totals = b["controller_time_ms_rounds"]  # one whole run's controller time per round, MPC and hybrid in lockstep
    assert set(totals) == {"mpc", "hybrid"} and all(len(v) == b["settings"]["repeats"] for v in totals.values())
    assert b["target_ratios"]["hybrid_over_mpc_controller_time"] == pytest.approx(
        totals["hybrid"][0] / totals["mpc"][0]
    )
    assert all(v.get("kernel") is not None for v in b["machine"]["blas"]["openblas"].values())
    for key in ("realtime_factor", "realtime_factor_cpu", "realtime_factor_end_to_end"):
        assert set(b[key]) == {"ctc-pd", "computed-torque", "mpc", "hybrid"}, key
        assert all(v > 0 for v in b[key].values()), key
    assert set(b["qp_iterations"]) == {"median", "max"}
    assert isinstance(b["qp_fallbacks"], int)
    assert b["hybrid_over_mpc_controller_time"] > 0
    assert b["render_fps"] is None or b["render_fps"] > 0
    assert b["render_fps"] is not None or b["render_error"]
    for key in MACHINE_KEYS:
        assert key in b["machine"], key
    assert "openblas" in b["machine"]["blas"]
    assert b["settings"]["quick"] is True and b["settings"]["repeats"] == B.QUICK["repeats"]
    assert all(s == "ok" for s in b["status"].values())
    json.dumps(b, allow_nan=False)


@pytest.mark.slow  # the quick bench runs every controller and linearisation (CI runs it)
def test_targets_state_value_and_verdict(quick):
    targets = quick["json"]["targets"]
    assert {name for name, *_ in B.TARGETS} <= set(targets)
    for name, _desc, path, op, threshold, _unit in B.TARGETS:
        t = targets[name]
        assert t["op"] == op and t["threshold"] == threshold and t["source"] == ".".join(path)
        assert t["pass"] is None and t["measured"] is not None, name  # --quick: measured, not judged
    assert targets["all_pass"] is None
    table = B.bench_table(quick["json"])
    assert "not judged (--quick)" in table and "fail" not in table


@pytest.mark.slow  # the quick bench runs every controller and linearisation (CI runs it)
def test_quick_bench_exit_status_agrees_with_its_output(quick, tmp_path, capsys, monkeypatch):
    from irp6_mj import cli

    bench = json.loads(json.dumps(quick["json"]))  # a copy
    monkeypatch.setattr(bench_cli, "run_bench", lambda **kw: bench)
    code = cli.main(["bench", "--quick", "--json", str(tmp_path / "b.json"), "--table", str(tmp_path / "b.md")])
    assert code == 0 and "no target judged" in capsys.readouterr().err
    full = json.loads(json.dumps(quick["json"]))
    full["settings"]["quick"] = False
    full["targets"] = B.evaluate_targets(full)
    first = B.TARGETS[0][0]
    full["targets"][first] = {**full["targets"][first], "pass": False}  # a missed target
    monkeypatch.setattr(bench_cli, "run_bench", lambda **kw: full)
    code = cli.main(["bench", "--json", str(tmp_path / "c.json"), "--table", str(tmp_path / "c.md")])
    err = capsys.readouterr().err
    assert code == bench_cli.EXIT_TARGETS_MISSED and "targets not met" in err


def _step(median: float, p999: float = 500.0, run: int = 0) -> dict:
    return {"median": median, "p99": p999 / 2, "p99.9": p999, "longest_miss_run": run}


def test_evaluate_targets_pass_fail_and_missing():
    """Each target judges its ratio or bound on both sides; a missing value is not judged."""
    good = {"ctc_pd_step_us": _step(3.0), "computed_torque_step_us": _step(10.0), "mpc_step_us": _step(30.0),
            "hybrid_step_us": _step(10.0), "qp_fallbacks": 0, "hybrid_over_mpc_controller_time": 0.3,
            "peers": {"daqp-warm": {"median": 31.0}}, "dynamics_terms_us": {"median": 5.0},
            "mpc_step_us_by_linearisation": {"initial": _step(30.0), "current": _step(60.0),
                                             "predicted": _step(75.0), "fallbacks": 0}}  # fmt: skip
    good["target_ratios"] = B.target_ratios(good)
    assert good["target_ratios"]["fixed_step_over_daqp_warm"] == pytest.approx(30.0 / 31.0)
    assert good["target_ratios"]["successive_over_fixed"] == pytest.approx(2.5)
    assert good["target_ratios"]["fixed_step_over_dynamics_call"] == pytest.approx(6.0)  # <= 50 / 5.73
    assert good["target_ratios"]["successive_step_over_dynamics_call"] == pytest.approx(15.0)  # <= 100 / 5.73
    t = B.evaluate_targets(good)
    assert t["all_pass"] and all(t[n]["pass"] for n, *_ in B.TARGETS)
    bad = copy.deepcopy(good)
    bad["peers"]["daqp-warm"]["median"] = 29.0  # the MPC's whole step now slower than DAQP alone
    bad["mpc_step_us_by_linearisation"]["predicted"]["median"] = 75.1
    bad["hybrid_step_us"] = _step(10.0, p999=1000.0, run=20)  # p99.9 must stay under 1 ms, misses under 20
    bad["qp_fallbacks"] = 3
    bad["dynamics_terms_us"]["median"] = 3.0  # 30 / 3 = 10 > 8.73, 75.1 / 3 > 17.45: the steps now slow for the machine
    del bad["hybrid_over_mpc_controller_time"]
    bad["target_ratios"] = B.target_ratios(bad)
    t = B.evaluate_targets(bad)
    for name in (
        "fixed_over_daqp",
        "successive_over_fixed",
        "fixed_over_dynamics",
        "successive_over_dynamics",
        "step_p999",
        "miss_run",
        "mpc_qp_fallbacks",
    ):
        assert t[name]["pass"] is False, name
    assert t["hybrid_over_mpc"]["pass"] is None and t["mpc_by_linearisation_fallbacks"]["pass"] is True
    assert not t["all_pass"]


def test_step_ratios_are_taken_round_by_round():
    """With rounds recorded, each ratio target is the median over rounds of the round's
    ratio (so a machine whose speed drifts between rounds moves both sides of a ratio
    alike), with its range over rounds; without them, the ratio of the medians."""
    lin = {"initial": _step(20.0), "current": _step(50.0), "predicted": _step(60.0), "fallbacks": 0,
           "rounds": {"initial": [10.0, 20.0, 40.0], "predicted": [25.0, 40.0, 120.0],
                      "daqp-warm": [12.5, 20.0, 32.0], "dynamics-call": [5.0, 10.0, 20.0]}}  # fmt: skip
    bench = {"mpc_step_us_by_linearisation": lin, "peers": {"daqp-warm": {"median": 10.0}},
             "dynamics_terms_us": {"median": 10.0},
             "controller_time_ms_rounds": {"mpc": [20.0, 40.0, 10.0], "hybrid": [8.0, 24.0, 6.0]},
             "hybrid_over_mpc_controller_time": 0.9}  # fmt: skip
    r = B.target_ratios(bench)
    assert r["hybrid_over_mpc_controller_time"] == pytest.approx(0.6)  # rounds 0.4, 0.6, 0.6 (not 0.9, the repeats')
    assert r["hybrid_over_mpc_controller_time_range"] == pytest.approx([0.4, 0.6])
    assert r["fixed_step_over_daqp_warm"] == pytest.approx(1.0)  # rounds 0.8, 1.0, 1.25
    assert r["fixed_step_over_daqp_warm_range"] == pytest.approx([0.8, 1.25])
    assert r["successive_over_fixed"] == pytest.approx(2.5)  # rounds 2.5, 2.0, 3.0
    assert r["successive_over_fixed_range"] == pytest.approx([2.0, 3.0])
    assert r["fixed_step_over_dynamics_call"] == pytest.approx(2.0)  # rounds 2, 2, 2
    assert r["successive_step_over_dynamics_call"] == pytest.approx(5.0)  # rounds 5, 4, 6
    assert r["successive_step_over_dynamics_call_range"] == pytest.approx([4.0, 6.0])
    del lin["rounds"], bench["controller_time_ms_rounds"]
    r = B.target_ratios(bench)
    assert r["hybrid_over_mpc_controller_time"] == 0.9
    assert r["fixed_step_over_daqp_warm"] == pytest.approx(2.0) and r["successive_over_fixed"] == pytest.approx(3.0)
    assert r["successive_over_fixed_range"] == [None, None]
    assert r["fixed_step_over_dynamics_call"] == pytest.approx(2.0) and r["successive_step_over_dynamics_call"] == 6.0


def test_step_summary_percentiles_and_deadline_misses():
    """p50 / p99.9 per repeat (medians over repeats), misses over 1 ms counted over all
    repeats, the longest run of them within one repeat."""
    from irp6_mj.studies.bench.stats import DEADLINE_S, step_summary

    a = np.full(1000, 10e-6)
    a[[5, 6, 7, 500]] = 2 * DEADLINE_S  # a run of 3 misses and one alone
    b = np.full(1000, 20e-6)
    b[10:12] = 1.5 * DEADLINE_S
    s = step_summary([a, b])
    assert s["p50"] == pytest.approx(15.0) and s["max"] == pytest.approx(2000.0)
    assert s["deadline_misses"] == 6 and s["longest_miss_run"] == 3 and s["samples"] == 2000
    assert s["p99.9"] == pytest.approx(np.median([np.percentile(a, 99.9), np.percentile(b, 99.9)]) * 1e6)


def test_every_installed_peer_solves_a_small_qp_to_its_known_answer():
    """min 0.5 |z|^2 - [2, 1] z  s.t.  -1 <= z <= 1.4, z1 + z2 <= 2: KKT with the row and z1's
    upper bound active gives z = (1.4, 0.6) (multipliers 0.4 and 0.2, both > 0); each
    installed peer gets it, warm or cold, the others are named as skipped."""
    from types import SimpleNamespace

    from irp6_mj.studies.bench.peers import PEERS, installed_peers, solutions, time_peers

    qp = SimpleNamespace(H=np.eye(2), f=np.array([-2.0, -1.0]), A=np.array([[1.0, 1.0]]), n=2,
                         lower=np.array([-1.0, -1.0, -np.inf]), upper=np.array([1.4, 1.4, 2.0]))  # fmt: skip
    have, skipped = installed_peers()
    assert len(have) + len(skipped) == len(PEERS) and "daqp-warm" in have
    res = time_peers([qp, qp], repeats=1, budget_s=5.0)
    assert res["skipped"] == skipped
    for name, r in res["peers"].items():
        assert r["failed"] == 0 and r["disagree"] == 0 and r["qps"] == 2 and r["times"][0].size == 2, name
    for name, xs in solutions([qp, qp]).items():
        for x in xs:
            assert x is not None and np.allclose(x, [1.4, 0.6], atol=1e-5), (name, x)


@pytest.mark.slow  # the quick bench runs every controller and linearisation (CI runs it)
def test_table_and_section_come_from_the_json(quick):
    assert "| MPC |" in quick["table"] and "| target |" in quick["table"]
    section = quick["section"]
    assert section.startswith("## Performance")
    for paper in ("11.05 s", "16.50 s", "13.40 s", "18.8%", "26%"):
        assert paper in section, paper
    # Distinctive values planted in the JSON must show up: nothing is typed in by hand.
    b = copy.deepcopy(quick["json"])
    b["ratios"]["controller_time"]["hybrid/mpc"]["median"] = 0.4321
    b["ratios"]["run_time"]["mpc/ctc-pd"]["median"] = 7.654
    b["realtime_factor"]["mpc"] = 123.4
    b["mpc_step_us"]["median"] = 43.21
    b["machine"]["cpu_model"] = "Test CPU 9000"
    b["targets"] = B.evaluate_targets(b)
    text = B.performance_markdown(b)
    for planted in ("0.432", "7.65", "123", "43.2", "Test CPU 9000", "56.8%"):
        assert planted in text, planted
    assert "--quick" in text  # a quick run says it is not to be quoted


def test_bad_repeats_rejected():
    with pytest.raises(ParameterError, match="repeats must be a positive integer"):
        B.run_bench(repeats=0)
    with pytest.raises(ParameterError, match="blas_threads must be a positive integer"):
        B.run_bench(blas_threads=0)
    with pytest.raises(SystemExit) as exc:
        _parser().parse_args(["bench", "--repeats", "0"])
    assert exc.value.code == 2


def test_qp_shim_restores_the_backends():
    from irp6_mj.control.mpc import backends as qp

    before = {cls: cls.__dict__.get("solve") for cls in qp.BACKENDS.values()}
    with B.time_qp_solves([], [0]) as wrapped:
        assert wrapped >= 1
        assert any(cls.__dict__.get("solve") is not before[cls] for cls in before)
    assert {cls: cls.__dict__.get("solve") for cls in qp.BACKENDS.values()} == before


def test_cli_wiring_if_present(capsys):
    from irp6_mj import cli

    parser = cli.build_parser()
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    assert "bench" in sub.choices
    with pytest.raises(SystemExit) as exc:
        cli.main(["bench", "--repeats", "0"])
    assert exc.value.code == 2


def test_blas_thread_limit_is_restored():
    before = B.blas_info()["openblas"]
    if not before:
        pytest.skip("no bundled OpenBLAS found")
    with B.limit_blas_threads(1):
        assert all(v["threads"] == 1 for v in B.blas_info()["openblas"].values())
    assert B.blas_info()["openblas"] == before


def test_frozen_heap_gives_the_objects_back_to_the_collector_even_when_the_block_raises():
    """While the bench runs, what survives a collection is frozen (each timed piece's
    collection then scans only newer objects); on exit, raised or not, nothing stays frozen,
    and outside the block settle_heap only collects."""
    import gc

    from irp6_mj.studies.bench.heap import frozen_heap, settle_heap

    assert gc.get_freeze_count() == 0
    with pytest.raises(KeyboardInterrupt), frozen_heap():
        frozen = gc.get_freeze_count()
        assert frozen > 0
        kept = [[i] for i in range(1000)]  # made after the freeze: tracked until settle_heap
        settle_heap()
        assert gc.get_freeze_count() >= frozen + len(kept)
        raise KeyboardInterrupt
    assert gc.get_freeze_count() == 0
    settle_heap()
    assert gc.get_freeze_count() == 0


def _full(quick_json: dict) -> dict:
    """The quick run's JSON as a full run's (targets judged), for the command's writing paths."""
    full = json.loads(json.dumps(quick_json))
    full["settings"]["quick"] = False
    full["targets"] = B.evaluate_targets(full)
    return full


@pytest.mark.slow  # reads the quick bench's JSON (CI runs it)
def test_section_rewrites_only_the_marked_section_or_writes_a_new_file(quick, tmp_path, monkeypatch):
    """``--section DOC``: between DOC's performance markers the section generated from the
    run (the same body the regeneration writes into docs/performance.md), the rest of DOC
    as it was; a file that does not exist yet gets the markers and the section alone."""
    from irp6_mj import cli
    from irp6_mj.studies.docs import performance_body

    bench = _full(quick["json"])
    monkeypatch.setattr(bench_cli, "run_bench", lambda **kw: bench)
    doc = tmp_path / "doc.md"
    doc.write_text("# Title\n\n<!-- BEGIN performance -->\nold numbers\n<!-- END performance -->\n\nafter\n")
    args = ["bench", "--json", str(tmp_path / "b.json"), "--table", str(tmp_path / "b.md"), "--section"]
    assert cli.main([*args, str(doc)]) in (0, bench_cli.EXIT_TARGETS_MISSED)
    body = performance_body(bench)
    assert doc.read_text() == f"# Title\n\n<!-- BEGIN performance -->\n{body}\n<!-- END performance -->\n\nafter\n"
    new = tmp_path / "new.md"
    assert cli.main([*args, str(new)]) in (0, bench_cli.EXIT_TARGETS_MISSED)
    assert new.read_text() == f"<!-- BEGIN performance -->\n{body}\n<!-- END performance -->\n"


@pytest.mark.parametrize("quick_run", [False, True])
def test_section_without_markers_or_with_quick_is_refused_before_any_work(tmp_path, monkeypatch, capsys, quick_run):
    """``--section`` naming a document without the performance markers (README.md, a note),
    or given with ``--quick``: one line, exit 2, before anything is timed; the document,
    the JSON and the table untouched."""
    from irp6_mj import cli

    def never(**kw):
        raise AssertionError("the bench ran")

    monkeypatch.setattr(bench_cli, "run_bench", never)
    doc = tmp_path / "notes.md"
    doc.write_text("<!-- BEGIN performance -->\nmine\n<!-- END performance -->\n" if quick_run else "my notes\n")
    before = doc.read_text()
    argv = ["bench", "--json", str(tmp_path / "b.json"), "--table", str(tmp_path / "b.md"), "--section", str(doc)]
    assert cli.main([*argv, *(["--quick"] if quick_run else [])]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and ("--quick is a smoke test" if quick_run else "has no <!-- BEGIN performance -->") in err[0]
    assert doc.read_text() == before and not (tmp_path / "b.json").exists() and not (tmp_path / "b.md").exists()

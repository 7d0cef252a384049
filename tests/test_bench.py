"""``irp6 bench``: the quick run completes and its JSON holds every field. Speed is never
asserted here (timings depend on the machine and its load); the targets are only recorded."""

from __future__ import annotations

import argparse
import copy
import json

import pytest

from irp6_mj.cli import bench as bench_cli
from irp6_mj.errors import ParameterError
from irp6_mj.studies import bench as B

STEP_KEYS = ("ctc_pd_step_us", "computed_torque_step_us", "mpc_step_us", "hybrid_step_us")
TOP_KEYS = (*STEP_KEYS, "qp_solve_us", "dynamics_terms_us", "analytic_rne_us", "realtime_factor", "render_fps",
            "qp_iterations", "qp_fallbacks", "hybrid_over_mpc_controller_time", "machine", "targets")  # fmt: skip
MACHINE_KEYS = ("cpu_model", "cpu_count", "python", "numpy", "mujoco", "osqp", "daqp", "mujoco_gl")


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="irp6")
    sub = parser.add_subparsers(dest="command", required=True)
    bench_cli.add_parser(sub)
    return parser


@pytest.fixture(scope="module")
def quick(tmp_path_factory):
    """One ``bench --quick`` through the command function; its JSON, table and section."""
    out = tmp_path_factory.mktemp("bench")
    args = _parser().parse_args(["bench", "--quick", "--json", str(out / "b.json"), "--table", str(out / "b.md"),
                                 "--section", str(out / "perf.md")])  # fmt: skip
    assert args.func(args) == 0
    return {
        "json": json.loads((out / "b.json").read_text()),
        "table": (out / "b.md").read_text(),
        "section": (out / "perf.md").read_text(),
    }


@pytest.mark.slow  # the quick bench runs every controller and linearisation (CI runs it)
def test_quick_json_has_every_field(quick):
    b = quick["json"]
    for key in TOP_KEYS:
        assert key in b, key
    for key in (*STEP_KEYS, "qp_solve_us", "dynamics_terms_us", "analytic_rne_us"):
        assert set(b[key]) >= {"median", "p99"}, key
        assert b[key]["median"] is not None and b[key]["median"] > 0, key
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


def test_evaluate_targets_pass_fail_and_missing():
    good = {"mpc_step_us": {"median": 10.0, "p99": 100.0}, "qp_fallbacks": 0, "hybrid_over_mpc_controller_time": 0.3,
            "realtime_factor": {"mpc": 80.0, "ctc-pd": 500.0}, "dynamics_terms_us": {"median": 4.0},
            "mpc_step_us_by_linearisation": {"initial": {"median": 30.0, "p99": 300.0},
                                             "predicted": {"median": 90.0, "p99": 900.0}, "fallbacks": 0}}  # fmt: skip
    t = B.evaluate_targets(good)
    assert t["all_pass"] and all(t[n]["pass"] for n, *_ in B.TARGETS)
    bad = copy.deepcopy(good)
    bad["mpc_step_us"]["p99"] = 2000.0
    bad["qp_fallbacks"] = 3
    del bad["realtime_factor"]["ctc-pd"]
    bad["mpc_step_us_by_linearisation"]["predicted"]["median"] = 101.0
    t = B.evaluate_targets(bad)
    assert t["mpc_step_p99"]["pass"] is False and t["mpc_qp_fallbacks"]["pass"] is False
    assert t["mpc_predicted_median"]["pass"] is False and t["mpc_initial_median"]["pass"] is True
    assert t["ctc_pd_realtime"]["pass"] is None and not t["all_pass"]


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

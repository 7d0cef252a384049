"""Model-mismatch study: perturbed plants, the study's outputs, validation, backends."""

from __future__ import annotations

import hashlib
import json
import sys

import numpy as np
import pytest

from irp6_mj.cli import main
from irp6_mj.errors import ModelError, ParameterError
from irp6_mj.model.mjcf import ROBOT_XML, SCENE_XML, load_model
from irp6_mj.model.plant import PlantPerturbation, perturbed_plant
from irp6_mj.simulation.runner import run
from irp6_mj.studies.robustness import (
    BackendError,
    StudySpec,
    execute,
    plan,
    run_study,
    strip_timing,
    summarise,
    tolerance,
)

FAST = ("ctc-pd", "computed-torque")


def _strict_load(path):
    def bad(token):
        raise AssertionError(f"non-finite JSON constant {token}")

    return json.loads(path.read_text(), parse_constant=bad)


def _tiny_spec(controllers=FAST, **kw):
    base = dict(scenario="paper", controllers=controllers, payload_kg=(0.0, 5.0), friction_scale=(2.0,),
                mass_spread=(0.2,), seeds=2, faults={})  # fmt: skip
    base.update(kw)
    return StudySpec(**base)


# ---------------------------------------------------------------- perturbed plants
def test_plant_perturbations_and_file_untouched():
    digest = {p: hashlib.sha256(p.read_bytes()).hexdigest() for p in (ROBOT_XML, SCENE_XML)}
    nominal = load_model()
    same = perturbed_plant(PlantPerturbation())
    np.testing.assert_array_equal(same.body_mass, nominal.body_mass)
    np.testing.assert_array_equal(same.dof_damping, nominal.dof_damping)

    heavy = perturbed_plant(PlantPerturbation(payload_kg=5.0))
    assert heavy.nbody == nominal.nbody + 1
    assert heavy.body_mass.sum() == pytest.approx(nominal.body_mass.sum() + 5.0)
    flange = nominal.site("flange")
    payload = heavy.body("payload")
    assert payload.parentid[0] == nominal.body("link6").id
    np.testing.assert_allclose(heavy.body_pos[payload.id], nominal.site_pos[flange.id])

    rough = perturbed_plant(PlantPerturbation(friction_scale=2.0))
    np.testing.assert_allclose(rough.dof_damping, 2.0 * nominal.dof_damping)
    np.testing.assert_array_equal(rough.body_mass, nominal.body_mass)

    a = PlantPerturbation(mass_spread=0.2, mass_seed=3)
    fa = a.mass_factors()
    np.testing.assert_array_equal(fa, PlantPerturbation(mass_spread=0.2, mass_seed=3).mass_factors())
    assert not np.allclose(fa, PlantPerturbation(mass_spread=0.2, mass_seed=4).mass_factors())
    assert np.all(np.abs(fa - 1.0) <= 0.2) and np.any(np.abs(fa - 1.0) > 0.05)
    m = perturbed_plant(a)
    links = [nominal.body(f"link{i}").id for i in range(1, 7)]
    np.testing.assert_allclose(m.body_mass[links], nominal.body_mass[links] * fa)
    np.testing.assert_allclose(m.body_inertia[links], nominal.body_inertia[links] * fa[:, None])

    assert digest == {p: hashlib.sha256(p.read_bytes()).hexdigest() for p in (ROBOT_XML, SCENE_XML)}


@pytest.mark.parametrize(
    ("kw", "match"),
    [
        ({"payload_kg": 60}, r"payload_kg = 60 is outside the allowed range \[0, 50\] kg"),
        ({"payload_kg": -1}, r"payload_kg = -1 .*\[0, 50\] kg"),
        ({"friction_scale": 0}, r"friction_scale = 0 .*\(0, 100\]"),
        ({"friction_scale": "x"}, r"friction_scale must be a number"),
        ({"mass_spread": 1.5}, r"mass_spread = 1.5 .*\[0, 0.9\]"),
        ({"mass_seed": -2}, r"mass_seed = -2 .*integer >= 0"),
    ],
)
def test_plant_perturbation_validation(kw, match):
    with pytest.raises(ParameterError, match=match):
        perturbed_plant(PlantPerturbation(**kw))


def test_controller_keeps_its_nominal_model():
    """With a 5 kg payload, computed torque on the nominal model tracks worse than with the true one."""
    from dataclasses import replace

    from irp6_mj.simulation.scenarios import get_scenario

    slow = replace(get_scenario("paper"), name="slow", t_f=4.0, duration=5.0)  # no saturation
    heavy = perturbed_plant(PlantPerturbation(payload_kg=5.0))
    nominal = load_model()
    mismatched = run("computed-torque", slow, plant=heavy, controller_model=nominal).metrics
    informed = run("computed-torque", slow, plant=heavy, controller_model=heavy).metrics
    base = run("computed-torque", slow).metrics
    assert max(mismatched["saturation_fraction"]) == 0
    assert np.max(mismatched["rms_error_rad"]) > 3 * np.max(informed["rms_error_rad"])
    np.testing.assert_allclose(informed["rms_error_rad"], base["rms_error_rad"], rtol=0.2, atol=1e-4)


# ---------------------------------------------------------------- the study
def test_quick_study_end_to_end(tmp_path, capsys):
    from irp6_mj.control import CONTROLLERS

    out = tmp_path / "study"
    rc = main(["robustness", "--quick", "--out", str(out), "--workers", "2"])
    assert rc == 0
    printed = capsys.readouterr().out
    assert "| payload | 5 kg | ctc-pd |" in printed and "Tolerated mismatch" in printed
    data = _strict_load(out / "robustness.json")
    assert (out / "robustness.md").read_text() in printed
    assert (out / "robustness.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert data["study"]["controllers"] == list(CONTROLLERS)
    assert data["study"]["payload_kg"] == [0.0, 5.0] and data["study"]["seeds"] == 1
    assert [r["task"] for r in data["runs"]] == list(range(len(data["runs"])))
    # 1 nominal + payload 5 + friction 0.5, 2 + mass 0.2 x 1 seed + pulse + noise (+ QP failure)
    assert len(data["runs"]) == 2 * 7 + 2 * 8
    for r in data["runs"]:
        assert r["metrics"]["status"] == "ok", r
        assert r["metrics"]["controller"] == r["controller"]
    assert {(k["controller"], k["fault_case"]) for k in data["study"]["skipped_faults"]} == {
        ("ctc-pd", "qp-failure"), ("computed-torque", "qp-failure")}  # fmt: skip
    faults = {(r["controller"], r["fault_case"]): r["metrics"] for r in data["runs"] if r["fault_case"]}
    assert set(faults) == {(c, f) for c in CONTROLLERS for f in ("torque-pulse", "sensor-noise")} | {
        ("mpc", "qp-failure"), ("hybrid", "qp-failure")}  # fmt: skip
    assert faults[("ctc-pd", "torque-pulse")]["faults"][0]["kind"] == "torque_pulse"
    assert faults[("mpc", "sensor-noise")]["faults"][0]["kind"] == "measurement_noise"
    for c in ("mpc", "hybrid"):
        m = faults[(c, "qp-failure")]
        assert m["faults"][0]["failed_solves"] == 5 and m["qp_fallbacks"] >= 5
        assert "injected failure" in m["qp_fallback_reasons"]
    by = {(r["controller"], r["axis"], r["level"]): r for r in data["summary"]}
    assert by[("ctc-pd", "payload", 5.0)]["rms_error_rad"] > by[("ctc-pd", "nominal", None)]["rms_error_rad"]
    assert set(data["tolerance"]) == set(CONTROLLERS)
    assert set(data["tolerance"]["ctc-pd"]) == {"payload", "friction", "mass"}


def test_pool_matches_in_process_and_order_is_the_grid():
    spec = _tiny_spec()
    serial = run_study(spec, workers=1)
    pooled = run_study(spec, workers=2)
    assert strip_timing(serial.to_json()) == strip_timing(pooled.to_json())
    tasks, points, _ = plan(spec)
    assert [r["task"] for r in pooled.runs] == [t.index for t in tasks]
    # Mass points: one per seed, each its own plant; nominal levels share the nominal run.
    mass = [p for p in points if p["axis"] == "mass" and p["controller"] == "ctc-pd"]
    assert [p["seed"] for p in mass] == [0, 1] and len({p["task"] for p in mass}) == 2
    nominal = [p["task"] for p in points if p["controller"] == "ctc-pd" and p["level"] in (None, 0.0)]
    assert len(set(nominal)) == 1


def test_results_ordered_whatever_finishes_first(monkeypatch):
    """Completions handed back in reverse order still give the results in task order."""
    import concurrent.futures as cf

    spec = _tiny_spec(controllers=("ctc-pd",), payload_kg=(0.0, 1.0, 2.0), friction_scale=(1.0,), mass_spread=(0.0,))
    tasks, _, _ = plan(spec)
    real = cf.as_completed
    seen = []

    def reversed_completion(fs, timeout=None):
        done = list(real(fs, timeout))[::-1]
        seen.extend(done)
        return iter(done)

    monkeypatch.setattr(cf, "as_completed", reversed_completion)
    runs = execute(tasks, workers=2)
    assert len(seen) == 3
    assert [r["task"] for r in runs] == [0, 1, 2]
    assert [r["perturbation"]["payload_kg"] for r in runs] == [0.0, 1.0, 2.0]


def test_summary_and_tolerance_rule():
    def m(rms, status="ok", excess=0.0):
        return {"metrics": {"rms_error_rad": [rms] * 6, "max_error_rad": [rms] * 6, "max_abs_torque_nm": [1.0] * 6,
                            "saturation_fraction": [0.0] * 6, "limit_excess_rad": excess, "rms_torque_ratio": 0.1,
                            "status": status, "qp_fallbacks": 0}}  # fmt: skip

    runs = [m(0.01), m(0.015), m(0.05), m(0.012), m(0.1, "diverged"), m(0.011), m(0.02, excess=0.5)]
    pts = [("nominal", None), ("payload", 1.0), ("payload", 5.0), ("friction", 0.5), ("friction", 2.0),
           ("mass", 0.1), ("mass", 0.2)]  # fmt: skip
    points = [{"controller": "c", "axis": a, "level": lv, "seed": None, "task": i} for i, (a, lv) in enumerate(pts)]
    summary = summarise(points, runs)
    tol = tolerance(summary)["c"]
    assert tol["payload"]["tolerated"] == 1.0 and tol["payload"]["untested_or_failed_beyond"] == {"above": 5.0}
    assert tol["friction"]["tolerated"] == [0.5, 1.0]
    assert tol["mass"]["tolerated"] == 0.1
    assert next(r for r in summary if r["level"] == 2.0)["status"] == "diverged 1/1"


# ---------------------------------------------------------------- inputs from outside
@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--payload", "0,60"], "payload_kg = 60.0 is outside the allowed range [0, 50] kg"),
        (["--payload", "0,a"], "--payload expects comma-separated numbers"),
        (["--friction", "0"], "friction_scale = 0.0 is outside the allowed range (0, 100]"),
        (["--friction=-1,2"], "friction_scale = -1.0 is outside"),
        (["--mass-spread", "0.95"], "mass_spread = 0.95 is outside the allowed range [0, 0.9]"),
        (["--seeds", "-1"], "seeds = -1 is outside the allowed range: an integer >= 1"),
        (["--seed", "-3"], "seed = -3 is outside the allowed range: an integer >= 0"),
        (["--scenario", "nope"], "unknown scenario 'nope'; expected one of ['limits', 'paper']"),
        (["--controllers", "ctc-pd,pid"], "unknown controller 'pid'"),
        (["--workers", "0"], "workers = 0 is outside the allowed range: an integer >= 1"),
        (["--address", "auto"], "address 'auto' is only used with backend 'ray'"),
        (["--set", "ctc-pd.kp=-1"], "ctc-pd.kp must be >= 0"),
        (["--set", "bogus=1"], "unknown parameter 'bogus'"),
        (["--params-file", "/nonexistent.toml"], "parameter file '/nonexistent.toml' not found"),
        (["--pulse", "7,10,0.5,0.1"], "pulse.joint = 7 is outside the allowed range: an integer in [1, 6]"),
        (["--pulse", "2,10,0.5,0"], "pulse.duration_s = 0.0 is outside the allowed range (0, inf) s"),
        (["--pulse", "2,10"], "--pulse expects JOINT,NM,T_START,DURATION"),
        (["--noise=-0.1,0"], "noise.q_std_rad = -0.1 is outside the allowed range [0, 0.5] rad"),
    ],
)
def test_bad_input_fails_before_any_simulation(argv, message, tmp_path, capsys, monkeypatch):
    from irp6_mj.studies.robustness import tasks  # where every backend looks execute_task up

    def no_sim(task):
        raise AssertionError("a simulation started before the input was validated")

    monkeypatch.setattr(tasks, "execute_task", no_sim)
    out = tmp_path / "out"
    rc = main(["robustness", "--quick", "--controllers", "ctc-pd", "--out", str(out), "--workers", "1", *argv])
    err = capsys.readouterr().err
    assert rc == 2
    assert err.startswith("irp6 robustness: error: ") and err.count("\n") == 1, err
    assert message in err, err
    assert not out.exists()


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("payload_kg = [0, 70]\n", "payload_kg = 70 is outside the allowed range [0, 50] kg"),
        ("seeds = -2\n", "seeds = -2 is outside"),
        ("friction = [1]\n", "unknown key 'friction'; allowed keys:"),
        ("payload_kg = 3\n", "payload_kg must be a list of numbers"),
        ("[faults.torque-pulse]\njoint = 0\n", "pulse.joint = 0 is outside"),
        ("[faults.torque-pulse]\ntorque = 5\n", "faults.torque-pulse = {'torque': 5}; allowed keys:"),
        ("[faults.meteor]\n", "unknown fault 'meteor'"),
        ("payload_kg = [0, \n", "is not valid TOML"),
    ],
)
def test_bad_grid_file(text, message, tmp_path, capsys):
    grid = tmp_path / "grid.toml"
    grid.write_text(text)
    rc = main(["robustness", "--grid", str(grid), "--controllers", "ctc-pd", "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err
    assert rc == 2 and message in err and err.count("\n") == 1, err


def test_grid_file_and_options(tmp_path):
    from argparse import Namespace

    from irp6_mj.cli.robustness import spec_from_args

    grid = tmp_path / "grid.toml"
    grid.write_text("payload_kg = [0, 2]\nfriction_scale = [0.5]\nseeds = 3\nfaults = {}\n")
    args = Namespace(quick=False, grid=str(grid), payload=None, friction="0.8,1.2", mass_spread=None, seeds=None,
                     seed=None, pulse=None, noise=None, no_faults=False, controllers="ctc-pd", params="paper",
                     params_file=None, set=["ctc-pd.kp=[1,2,3,4,5,6]"], scenario="limits")  # fmt: skip
    spec = spec_from_args(args)
    assert spec.payload_kg == (0.0, 2.0) and spec.friction_scale == (0.8, 1.2) and spec.seeds == 3
    assert spec.faults == {} and spec.scenario == "limits" and spec.params_name == "paper+overrides"
    np.testing.assert_array_equal(spec.params.ctc_pd.kp, [1, 2, 3, 4, 5, 6])


def test_bad_parameter_file(tmp_path, capsys):
    params = tmp_path / "p.toml"
    params.write_text("[mpc]\nNp = 0\n")
    rc = main(["robustness", "--quick", "--params-file", str(params), "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err
    assert rc == 2 and "mpc.Np must be an integer in [1, 400], got 0" in err and err.count("\n") == 1, err
    assert not (tmp_path / "o").exists()


def test_a_robot_table_is_refused_not_ignored(tmp_path, capsys):
    """The study runs the IRp-6 (no --robot): a parameter file with a [robot] table, which
    ``irp6 run`` refuses, is refused here too in one line before any run, not ignored; its
    --help says the file takes no [robot] table."""
    params = tmp_path / "p.toml"
    params.write_text("[robot]\ntorque_limit = [320, 320, 176, 176, 110, 40]\n")
    rc = main(["robustness", "--quick", "--params-file", str(params), "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err
    assert rc == 2 and "this command runs the IRp-6 only, which takes no [robot] table" in err, err
    assert err.count("\n") == 1 and "--robot" not in err
    assert not (tmp_path / "o").exists()
    with pytest.raises(SystemExit):
        main(["robustness", "--help"])
    assert "no [robot] table" in " ".join(capsys.readouterr().out.split())


def test_out_is_a_file(tmp_path, capsys):
    f = tmp_path / "file"
    f.write_text("x")
    assert main(["robustness", "--quick", "--controllers", "ctc-pd", "--out", str(f)]) == 2
    assert "is a file" in capsys.readouterr().err


def test_plant_model_error_is_irp6_error(tmp_path):
    from irp6_mj.model.plant import perturbed_spec

    with pytest.raises(ModelError, match="not found"):
        perturbed_spec(PlantPerturbation(), tmp_path / "missing.xml")


# ---------------------------------------------------------------- Ray
def test_missing_ray_is_a_one_line_error(tmp_path, capsys, monkeypatch):
    monkeypatch.setitem(sys.modules, "ray", None)  # import ray -> ImportError
    with pytest.raises(BackendError, match=r'pip install -e "\.\[ray\]"'):
        execute([], backend="ray")
    rc = main(["robustness", "--quick", "--controllers", "ctc-pd", "--backend", "ray", "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err
    assert rc == 2 and err.count("\n") == 1 and 'pip install -e ".[ray]"' in err
    assert not (tmp_path / "o").exists()


@pytest.fixture(scope="module")
def local_ray():
    ray = pytest.importorskip("ray", reason="ray is not installed (optional extra: pip install -e '.[ray]')")
    if not ray.is_initialized():
        ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    yield ray
    ray.shutdown()


def test_ray_gives_the_same_numbers_as_the_local_pool(local_ray):
    from irp6_mj.control.sets import parameter_set

    params = parameter_set("paper")
    spec = _tiny_spec(controllers=("ctc-pd", "mpc"), payload_kg=(0.0, 5.0), friction_scale=(0.5,),
                      mass_spread=(0.2,), seeds=1, params=params)  # fmt: skip
    on_ray = run_study(spec, backend="ray")
    pooled = run_study(spec, backend="local", workers=2)
    assert on_ray.backend == "ray"
    assert strip_timing(on_ray.to_json()) == strip_timing(pooled.to_json())
    assert len(on_ray.runs) == 2 * 4


def test_irp6_cli_integration(tmp_path, capsys):
    """``irp6 robustness`` is this command."""
    import argparse

    from irp6_mj import cli

    sub = next(a for a in cli.build_parser()._actions if isinstance(a, argparse._SubParsersAction))
    assert "robustness" in sub.choices
    assert cli.main(["robustness", "--quick", "--seeds", "-1", "--out", str(tmp_path / "o")]) == 2
    assert "seeds = -1 is outside" in capsys.readouterr().err
    out = tmp_path / "ok"
    args = ["robustness", "--quick", "--controllers", "ctc-pd", "--no-faults", "--workers", "1", "--out", str(out)]
    assert cli.main(args) == 0
    assert _strict_load(out / "robustness.json")["study"]["controllers"] == ["ctc-pd"]


def test_progress_without_a_terminal_is_a_line_per_tenth(capsys):
    from irp6_mj.studies.robustness.backends import LineProgress

    bar = LineProgress(20, "study")
    for _ in range(20):
        bar.update()
    lines = capsys.readouterr().err.splitlines()
    assert lines == [f"study: {k}/20 runs" for k in range(2, 21, 2)]

"""The command line: outputs of run and compare, and one-line errors with exit status 2."""

from __future__ import annotations

import contextlib
import os
import re
import subprocess
import sys

import numpy as np
import pytest
from conftest import load_json_strict

from irp6_mj.cli import main


def _run_cli(args, capsys):
    code = main(args)
    captured = capsys.readouterr()
    return code, captured.out, captured.err


def test_run_warns_in_one_line_when_most_steps_find_no_plan(tmp_path, capsys):
    """``mpc.soft_limits = "hard"`` from the paper's start (joint 4 outside Table 1): every
    step's hard QP is infeasible, so ``irp6 run`` says so on stderr, with the count and the
    reason, and still writes the run; the default soft limits give no such line."""
    args = ["run", "--controller", "mpc", "--scenario", "paper", "--duration", "0.1"]
    code, _, err = _run_cli([*args, "--set", "mpc.soft_limits=hard", "--out", str(tmp_path / "hard")], capsys)
    assert code == 0 and err.count("\n") == 1 and "warning" in err and "no plan at 10 of 10 control steps" in err
    assert "hard output limits" in err and (tmp_path / "hard" / "metrics.json").exists()
    code, _, err = _run_cli([*args, "--out", str(tmp_path / "soft")], capsys)
    assert code == 0 and "warning" not in err


def test_run_writes_metrics_and_log(tmp_path, capsys):
    code, out, _ = _run_cli(["run", "--controller", "mpc", "--scenario", "limits", "--out", str(tmp_path)], capsys)
    assert code == 0 and "mpc" in out
    m = load_json_strict(tmp_path / "metrics.json")
    assert m["controller"] == "mpc" and m["scenario"] == "limits" and m["status"] == "ok"
    log = np.load(tmp_path / "log.npz")
    assert log["q"].shape == (len(log["t"]), 6)
    assert not [p for p in tmp_path.iterdir() if ".tmp" in p.name]


def test_compare_writes_a_list_of_metrics(tmp_path, capsys):
    code, out, _ = _run_cli(["compare", "--scenario", "limits", "--out", str(tmp_path), "--params", "tuned"], capsys)
    assert code == 0
    rows = load_json_strict(tmp_path / "compare.json")
    assert [r["controller"] for r in rows] == ["ctc-pd", "computed-torque", "mpc", "hybrid"]
    assert all(r["params"] == "tuned" for r in rows)
    assert "hybrid" in out


def test_overrides_from_file_and_set(tmp_path, capsys):
    f = tmp_path / "p.toml"
    f.write_text("Ts = 0.005\n[mpc]\nNp = 20\nNu = 4\n")
    code, _, _ = _run_cli(["run", "--controller", "mpc", "--scenario", "limits", "--out", str(tmp_path / "o"),
                           "--params-file", str(f), "--set", "mpc.T_ref=0.5"], capsys)  # fmt: skip
    assert code == 0
    m = load_json_strict(tmp_path / "o" / "metrics.json")
    assert m["params"] == "paper+overrides"
    assert m["duration_s"] == pytest.approx(4.0)


def test_linearisation_on_every_run_command(tmp_path, capsys):
    """--set mpc.linearisation / hybrid.mpc.linearisation reach run, compare and render."""
    short = ["--duration", "0.3"]  # 30 steps into the move: the linearisations differ there already
    code, _, _ = _run_cli(["run", "--controller", "mpc", "--scenario", "limits", "--out", str(tmp_path / "r"),
                           "--set", "mpc.linearisation=predicted", *short], capsys)  # fmt: skip
    assert code == 0
    predicted = load_json_strict(tmp_path / "r" / "metrics.json")
    _run_cli(["run", "--controller", "mpc", "--scenario", "limits", "--out", str(tmp_path / "i"), *short], capsys)
    initial = load_json_strict(tmp_path / "i" / "metrics.json")
    assert predicted["qp_fallbacks"] == 0 and predicted["rms_error_rad"] != initial["rms_error_rad"]
    # The run can be repeated from its own output: the parameters it ran with are recorded.
    assert predicted["controller_params"]["linearisation"] == "predicted"
    assert initial["controller_params"]["linearisation"] == "initial" and initial["controller_params"]["Ts"] == 0.01
    code, _, _ = _run_cli(["compare", "--scenario", "limits", "--out", str(tmp_path / "c"), "--set",
                           "hybrid.mpc.linearisation=current", *short], capsys)  # fmt: skip
    assert code == 0
    code, out, _ = _run_cli(["render", "--controller", "hybrid", "--scenario", "limits", "--out",
                             str(tmp_path / "v.mp4"), "--width", "96", "--height", "64", "--fps", "5", "--set",
                             "hybrid.mpc.linearisation=predicted", *short], capsys)  # fmt: skip
    assert code == 0 and (tmp_path / "v.mp4").stat().st_size > 0


BAD = [
    (["run", "--controller", "mpc", "--set", "mpc.linearisation=every"], "mpc.linearisation must be one of"),
    (["view", "--controller", "mpc", "--set", "mpc.soft_limits=soft"], "mpc.soft_limits must be one of"),
    (["run", "--controller", "ctc-pd", "--set", "ctc-pd.kp=[1, 2, 3]"], "ctc-pd.kp must have 6 entries"),
    (["run", "--controller", "mpc", "--set", "mpc.psi=[1, 1, 1, 1, 1, 0]"], "mpc.psi must be > 0"),
    (["run", "--controller", "mpc", "--set", "mpc.lam=[-1, 0, 0, 0, 0, 0]"], "mpc.lam must be >= 0"),
    (["run", "--controller", "mpc", "--set", "mpc.Nu=50"], "mpc.Nu must be <= mpc.Np"),
    (["run", "--controller", "mpc", "--set", "mpc.Np=0"], "mpc.Np must be an integer in [1, 400]"),
    (["run", "--controller", "mpc", "--set", "Ts=0.05"], "Ts = 0.05 is outside the allowed range [0.001, 0.02] s"),
    (["run", "--controller", "mpc", "--set", "Ts=0.0005"], "Ts = 0.0005 is outside the allowed range [0.001, 0.02] s"),
    (["run", "--controller", "hybrid", "--set", "hybrid.gains.kv=[1, 2]"], "hybrid.gains.kv must have 3 entries"),
    (["run", "--controller", "mpc", "--set", "mpc.nope=1"], "unknown parameter 'mpc.nope'"),
    (["run", "--controller", "nope"], "invalid choice: 'nope'"),
    (
        ["run", "--controller", "mpc", "--scenario", "nope"],
        "unknown scenario 'nope'; expected one of ['limits', 'paper']",
    ),
    (["run", "--controller", "mpc", "--params", "nope"], "invalid choice: 'nope'"),
    (["check-dynamics", "--samples", "0"], "samples must be an integer in 1 .. 10000, got 0"),
    (["check-dynamics", "--samples", "10001"], "samples must be an integer in 1 .. 10000, got 10001"),
    (["check-dynamics", "--seed", "-1"], "seed must be an integer >= 0, got -1"),
    (["check-dynamics", "--model", "/nonexistent.xml"], "not found; expected an MJCF file"),
    (
        ["compare", "--video-dir", "/tmp/irp6-test-never-written"],
        "--video-dir '/tmp/irp6-test-never-written' goes with --video",
    ),
]


@pytest.mark.parametrize(("args", "message"), BAD)
def test_bad_input_one_line_exit_2(args, message, tmp_path, capsys):
    if args[0] == "run":
        args = [*args, "--out", str(tmp_path / "out")]
    with pytest.raises(SystemExit) if "invalid choice" in message else contextlib.nullcontext():
        code, _, err = _run_cli(args, capsys)
        assert code == 2
        assert message in err and err.count("\n") == 1, err
    if "invalid choice" in message:
        err = capsys.readouterr().err
        assert message in err and err.count("\n") == 1, err
    assert not (tmp_path / "out").exists(), "a failed run writes nothing"


def test_check_dynamics_refuses_a_model_that_is_not_the_irp6(tmp_path, capsys):
    """``check-dynamics --model`` compares with the IRp-6's own Newton-Euler, so another
    six-hinge, six-motor arm (here the IRp-6's MJCF with its links renamed) is refused in
    one line, pointing at --robot, before any state is drawn; the IRp-6's model itself is
    accepted."""
    from irp6_mj.model.mjcf import ROBOT_XML

    xml = ROBOT_XML.read_text()
    renamed = re.sub(r'<body name="link(\d)"', r'<body name="segment\1"', xml)
    assert renamed.count('<body name="segment') == 6
    path = tmp_path / "six_hinges.xml"
    path.write_text(renamed)
    code, out, err = _run_cli(["check-dynamics", "--samples", "2", "--model", str(path)], capsys)
    assert code == 2 and out == "" and err.count("\n") == 1, err
    assert "is not the IRp-6" in err and "--robot" in err
    code, out, _ = _run_cli(["check-dynamics", "--samples", "2"], capsys)
    assert code == 0 and "agree to 1e-09" in out


@pytest.mark.parametrize("command", [["run", "--controller", "ctc-pd"], ["robustness"], ["bench"]])
def test_an_unknown_option_is_named_by_its_sub_command(command, capsys):
    """An option the sub-command does not take: one line from that sub-command
    ("irp6 run: error: ..."), exit 2, as every other bad input of it."""
    with pytest.raises(SystemExit) as exc:
        main([*command, "--no-such-option", "3"])
    command = command[0]
    err = capsys.readouterr().err
    assert exc.value.code == 2 and err == f"irp6 {command}: error: unrecognized arguments: --no-such-option 3\n"


def test_an_unknown_option_before_the_sub_command_is_the_main_parsers(capsys):
    """``irp6 --bogus run ... --other``: --bogus sits in irp6's own part of the line, so irp6
    names it, and it alone (exit 2, one line), not the sub-command."""
    with pytest.raises(SystemExit) as exc:
        main(["--bogus", "run", "--controller", "ctc-pd", "--other"])
    assert exc.value.code == 2 and capsys.readouterr().err == "irp6: error: unrecognized arguments: --bogus\n"


def test_check_dynamics_checks_its_sampling_before_any_model_is_read(tmp_path, capsys):
    """A bad --seed with --robot naming a file that does not exist: the seed is the one
    line (exit 2), so nothing was read or converted before the sampling was checked."""
    code, out, err = _run_cli(["check-dynamics", "--robot", str(tmp_path / "missing.xml"), "--seed", "-1"], capsys)
    assert code == 2 and out == "" and err == "irp6 check-dynamics: error: seed must be an integer >= 0, got -1\n"


def test_malformed_parameter_file(tmp_path, capsys):
    f = tmp_path / "bad.toml"
    f.write_text("[mpc\nNp = ")
    code, _, err = _run_cli(
        ["run", "--controller", "mpc", "--out", str(tmp_path / "o"), "--params-file", str(f)], capsys
    )
    assert code == 2 and "is not valid TOML" in err and err.count("\n") == 1
    code, _, err = _run_cli(["run", "--controller", "mpc", "--out", str(tmp_path / "o"),
                             "--params-file", str(tmp_path / "absent.toml")], capsys)  # fmt: skip
    assert code == 2 and "not found; expected a TOML file" in err


def test_console_script_exit_status_and_no_traceback(tmp_path):
    proc = subprocess.run([sys.executable, "-m", "irp6_mj.cli", "run", "--controller", "mpc", "--set", "mpc.Np=0",
                           "--out", str(tmp_path)], capture_output=True, text=True)  # fmt: skip
    assert proc.returncode == 2
    assert "Traceback" not in proc.stderr and proc.stderr.strip().count("\n") == 0


def test_leaderboard_console_script_bad_input_exit_2_nothing_written(tmp_path):
    """``irp6 leaderboard`` as a process: one line on stderr, exit 2, no traceback, no output folder."""
    out = tmp_path / "lb"
    for bad in (["--workers", "-1"], ["--scenario", "nope"]):
        proc = subprocess.run([sys.executable, "-m", "irp6_mj.cli", "leaderboard", "--quick", *bad, "--out", str(out)],
                              capture_output=True, text=True)  # fmt: skip
        assert proc.returncode == 2, proc.stderr
        assert "Traceback" not in proc.stderr and proc.stderr.strip().count("\n") == 0
        assert not out.exists()


# ---------------------------------------------------------------- files, divergence, provenance
@pytest.mark.parametrize(
    ("make", "args", "message"),
    [("file", ["run", "--controller", "ctc-pd", "--out", "{f}"], "is a file; expected a folder"),
     ("file", ["run", "--controller", "ctc-pd", "--out", "{f}/sub"], "is a file, so no folder can be made below it"),
     ("file", ["render", "--controller", "ctc-pd", "--out", "{f}/v.mp4"], "its folder"),
     ("file", ["compare", "--out", "{f}"], "is a file; expected a folder"),
     ("dir", ["render", "--controller", "ctc-pd", "--out", "{d}"], "is a folder; expected a file name"),
     ("dir", ["run", "--controller", "ctc-pd", "--params-file", "{d}", "--out", "{o}"], "is a directory"),
     ("bytes", ["run", "--controller", "ctc-pd", "--params-file", "{b}", "--out", "{o}"], "not UTF-8 text"),
     ("none", ["run", "--controller", "ctc-pd", "--duration", "0", "--out", "{o}"], "--duration 0.0 is outside [0.05, 600] s"),
     ("none", ["compare", "--video", "--width", "15", "--out", "{o}", "--video-dir", "{o}/v"], "width must be"),
     ("none", ["render", "--controller", "ctc-pd", "--height", "20000", "--out", "{o}/v.mp4"], "in [64, 4096]"),
     ("file", ["report", "--out", "{f}/R"], "is a file, so no folder can be made below it"),
     ("file", ["beyond", "--quick", "--out", "{f}"], "is a file; expected a folder"),
     ("file", ["tune", "--out", "{f}/t.json"], "its folder"),
     ("file", ["bench", "--quick", "--json", "{f}/b.json"], "its folder"),
     ("dir", ["check-dynamics", "--model", "{d}"], "is a directory; expected an MJCF file"),
     ("dir", ["robustness", "--quick", "--grid", "{d}", "--out", "{o}"], "grid file"),
     ("none", ["run", "--controller", "ctc-pd", "--set", "nope.kp=1", "--out", "{o}"], "'ctc-pd', 'hybrid'"),
     ("fifo", ["run", "--controller", "ctc-pd", "--out", "{p}"], "is a FIFO; expected a folder"),
     ("fifo", ["robustness", "--quick", "--out", "{p}"], "is a FIFO; expected a folder")],
)  # fmt: skip
def test_output_and_file_errors_are_one_line_before_any_run(make, args, message, tmp_path, capsys):
    f, d, b, o = tmp_path / "afile", tmp_path / "adir.mp4", tmp_path / "bytes.toml", tmp_path / "out"
    p = tmp_path / "apipe"
    f.write_text("x")
    (tmp_path / "adir.mp4").mkdir()
    b.write_bytes(bytes(range(128, 256)))
    os.mkfifo(p)
    args = [a.format(f=f, d=d, b=b, o=o, p=p) for a in args]
    code, out, err = _run_cli(args, capsys)
    assert code == 2 and message in err and len(err.strip().splitlines()) == 1, err
    assert not o.exists()  # nothing of its own written
    assert out == ""  # refused before any simulation printed its table


def test_diverged_run_exits_3_with_its_metrics(tmp_path, capsys):
    code, _, err = _run_cli(["run", "--controller", "ctc-pd", "--set", "ctc-pd.kp=1e308", "--out", str(tmp_path)],
                            capsys)  # fmt: skip
    assert code == 3
    (line,) = err.strip().splitlines()
    assert "diverged" in line and "non-finite torque" in line and "metrics cover t = 0 to" in line
    m = load_json_strict(tmp_path / "metrics.json")
    assert m["status"] == "diverged" and 0 < m["duration_s"] < 6.0 and m["diverged_reason"] in line


def test_params_toml_repeats_the_run_exactly(tmp_path, capsys):
    first = ["run", "--controller", "mpc", "--scenario", "limits", "--duration", "0.8", "--set", "mpc.T_ref=0.2",
             "--set", "Ts=0.005", "--out", str(tmp_path / "a")]  # fmt: skip
    assert _run_cli(first, capsys)[0] == 0
    again = ["run", "--controller", "mpc", "--scenario", "limits", "--duration", "0.8", "--params", "tuned",
             "--params-file", str(tmp_path / "a" / "params.toml"), "--out", str(tmp_path / "b")]  # fmt: skip
    assert _run_cli(again, capsys)[0] == 0
    a, b = (load_json_strict(tmp_path / x / "metrics.json") for x in ("a", "b"))
    timing = {"wall_time_s", "controller_time_us", "controller_time_total_s", "params"}
    assert {k for k in a if a[k] != b[k]} <= timing
    assert a["rms_error_rad"] == b["rms_error_rad"] and a["controller_params"]["Ts"] == 0.005
    assert a["scenario_definition"]["duration_s"] == 0.8 and a["scenario_definition"]["name"] == "limits"
    assert {"irp6_mj", "mujoco", "numpy", "daqp", "osqp", "python"} <= set(a["versions"])
    np.testing.assert_array_equal(np.load(tmp_path / "a" / "log.npz")["q"], np.load(tmp_path / "b" / "log.npz")["q"])


def test_help_says_what_each_scenario_is(capsys):
    from irp6_mj.simulation.scenarios import SCENARIOS

    for command in ("run", "compare", "render"):
        with pytest.raises(SystemExit):
            main([command, "--help"])
        text = " ".join(capsys.readouterr().out.split())
        for sc in SCENARIOS.values():
            assert f"{sc.name}: " in text and f"{sc.duration:g} s simulated" in text
        assert "--duration" in text


def test_a_pseudo_file_system_is_refused_before_any_work(tmp_path, capsys):
    """/proc accepts no new files: refused by the output checks, in one line naming the
    requested path (not a temporary name), exit 2, before the run."""
    code, out, err = _run_cli(["render", "--controller", "ctc-pd", "--duration", "0.05", "--out", "/proc/x.mp4"],
                              capsys)  # fmt: skip
    assert code == 2 and "'/proc/x.mp4'" in err and "under /proc" in err and ".tmp" not in err and out == "", err


def test_every_help_page_prints(capsys):
    """``irp6 --help`` and every command's ``--help`` print and exit 0 (argparse formats help
    strings with %: a stray one, such as "95 % intervals", breaks the page)."""
    with pytest.raises(SystemExit):
        main(["--help"])
    usage = " ".join(capsys.readouterr().out.split())
    commands = usage[usage.index("{") + 1 : usage.index("}")].split(",")  # usage: irp6 [-h] ... {run,compare,...}
    assert "leaderboard" in commands and "run" in commands
    for argv in [["--help"], *([name, "--help"] for name in commands)]:
        with pytest.raises(SystemExit) as stop:
            main(argv)
        assert stop.value.code == 0, argv
        assert "usage: irp6" in capsys.readouterr().out, argv

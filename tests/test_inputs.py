"""Careless input to every command: refused in one line, exit status 2, before any work
(nothing printed on stdout, no output folder made), by the rules of irp6_mj.validation,
irp6_mj.io and irp6_mj.cli.outputs."""

from __future__ import annotations

import os

import pytest

from irp6_mj.cli import main
from irp6_mj.control.overrides import with_overrides
from irp6_mj.control.sets import parameter_set
from irp6_mj.errors import ParameterError
from irp6_mj.io import MAX_INPUT_BYTES, read_toml
from irp6_mj.validation import WEIGHT_MAX

RUN = ["run", "--controller", "ctc-pd", "--duration", "0.1"]

CASES = [
    ([*RUN, "--set", 'Ts="0.01"'], "Ts must be a number in [0.001, 0.02] s, got '0.01'"),
    ([*RUN, "--set", "Ts=true"], "Ts must be a number in [0.001, 0.02] s, got True"),
    ([*RUN, "--set", 'ctc-pd.kp="1300"'], "ctc-pd.kp must be a number or a list of 6 numbers, got '1300'"),
    ([*RUN, "--set", "ctc-pd.kv=[true,1,1,1,1,1]"], "ctc-pd.kv must be a number or a list of 6 numbers"),
    ([*RUN, "--set", 'mpc.T_ref="1.0"'], "mpc.T_ref must be a finite number >= 0, got '1.0'"),
    ([*RUN, "--set", "mpc.psi=[1e50,600,700,1000,1000,2000]"], "mpc.psi must be <= 1e+12 in every entry (larger"),
    ([*RUN, "--set", "mpc.lam=nan"], "mpc.lam must be finite"),
    ([*RUN, "--set", "ctc-pd.kp=-inf"], "ctc-pd.kp must be finite"),
    ([*RUN, "--set", "hybrid.gains=5"], "hybrid.gains is a table of ['kp', 'kv']"),
    ([*RUN, "--set", "mpc.Np.x=1"], "'mpc.Np' is a value, not a table"),
    ([*RUN, "--set", "mpc.=5"], "the key 'mpc.' has an empty part; expected dotted names such as mpc.Np=20"),
    ([*RUN, "--set", 'joints=["a","b"]'], "joints = ['a', 'b'] in the parameters; the robot 'irp6' has joints"),
    ([*RUN, "--set", ".Np=5"], "the key '.Np' has an empty part"),
    ([*RUN, "--set", "mpc.psi=[[1]]"], "mpc.psi must be a number or a flat list of numbers"),
    (["run", "--controller", "ctc-pd", "--duration", "1e-9"], "--duration 1e-09 is outside [0.05, 600] s (at least 5"),
    (["run", "--controller", "ctc-pd", "--duration", "nan"], "--duration nan is outside"),
    (["run", "--controller", "ctc-pd", "--duration", "-1"], "--duration -1.0 is outside"),
    (
        ["run", "--controller", "ctc-pd", "--duration", "0.05", "--set", "Ts=0.02"],
        "--duration 0.05 is outside [0.1, 600]",
    ),
    (["compare", "--video", "--width", "1366"], "--width 1366 makes the side-by-side compare.mp4 3 x 1366 = 4098 px"),
    (["compare", "--video", "--width", "-2"], "--width -2 --height 360: width must be an even number"),
    (["compare", "--video", "--height", "100000"], "height must be an even number of pixels in [64, 4096]"),
    (["robustness", "--quick", "--workers", "100000"], "workers = 100000 is more than this machine's"),
    (["robustness", "--quick", "--workers", "99"], "workers = 99 is more than this machine's"),  # as the leaderboard's
    (
        ["robustness", "--quick", "--backend", "ray", "--address", "auto", "--workers", "100000"],
        "workers = 100000 is outside the allowed range",
    ),  # a cluster's own CPUs: only the cap
    ([*RUN, "--out", "/"], "--out '/' is the file system's root"),
    ([*RUN, "--out", ""], "--out is empty"),
    ([*RUN, "--out", "/proc/irp6"], "is under /proc, a pseudo file system"),
    ([*RUN, "--out", "/dev/irp6"], "is under /dev, a pseudo file system"),
    (["compare", "--out", "/sys/x"], "is under /sys"),
    (["beyond", "--quick", "--out", "/"], "the file system's root"),
    (["tune", "--out", "/dev/null"], "must name a .json file"),
    (["report", "--out", "/proc/x"], "is under /proc"),
    (["robustness", "--quick", "--seeds", "100000"], "seeds = 100000 is outside the allowed range"),
    (["check-dynamics", "--model", "/dev/zero"], "--model '/dev/zero' is not a regular file"),
    (["render", "--controller", "ctc-pd", "--duration", "0.01", "--out", "v.mp4"], "--duration 0.01 is outside"),
]


@pytest.mark.parametrize(("args", "message"), CASES)
def test_bad_input_is_one_line_exit_2_before_any_work(args, message, tmp_path, capsys, monkeypatch):
    """Each careless input gets one line naming what was typed and what is expected, exit 2,
    and no simulation (stdout empty) and no output (the default folder is not made)."""
    monkeypatch.chdir(tmp_path)  # the default output folders would appear here
    code = main(args)
    out, err = capsys.readouterr()
    assert code == 2, err
    assert message in err and len(err.strip().splitlines()) == 1, err
    assert out == "" and not (tmp_path / "runs").exists()


def test_an_output_path_through_a_symlink_loop_is_refused(tmp_path, capsys):
    """``--out`` through a symlink loop: one line, exit 2, nothing written."""
    (tmp_path / "loop").symlink_to(tmp_path / "loop")
    code = main([*RUN, "--out", str(tmp_path / "loop" / "out")])
    err = capsys.readouterr().err
    assert code == 2 and "cannot be resolved" in err and len(err.strip().splitlines()) == 1, err


def test_parameter_file_must_be_a_small_regular_file(tmp_path):
    """A FIFO is refused without opening it (no hang), a device without reading it (no
    memory blow-up), a file over the size limit without reading it, a symlink loop and a
    binary file in one line each."""
    fifo = tmp_path / "p.toml"
    os.mkfifo(fifo)
    big = tmp_path / "big.toml"
    with open(big, "wb") as fh:
        fh.truncate(MAX_INPUT_BYTES + 1)
    loop = tmp_path / "loop.toml"
    loop.symlink_to(loop)
    nul = tmp_path / "nul.toml"
    nul.write_bytes(b"Ts = 0.01\n\x00\x00")
    for path, why in ((fifo, "not a regular file"), ("/dev/zero", "not a regular file"), (big, "bytes; expected a TOML"),
                      (loop, "cannot be read"), (nul, "NUL bytes")):  # fmt: skip
        with pytest.raises(ParameterError, match="parameter file") as exc:
            read_toml(path, "parameter file")
        assert why in str(exc.value)


def test_a_regular_small_file_still_reads():
    """The rules refuse only what they name: a parameter file written by a run reads back."""
    import tempfile

    from irp6_mj.control.overrides import to_toml

    with tempfile.NamedTemporaryFile("w", suffix=".toml", delete=False) as fh:
        fh.write(to_toml(parameter_set("paper")))
    try:
        back = with_overrides(parameter_set("tuned"), read_toml(fh.name, "parameter file"))
        assert to_toml(back) == to_toml(parameter_set("paper"))
    finally:
        os.unlink(fh.name)


def test_a_byte_order_mark_before_the_toml_is_read_past(tmp_path):
    """A parameter file saved with a UTF-8 byte-order mark (as some Windows editors do)
    reads as the same file without it; a BOM in the middle is still not TOML."""
    text = "[mpc]\nNp = 20\n"
    (tmp_path / "bom.toml").write_bytes(b"\xef\xbb\xbf" + text.encode())
    assert read_toml(tmp_path / "bom.toml", "parameter file") == {"mpc": {"Np": 20}}
    (tmp_path / "mid.toml").write_bytes(text.encode() + b"\xef\xbb\xbf")
    with pytest.raises(ParameterError, match="not valid TOML"):
        read_toml(tmp_path / "mid.toml", "parameter file")


def test_weights_up_to_the_bound_are_accepted():
    """The weight bound is the solver's, not a tuning: WEIGHT_MAX itself is allowed."""
    p = with_overrides(parameter_set("paper"), {"mpc.psi": [WEIGHT_MAX] * 6, "mpc.lam": WEIGHT_MAX})
    assert p.mpc.psi.max() == WEIGHT_MAX

"""``irp6 render --robot`` and ``irp6 view --robot``: the video of another arm's run, and the
arm, its parameters and scenario checked (one line, exit 2) before the display or any run."""

from __future__ import annotations

import sys

import imageio.v3 as iio
import pytest
from arms import seven_joint_xml, write
from test_arm_visual import THREE_JOINT_XML

from irp6_mj.cli import main


@pytest.fixture
def arm_file(tmp_path):
    return write(tmp_path, "three.xml", THREE_JOINT_XML)


def _cli(argv, capsys):
    try:
        rc = main(argv)
    except SystemExit as exc:  # argparse's own errors
        rc = exc.code
    cap = capsys.readouterr()
    return rc, cap.out, cap.err


def test_render_a_three_joint_arm(arm_file, tmp_path, capsys):
    """``render --robot FILE`` runs the arm's reach and writes its video, fps x duration frames."""
    out = tmp_path / "v.mp4"
    rc, text, err = _cli(["render", "--controller", "computed-torque", "--robot", str(arm_file), "--duration", "0.4",
                          "--fps", "10", "--width", "96", "--height", "80", "--out", str(out)], capsys)  # fmt: skip
    assert rc == 0, err
    assert iio.imread(out).shape == (4, 80, 96, 3) and f"wrote {out}: 4 frames" in text


def _no_display(monkeypatch):
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    monkeypatch.setattr(sys, "platform", "linux")


@pytest.mark.parametrize(
    "argv, message",
    [
        (["render", "--controller", "mpc", "--robot", "{t}/missing.xml", "--out", "{t}/v.mp4"], "missing.xml"),
        (
            ["render", "--controller", "mpc", "--robot", "{arm}", "--scenario", "paper", "--out", "{t}/v.mp4"],
            "unknown scenario 'paper'",
        ),
        (
            ["render", "--controller", "mpc", "--robot", "{arm}", "--params", "tuned", "--out", "{t}/v.mp4"],
            "is a parameter set of the IRp-6",
        ),
        (
            ["render", "--controller", "mpc", "--robot", "{bare}", "--out", "{t}/v.mp4"],
            "has no visible geom on its moving links",
        ),
        (["compare", "--robot", "{bare}", "--video", "--out", "{t}/c"], "has no visible geom on its moving links"),
        (["view", "--robot", "{t}/missing.xml"], "missing.xml"),
        (["view", "--robot", "{arm}", "--scenario", "paper"], "unknown scenario 'paper'"),
        (["view", "--robot", "{arm}", "--set", "ctc-pd.kp=[1, 2]"], "ctc-pd.kp must have 3 entries"),
        (["view", "--robot", "{arm}"], "DISPLAY"),
    ],
)
def test_bad_arm_input_one_line_exit_2(argv, message, arm_file, tmp_path, tmp_path_factory, capsys, monkeypatch):
    """Bad input on another arm is one line, exit 2, nothing written; ``view`` checks the arm,
    its scenario and parameters before it looks for a display (the last case: all good,
    no display)."""
    _no_display(monkeypatch)
    bare = write(tmp_path_factory.mktemp("bare"), "seven.xml", seven_joint_xml())  # inertials only: nothing to film
    argv = [a.format(t=tmp_path, arm=arm_file, bare=bare) for a in argv]
    rc, _, err = _cli(argv, capsys)
    assert rc == 2 and err.count("\n") == 1 and message in err and "Traceback" not in err, err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["three.xml"]

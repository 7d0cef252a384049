"""Figures of runs: written atomically, valid PNGs of the expected layout."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from PIL import Image

from irp6_mj.errors import ParameterError
from irp6_mj.model.params import KEYFRAMES
from irp6_mj.simulation.runner import run
from irp6_mj.simulation.scenarios import Scenario
from irp6_mj.visual.plots import DPI, plot_compare, plot_run

SHORT = Scenario(
    name="short", q_start=KEYFRAMES["q_int"], q_goal=KEYFRAMES["q_g"], t_f=0.5, duration=0.5,
)  # fmt: skip
PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def logs():
    return {name: run(name, SHORT).log for name in ("ctc-pd", "computed-torque")}


def _check_png(path, min_bytes=20_000):
    data = path.read_bytes()
    assert data[:8] == PNG_MAGIC
    assert len(data) > min_bytes  # six rows of three panels with lines, not an empty canvas
    with Image.open(path) as im:
        im.verify()
    with Image.open(path) as im:
        assert im.size == (13 * DPI, 12 * DPI)
        arr = np.asarray(im.convert("RGB")).astype(int)
    assert arr.std() > 5
    return arr


def test_plot_run_writes_png(logs, tmp_path):
    path = tmp_path / "figs" / "ctc-pd.png"
    assert plot_run(logs["ctc-pd"], path, title="ctc-pd on short") == path
    arr = _check_png(path)
    # The Table 1 limits and eq. 5 torque limits are drawn in red.
    red = (arr[..., 0] > 180) & (arr[..., 1] < 90) & (arr[..., 2] < 90)
    assert red.mean() > 1e-3
    assert [p.name for p in path.parent.iterdir()] == ["ctc-pd.png"]  # no temporary left


def test_plot_compare_writes_png_over_an_old_file(logs, tmp_path):
    """plot_compare writes a valid PNG of the layout, replacing a file already there (the
    writer plot_run shares), with no temporary left."""
    path = tmp_path / "compare.png"
    path.write_bytes(b"old")
    plot_compare(logs, path)
    _check_png(path)
    assert [p.name for p in tmp_path.iterdir()] == ["compare.png"]


def test_bad_inputs_raise_and_write_nothing(logs, tmp_path):
    with pytest.raises(ParameterError, match="at least one log"):
        plot_compare({}, tmp_path / "x.png")
    log = logs["ctc-pd"]
    one = replace(log, t=log.t[:1], q=log.q[:1], q_d=log.q_d[:1], tau=log.tau[:1], tau_cmd=log.tau_cmd[:1])
    with pytest.raises(ParameterError, match="at least 2 samples"):
        plot_run(one, tmp_path / "x.png")
    with pytest.raises(ParameterError, match="at least 2 samples"):
        plot_compare({"a": log, "b": one}, tmp_path / "x.png")
    assert list(tmp_path.iterdir()) == []

"""The stepping notebook runs headless, top to bottom, without a cell error."""

from __future__ import annotations

import os
import sys
import time
from pathlib import Path

import pytest

nbformat = pytest.importorskip("nbformat")
nbclient = pytest.importorskip("nbclient")

NOTEBOOK = Path(__file__).resolve().parent.parent / "notebooks" / "irp6_stepping.ipynb"
CELL_TIMEOUT = 300
"""Longest a single cell may run [s]."""
SMALL = "FRAME_W, FRAME_H = 96, 72\nFPS = 8\nCHECK_SAMPLES = 8"
"""Run here after the notebook's settings cell: smaller frames, fewer video frames and
cross-check samples than a reader's run (the notebook's own values are for the eye)."""
TOTAL_BUDGET = 180.0
"""Longest the whole notebook may take [s] (it runs in well under a minute on 2 CPU cores)."""


def test_notebook_is_committed_without_outputs():
    nb = nbformat.read(NOTEBOOK, as_version=4)
    nbformat.validate(nb)
    code = [c for c in nb.cells if c.cell_type == "code"]
    assert code, "the notebook has code cells"
    assert all(not c.outputs and c.execution_count is None for c in code), "strip outputs before committing"
    assert nb.metadata.kernelspec.name == "python3"


@pytest.mark.slow  # seconds of runs; CI runs it, -m 'not slow' skips it
def test_notebook_executes_headless():
    nb = nbformat.read(NOTEBOOK, as_version=4)
    # A first cell, added only here, reports the kernel's interpreter: it must be this one
    # (the venv's), which ``kernel_name="python3"`` resolves to through ipykernel.
    nb.cells.insert(0, nbformat.v4.new_code_cell("import sys; print(sys.executable, sys.prefix)"))
    # ... and one after the notebook's settings shrinks what only costs time (frame size, frame
    # rate, cross-check samples): every cell still runs, every figure, frame and video still shows.
    first = next(i for i, c in enumerate(nb.cells) if c.cell_type == "code" and "FRAME_W" in c.source)
    nb.cells.insert(first + 1, nbformat.v4.new_code_cell(SMALL))
    client = nbclient.NotebookClient(
        nb,
        timeout=CELL_TIMEOUT,
        kernel_name="python3",
        allow_errors=False,  # any cell error raises CellExecutionError
        resources={"metadata": {"path": str(NOTEBOOK.parent)}},
    )
    t0 = time.perf_counter()
    client.execute()
    elapsed = time.perf_counter() - t0
    kernel_python, kernel_prefix = nb.cells[0].outputs[0].text.split()
    assert os.path.realpath(kernel_python) == os.path.realpath(sys.executable)
    assert os.path.realpath(kernel_prefix) == os.path.realpath(sys.prefix), "kernel runs in this environment"
    assert elapsed < TOTAL_BUDGET, f"notebook took {elapsed:.0f} s"

    errors = [o for c in nb.cells if c.cell_type == "code" for o in c.outputs if o.output_type == "error"]
    assert not errors
    mimes = [
        (mime, data)
        for c in nb.cells
        if c.cell_type == "code"
        for o in c.outputs
        if o.output_type in ("display_data", "execute_result")
        for mime, data in o.get("data", {}).items()
    ]
    assert sum(m == "image/png" for m, _ in mimes) >= 4, "matplotlib figures shown inline"
    html = "".join(d for m, d in mimes if m == "text/html")
    assert html.count("<img") >= 10, "frames shown with mediapy.show_images"
    assert "<video" in html, "the video shown with mediapy.show_video"
    text = "".join(o.get("text", "") for c in nb.cells if c.cell_type == "code" for o in c.outputs)
    assert "DISAGREE" not in text and "notebook ran in" in text

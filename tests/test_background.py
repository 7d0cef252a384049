"""Work in a second process (:func:`irp6_mj.cli.background.in_background`): its result and
its error come back, and leaving the block by an exception stops and reaps the child."""

from __future__ import annotations

import multiprocessing
import time

import pytest

from irp6_mj.cli.background import in_background


def test_the_childs_result_and_its_error_come_back():
    """``wait()`` returns what the function returned in the child, or raises what it raised."""
    with in_background(divmod, 7, 2) as wait:
        assert wait() == (3, 1)
    with pytest.raises(ZeroDivisionError), in_background(divmod, 1, 0) as wait:
        wait()
    assert multiprocessing.active_children() == []


def test_an_interrupt_in_the_block_stops_the_child_at_once():
    """Ctrl-C in the parent while the child works (a 60 s sleep): the block ends within
    seconds, the exception goes on, and no child process is left."""
    t0 = time.monotonic()
    with pytest.raises(KeyboardInterrupt), in_background(time.sleep, 60):
        time.sleep(0.2)
        raise KeyboardInterrupt
    assert time.monotonic() - t0 < 10 and multiprocessing.active_children() == []

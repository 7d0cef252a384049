"""irp6_mj.io: atomic writes and the signals held back while one makes its temporary file
(the reading of user TOML files is tests/test_inputs.py's)."""

from __future__ import annotations

import os
import signal
import tempfile

import pytest

from irp6_mj.io import signals_held, write_json


@pytest.fixture
def handlers():
    """Recording handlers on SIGINT and SIGTERM for the test (the previous ones restored)."""
    got: list[int] = []
    saved = {s: signal.signal(s, lambda signum, frame: got.append(signum)) for s in (signal.SIGINT, signal.SIGTERM)}
    yield got
    for s, h in saved.items():
        signal.signal(s, h)


def test_a_signal_in_the_block_reaches_its_handler_after_it_once(handlers):
    with signals_held():
        signal.raise_signal(signal.SIGTERM)
        signal.raise_signal(signal.SIGTERM)
        assert handlers == []  # held back while the block runs
    assert handlers == [signal.SIGTERM]  # delivered when it ends, once


def test_nested_blocks_deliver_at_the_outer_end_and_put_every_handler_back(handlers):
    before = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)}
    with signals_held():
        with signals_held():
            signal.raise_signal(signal.SIGINT)
        assert handlers == []  # the outer block still holds it
    assert handlers == [signal.SIGINT]
    assert {s: signal.getsignal(s) for s in before} == before


def test_the_handlers_are_back_after_the_block_raises(handlers):
    before = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)}
    with pytest.raises(ZeroDivisionError), signals_held():
        raise ZeroDivisionError
    assert {s: signal.getsignal(s) for s in before} == before and handlers == []


def test_each_noted_signal_reaches_its_handler_though_the_first_raises():
    """SIGINT's handler raises (Ctrl-C): SIGTERM's still runs, and the KeyboardInterrupt goes on."""
    got: list[int] = []
    saved = {signal.SIGINT: signal.signal(signal.SIGINT, signal.default_int_handler),
             signal.SIGTERM: signal.signal(signal.SIGTERM, lambda signum, frame: got.append(signum))}  # fmt: skip
    try:
        with pytest.raises(KeyboardInterrupt), signals_held():
            signal.raise_signal(signal.SIGINT)
            signal.raise_signal(signal.SIGTERM)
        assert got == [signal.SIGTERM]
        assert signal.getsignal(signal.SIGINT) is signal.default_int_handler
    finally:
        for s, h in saved.items():
            signal.signal(s, h)


def test_an_ignored_signal_stays_ignored(handlers):
    previous = signal.signal(signal.SIGTERM, signal.SIG_IGN)
    try:
        with signals_held():
            signal.raise_signal(signal.SIGTERM)
        assert signal.getsignal(signal.SIGTERM) is signal.SIG_IGN
    finally:
        signal.signal(signal.SIGTERM, previous)
    assert handlers == []


def test_ctrl_c_the_moment_an_atomic_write_makes_its_temporary_leaves_no_file(tmp_path, monkeypatch):
    """Ctrl-C arriving just after the temporary file exists, before its name is returned, is
    held back until the write can clean up: the KeyboardInterrupt comes, and no file (the
    temporary or the target) is left."""
    real = tempfile.mkstemp

    def mkstemp_then_ctrl_c(*args, **kwargs):
        made = real(*args, **kwargs)
        os.kill(os.getpid(), signal.SIGINT)  # the file exists; Ctrl-C now
        return made

    monkeypatch.setattr(tempfile, "mkstemp", mkstemp_then_ctrl_c)
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        with pytest.raises(KeyboardInterrupt):
            write_json(tmp_path / "out.json", {"a": 1})
    finally:
        signal.signal(signal.SIGINT, previous)
    assert list(tmp_path.iterdir()) == []


def test_set_handlers_puts_every_handler_in_place_though_a_pending_signal_raises(monkeypatch):
    """signal.signal first runs the handlers of pending signals: one raising (Ctrl-C) on the
    first install does not leave the other handlers out; the KeyboardInterrupt goes on
    after. A bad handler is an error at once, not retried."""
    from irp6_mj.io import set_handlers

    saved = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)}
    real, calls = signal.signal, []

    def pending_ctrl_c_first(signum, handler):
        calls.append(signum)
        if len(calls) == 1:
            raise KeyboardInterrupt  # what a pending Ctrl-C's handler does, before anything is changed
        return real(signum, handler)

    marks = {signal.SIGINT: lambda signum, frame: None, signal.SIGTERM: lambda signum, frame: None}
    monkeypatch.setattr(signal, "signal", pending_ctrl_c_first)
    try:
        with pytest.raises(KeyboardInterrupt):
            set_handlers(marks)
        assert {s: signal.getsignal(s) for s in marks} == marks  # both in place
        with pytest.raises(TypeError):
            set_handlers({signal.SIGTERM: "not a handler"})
    finally:
        monkeypatch.setattr(signal, "signal", real)
        set_handlers(saved)
    assert {s: signal.getsignal(s) for s in saved} == saved

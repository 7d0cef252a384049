"""Output folders (irp6_mj.cli.outputs): written whole or not at all, one command at a
time, never left half-written by Ctrl-C or SIGTERM, whenever it comes."""

from __future__ import annotations

import json
import multiprocessing
import os
import random
import signal

import pytest

from irp6_mj.cli import main
from irp6_mj.cli.outputs import MARKER, output_file, output_folder
from irp6_mj.cli.targets import CHECKOUT
from irp6_mj.errors import ParameterError


def _siblings(parent, keep):
    return sorted(p.name for p in parent.iterdir() if p.name != keep)


def test_a_failed_command_leaves_the_previous_folder_and_no_temporary_file(tmp_path):
    """An exception inside the block leaves the earlier output folder exactly as it was,
    and nothing else (no temporary folder, no lock) beside it."""
    out = tmp_path / "out"
    with output_folder(str(out)) as tmp:
        (tmp / "a.txt").write_text("first")
    with pytest.raises(RuntimeError), output_folder(str(out)) as tmp:
        (tmp / "a.txt").write_text("second")
        (tmp / "b.txt").write_text("second")
        raise RuntimeError
    assert sorted(p.name for p in out.iterdir()) == [MARKER, "a.txt"] and (out / "a.txt").read_text() == "first"
    assert _siblings(tmp_path, "out") == []


def test_success_replaces_the_whole_folder(tmp_path):
    """A finished command's folder holds its files only: nothing of the run before survives."""
    out = tmp_path / "out"
    with output_folder(str(out)) as tmp:
        (tmp / "old.txt").write_text("1")
    with output_folder(str(out)) as tmp:
        (tmp / "new.txt").write_text("2")
    assert sorted(p.name for p in out.iterdir()) == [MARKER, "new.txt"] and _siblings(tmp_path, "out") == []


def test_a_folder_irp6_did_not_write_is_refused(tmp_path):
    """A non-empty folder without the marker (a user's own folder) is never replaced."""
    (tmp_path / "mine.txt").write_text("keep")
    with pytest.raises(ParameterError, match="holds files irp6 did not write"), output_folder(str(tmp_path)):
        pass
    assert (tmp_path / "mine.txt").read_text() == "keep"


@pytest.mark.skipif(CHECKOUT is None, reason="the package does not run from a source checkout")
@pytest.mark.parametrize(
    ("args", "target"),
    [
        (["render", "--controller", "ctc-pd", "--duration", "0.1", "--out", "{}"], "videos/mpc.mp4"),
        (["bench", "--quick", "--no-render", "--json", "{}"], "docs/bench_reference.json"),
        (["bench", "--quick", "--no-render", "--json", "{tmp}/b.json", "--table", "{}"], "README.md"),
        (["check-dynamics", "--robot", "{}", "--samples", "2", "--write-model", "{}"], "models/irp6.xml"),
        (["tune", "--out", "{}"], "irp6_mj/control/tuned.json"),
    ],
)
def test_a_file_of_the_checkout_is_never_replaced(tmp_path, capsys, args, target):
    """An output file naming a file of the source checkout (the model, a committed video,
    the README, the bench reference) is refused before any work: exit 2, one line naming
    the file and where to write instead, the file unchanged and nothing written."""
    path = CHECKOUT / target
    before = path.read_bytes()
    argv = [a.format(str(path), tmp=tmp_path) for a in args]
    code = main(argv)
    captured = capsys.readouterr()
    assert code == 2 and captured.out == "", captured
    assert captured.err.count("\n") == 1 and f"would replace {target!r}, a file of the irp6-mj checkout" in captured.err
    assert path.read_bytes() == before and list(tmp_path.iterdir()) == []


def test_only_the_checkouts_tracked_files_are_protected(tmp_path, monkeypatch):
    """In a checkout (here a git repository of our own): a file git tracks is refused (also
    with GIT_DIR pointing elsewhere), an untracked one (an earlier --write-model into the
    checkout, a name with a glob character) and any file under runs/ are the user's to
    replace, a file under a hidden folder (.git, .venv) never; where git cannot tell (a
    broken .git file, no .git) every existing file there is protected."""
    import shutil
    import subprocess

    from irp6_mj.cli import targets

    if shutil.which("git") is None:
        pytest.skip("no git here")
    repo = tmp_path / "checkout"
    (repo / "models").mkdir(parents=True)
    (repo / "runs").mkdir()
    for name in ("models/arm.xml", "mine.xml", "runs/old.json"):
        (repo / name).write_text("x")
    subprocess.run(["git", "init", "-q", str(repo)], check=True)
    subprocess.run(["git", "-C", str(repo), "add", "models/arm.xml"], check=True)
    monkeypatch.setattr(targets, "CHECKOUT", repo.resolve())
    with pytest.raises(ParameterError, match="would replace 'models/arm.xml', a file of the irp6-mj checkout"):
        targets.check_not_checkout_file(str(repo / "models" / "arm.xml"))
    targets.check_not_checkout_file(str(repo / "mine.xml"))
    targets.check_not_checkout_file(str(repo / "runs" / "old.json"))
    targets.check_not_checkout_file(str(repo / "models" / "new.xml"))  # no file there yet
    (repo / "*.xml").write_text("x")  # a name git would read as a pattern: untracked, so replaceable
    targets.check_not_checkout_file(str(repo / "*.xml"))
    (repo / ".venv").mkdir()
    (repo / ".venv" / "pyvenv.cfg").write_text("x")
    for hidden in (".git/HEAD", ".venv/pyvenv.cfg"):  # a hidden folder of the checkout: never
        with pytest.raises(ParameterError, match="a file of the irp6-mj checkout"):
            targets.check_not_checkout_file(str(repo / hidden))
    monkeypatch.setenv("GIT_DIR", str(tmp_path / "elsewhere"))  # git's environment is not the checkout's
    with pytest.raises(ParameterError, match="would replace 'models/arm.xml'"):
        targets.check_not_checkout_file(str(repo / "models" / "arm.xml"))
    shutil.rmtree(repo / ".git")
    (repo / ".git").write_text("gitdir: /nonexistent/worktree\n")  # git cannot tell: protected
    with pytest.raises(ParameterError, match="would replace 'mine.xml'"):
        targets.check_not_checkout_file(str(repo / "mine.xml"))
    (repo / ".git").unlink()  # no .git at all: protected too
    with pytest.raises(ParameterError, match="would replace 'mine.xml'"):
        targets.check_not_checkout_file(str(repo / "mine.xml"))
    targets.check_not_checkout_file(str(repo / "runs" / "old.json"))


def test_what_a_killed_command_left_is_removed_by_the_next_one(tmp_path):
    """SIGKILL runs no clean-up: a temporary folder (and a replaced one) of the output's
    name left beside it is removed by the next command that holds the output, folder or
    file; another name's are left alone."""
    for name in ("out", "v.mp4"):
        (tmp_path / f".{name}.irp6-tmp-dead1").mkdir()
        (tmp_path / f".{name}.irp6-tmp-dead1" / "compare.json").write_text("{}")
        (tmp_path / f".{name}.irp6-old-dead2").mkdir()
    (tmp_path / ".other.irp6-tmp-live").mkdir()
    with output_folder(str(tmp_path / "out")) as tmp:
        (tmp / "a.txt").write_text("1")
    with output_file(str(tmp_path / "v.mp4"), suffix=".mp4") as tmp:
        assert tmp.name == "v.mp4"  # the final name, in a temporary folder
        tmp.write_bytes(b"x")
    assert _siblings(tmp_path, "") == [".other.irp6-tmp-live", "out", "v.mp4"]


def test_the_sweep_touches_its_own_name_only_and_puts_back_an_output_moved_aside(tmp_path):
    """Names are compared as text, not as patterns: the output ``r*`` leaves the temporary
    folder of ``r1`` (a live command's) alone. A kill between the two renames of a
    replacement leaves the earlier output only in the replaced folder: the next command
    puts it back before anything else, so a failure of that command still leaves it."""
    live = tmp_path / ".r1.irp6-tmp-live"
    live.mkdir()
    with output_folder(str(tmp_path / "r*")) as tmp:
        (tmp / "a.txt").write_text("1")
    assert live.is_dir()
    aside = tmp_path / ".out.irp6-old-dead" / "out"
    aside.mkdir(parents=True)
    (aside / MARKER).write_text("irp6\n")
    (aside / "earlier.txt").write_text("keep")
    with pytest.raises(RuntimeError), output_folder(str(tmp_path / "out")):
        raise RuntimeError("the command fails")
    assert (tmp_path / "out" / "earlier.txt").read_text() == "keep"
    assert not (tmp_path / ".out.irp6-old-dead").exists()


def test_the_sweep_leaves_other_outputs_and_unlistable_folders_alone(tmp_path, monkeypatch):
    """Only mkdtemp's names of the output's own (no further dot) are swept: those of an
    output named ``x.irp6-tmp-y`` (its temporary and its lock) survive a command on ``x``.
    A file output never puts back a folder under its name. A folder one may write but not
    list is not swept, and the command goes on."""
    other = [".x.irp6-tmp-y.irp6-tmp-abc", ".x.irp6-tmp-y.irp6-lock"]
    for name in other:
        (tmp_path / name).mkdir()
    (tmp_path / ".v.mp4.irp6-old-dead" / "v.mp4").mkdir(parents=True)
    with output_folder(str(tmp_path / "x")) as tmp:
        (tmp / "a.txt").write_text("1")
    with output_file(str(tmp_path / "v.mp4")) as tmp:
        tmp.write_bytes(b"x")
    assert (tmp_path / "v.mp4").is_file() and all((tmp_path / n).is_dir() for n in other)
    assert not (tmp_path / ".v.mp4.irp6-old-dead").exists()

    def unlistable(path):
        raise PermissionError(13, "Permission denied", str(path))

    monkeypatch.setattr(os, "scandir", unlistable)
    with output_folder(str(tmp_path / "y")) as tmp:
        (tmp / "b.txt").write_text("2")
    assert (tmp_path / "y" / "b.txt").read_text() == "2"


def test_a_second_command_on_the_same_folder_is_refused_while_the_first_holds_it(tmp_path):
    """While one command holds a folder (or a file), a second is refused in one line and the
    first finishes unharmed; once released, the folder can be taken again."""
    out = tmp_path / "out"
    with output_folder(str(out)) as tmp:
        with pytest.raises(ParameterError, match="being written by another irp6 command"), output_folder(str(out)):
            pass
        (tmp / "x").write_text("1")
    assert (out / "x").read_text() == "1"
    with output_folder(str(out)):
        pass
    f = tmp_path / "t.json"
    with output_file(str(f), suffix=".json") as tmp:
        with pytest.raises(ParameterError, match="being written"), output_file(str(f), suffix=".json"):
            pass
        tmp.write_text("{}")
    assert f.read_text() == "{}" and sorted(p.name for p in tmp_path.iterdir()) == ["out", "t.json"]


def test_the_cli_refuses_a_held_folder_before_any_work(tmp_path, capsys):
    """``irp6 run`` on a folder another command holds: exit 2, one line, nothing simulated."""
    out = tmp_path / "out"
    with output_folder(str(out)):
        code = main(["run", "--controller", "ctc-pd", "--duration", "0.1", "--out", str(out)])
    captured = capsys.readouterr()
    assert code == 2 and "being written by another irp6 command" in captured.err and captured.out == ""


def _interrupted_runs(args_of, expected_of, out, delays, capsys):
    """Run ``main(args_of(i))`` with SIGINT or SIGTERM sent at ``delays[i]`` seconds; after
    each, ``out`` holds exactly one complete run's files (``expected_of``) and nothing else
    lies beside it. Returns the exit statuses."""
    rng = random.Random(0)
    active = {"on": False}
    outside = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)}  # pytest's (or a worker's)

    def fire(signum, frame):
        # Only while main's own handlers are installed, both of them: main installs and restores them one after
        # the other, and a SIGTERM while the worker's own handler (the default) is still in place ends the worker.
        if active["on"] and all(signal.getsignal(s) is not h for s, h in outside.items()):
            os.kill(os.getpid(), rng.choice([signal.SIGINT, signal.SIGTERM]))

    previous = signal.signal(signal.SIGALRM, fire)
    codes = []
    try:
        for i, delay in enumerate(delays):
            active["on"] = True
            signal.setitimer(signal.ITIMER_REAL, delay)
            try:
                code = main(args_of(i))
            finally:
                active["on"] = False
                signal.setitimer(signal.ITIMER_REAL, 0)
            capsys.readouterr()
            assert code in (0, 130, 143), code
            codes.append(code)
            files = sorted(str(p.relative_to(out)) for p in out.rglob("*") if p.is_file())
            assert files in [sorted(e) for e in expected_of], files
            assert _siblings(out.parent, out.name) == []
            for p in out.rglob("*.json"):
                json.loads(p.read_text())  # complete, not cut
    finally:
        signal.signal(signal.SIGALRM, previous)
    return codes


@pytest.mark.filterwarnings("ignore::pytest.PytestUnraisableExceptionWarning")
def test_ctrl_c_and_sigterm_during_a_run_leave_one_complete_result(tmp_path, capsys):
    """``irp6 run`` interrupted at random moments (simulating, writing): exit 130 or 143,
    the folder holds the previous run's files, whole; a run not interrupted replaced it."""
    out = tmp_path / "out"
    base = ["run", "--duration", "0.1", "--out", str(out)]
    # The MPC first, whole: its kernels are compiled (or loaded) in this process before any
    # interrupt, since a signal inside numba's compiler leaves that compilation unusable in the
    # process (a command then ends anyway; this test's process goes on).
    assert main([*base, "--controller", "mpc"]) == 0
    run_files = [MARKER, "metrics.json", "log.npz", "params.toml"]
    delays = [random.Random(1).uniform(0.0005, 0.08) for _ in range(12)]
    codes = _interrupted_runs(lambda i: [*base, "--controller", ("mpc", "ctc-pd")[i % 2]], [run_files], out, delays,
                              capsys)  # fmt: skip
    assert {130, 143} & set(codes)
    m = json.loads((out / "metrics.json").read_text())
    toml = (out / "params.toml").read_text()
    assert m["controller"] in ("mpc", "ctc-pd") and toml.startswith("# Parameter set")


# A signal that lands in a finalizer is reported by Python as "Exception ignored" and not
# raised: the case the recorded signal (irp6_mj.cli.outputs.interrupted) is there for.
@pytest.mark.filterwarnings("ignore::pytest.PytestUnraisableExceptionWarning")
def test_ctrl_c_and_sigterm_while_rendering_leave_no_partial_video(tmp_path, capsys):
    """``irp6 compare --video`` (tiny frames) interrupted at random moments of simulating,
    rendering and encoding (once with ``--plots``: the figures' second process at work): the
    folder is the previous complete output or the new one, no temporary mp4 anywhere, no
    child process left. Its videos/ is marked as irp6's (a later --video-dir may name it)."""
    out = tmp_path / "out"
    base = ["compare", "--duration", "0.1", "--video", "--width", "64", "--height", "64", "--out", str(out)]
    assert main(base) == 0
    videos = [f"videos/{n}.mp4" for n in ("ctc-pd", "mpc", "hybrid", "compare")] + [f"videos/{MARKER}"]
    plain = [MARKER, "compare.json", *videos]
    logs = plain + [f"{c}/{f}" for c in ("ctc-pd", "computed-torque", "mpc", "hybrid")
                    for f in ("metrics.json", "log.npz", "params.toml")]  # fmt: skip
    rng = random.Random(2)
    delays = [rng.uniform(0.05, 0.9) for _ in range(6)]
    figures = [f"{c}.png" for c in ("ctc-pd", "computed-torque", "mpc", "hybrid", "compare")]
    codes = _interrupted_runs(lambda i: base + (["--logs"] if i % 2 else []) + (["--plots"] if i == 3 else []),
                              [plain, logs, logs + figures], out, delays, capsys)  # fmt: skip
    assert {130, 143} & set(codes) and multiprocessing.active_children() == []


def test_a_resumable_folder_is_held_but_written_in_place(tmp_path):
    """held_folder (for resumable commands): what is there stays, a second holder is refused."""
    from irp6_mj.cli.outputs import held_folder

    out = tmp_path / "lb"
    with held_folder(str(out)) as path:
        (path / "saved.json").write_text("{}")
        with pytest.raises(ParameterError, match="being written"), held_folder(str(out)):
            pass
    with held_folder(str(out)) as path:
        assert (path / "saved.json").exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["lb"]


def test_a_reader_that_closed_standard_output_ends_the_command_silently_with_sigpipes_status():
    """``irp6 ... | head``: when the reader of standard output has gone, the command stops
    with 141 (128 + SIGPIPE, as a program the signal killed) and says nothing, rather than
    reporting the pipe as bad input (exit 2)."""
    import os
    import subprocess
    import sys

    read, write = os.pipe()
    os.close(read)  # the reader is gone before the command writes a byte
    try:
        out = subprocess.run([sys.executable, "-m", "irp6_mj.cli", "check-dynamics", "--samples", "2"], stdout=write,
                             stderr=subprocess.PIPE, text=True, timeout=120)  # fmt: skip
    finally:
        os.close(write)
    assert out.returncode == 141, out.stderr
    assert out.stderr == ""


def test_once_a_command_has_finished_a_signal_no_longer_changes_its_status():
    """The console script ignores SIGINT and SIGTERM once the command's ``main`` has
    returned (the interpreter's teardown): a late Ctrl-C cannot turn a finished command's
    status into 130. Seen from an exit handler, which runs in that teardown."""
    import subprocess
    import sys

    code = (
        "import atexit, signal, sys\n"
        "import irp6_mj.cli as cli\n"
        "cli.main = lambda argv=None: 0\n"
        "atexit.register(lambda: print([signal.getsignal(s) is signal.SIG_IGN for s in (signal.SIGINT, signal.SIGTERM)]))\n"
        "sys.argv = ['irp6']\n"
        "cli.console()\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "[True, True]"

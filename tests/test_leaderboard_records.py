"""The leaderboard's runs and records: resume, records that cannot lie, the fingerprint,
the pool that stops when asked, the outputs (JSON, markdown, CSV, figures) and the CLI."""

from __future__ import annotations

import csv
import hashlib
import json
import os
import signal
import subprocess
import sys
import time
from dataclasses import replace
from pathlib import Path

import pytest

from irp6_mj.cli import main
from irp6_mj.studies.leaderboard import (
    IRP6_TASKS,
    Entry,
    LeaderboardSpec,
    Setup,
    Task,
    available_cores,
    plan,
    run_leaderboard,
    write_outputs,
)
from irp6_mj.studies.leaderboard import records as lb_records
from irp6_mj.studies.leaderboard import tasks as lb_tasks
from irp6_mj.studies.leaderboard.records import make_record, tree_digest


def fake_execute_task(run):
    """A deterministic stand-in for a simulation (settle error from a digest of the run's
    specification, so the same whatever the code's fingerprint; the hybrid never settles,
    so it fails every task at nominal)."""
    h = int(hashlib.sha256(json.dumps(run.spec, sort_keys=True).encode()).hexdigest()[:8], 16) / 0xFFFFFFFF
    settle = 0.5 if run.controller == "hybrid" else (0.001 if run.setup == Setup() else 0.04 * h)
    summary = {"status": "ok", "qp_fallbacks": 0, "final_error_rad": settle, "settle_error_rad": settle,
               "limit_violation_rad": 0.0, "rms_error_rad": h}  # fmt: skip
    return make_record(run.key, run.spec, summary, 0.0)


TINY = LeaderboardSpec(levels=2, seeds=2, seeds_mixed=2, entries=(Entry("ctc-pd/paper", "ctc-pd", "paper"),
                       Entry("ctc-pd/again", "ctc-pd", "paper"), Entry("hybrid/paper", "hybrid", "paper")),
                       criteria=("payload", "q_noise", "delay"))  # fmt: skip


@pytest.fixture
def fake(monkeypatch):
    calls = []

    def counted(run):
        calls.append(run.key)
        return fake_execute_task(run)

    monkeypatch.setattr(lb_tasks, "execute_task", counted)
    return calls


def _write(tmp, spec=TINY):
    doc, rows, ex = run_leaderboard(spec, tmp, workers=1, progress=False)
    write_outputs(doc, rows, tmp)
    return doc, rows, ex


# ---------------------------------------------------------------- outputs
def test_outputs_nominal_once_merged_rows_csv_and_figures(tmp_path, fake):
    """leaderboard.json records the fingerprint, merges identical entries, lists a row that
    fails nominal with its clause, ranks it nowhere and runs none of its perturbed runs;
    the CSV has one row per run point."""
    doc, rows, ex = _write(tmp_path)
    data = json.loads((tmp_path / "leaderboard.json").read_text())
    assert data == json.loads(json.dumps(doc))
    assert data["fingerprint"] == lb_records.fingerprint() and set(data["fingerprint"]) == {"version", "source",
                                                                                           "model"}  # fmt: skip
    assert data["rows"]["ctc-pd/paper"]["aliases"] == ["ctc-pd/again"] and "ctc-pd/again" not in data["rows"]
    for task in data["leaderboard"]["tasks"]:
        assert data["nominal"][task]["hybrid/paper"]["failed"] == ["settled"]
        assert set(data["scores"][task]) == {"ctc-pd/paper"}
        cell = data["scores"][task]["ctc-pd/paper"]["payload"]
        assert {"score", "lo", "hi", "tolerance"} <= set(cell)
        assert [r["name"] for r in data["ranking"][task]] == ["ctc-pd/paper"]
    md = (tmp_path / "leaderboard.md").read_text()
    assert data["success_rule"] in md and "fails: settled (0.5 rad off the goal)" in md
    assert "ctc-pd/paper (= ctc-pd/again)" in md and md.count("### ") == 0 and "## Task `reach`" in md
    with open(tmp_path / "leaderboard.csv", newline="") as fh:
        table = list(csv.DictReader(fh))
    runs, points, _ = plan(TINY)
    perturbed_hybrid = [p for p in points if p["entry"] == "hybrid/paper" and p["criterion"] != "nominal"]
    assert len(table) == len(points) - len(perturbed_hybrid) == len(rows)
    assert not {runs[p["run"]].key for p in perturbed_hybrid} & set(fake) and ex["ran"] == len(fake)
    assert {r["arm"] for r in table} == {"irp6"} and {r["criterion"] for r in table} == {"nominal", "payload",
                                                                                       "q_noise", "delay"}  # fmt: skip
    hyb = [r for r in table if r["entry"] == "hybrid/paper"]
    assert {r["outcome"] for r in hyb} == {"settled"} and all(r["success"] == "False" for r in hyb)
    assert {r["criterion"] for r in hyb} == {"nominal"} and len(hyb) == len(IRP6_TASKS)
    assert {r["row"] for r in table if r["entry"] == "ctc-pd/again"} == {"ctc-pd/paper"}
    q = [r for r in table if r["criterion"] == "q_noise"]
    assert {r["seed"] for r in q} == {"0", "1"} and {r["seed"] for r in table if r["criterion"] == "payload"} == {""}
    for name in ("leaderboard.png", *(f"leaderboard-{t.name}.png" for t in IRP6_TASKS)):
        assert (tmp_path / name).read_bytes()[:4] == b"\x89PNG"


def test_levels_whose_runs_disagree_get_the_extra_seeds(tmp_path, fake):
    """A level of a random criterion whose first seeds disagree is run with seeds up to
    seeds_mixed; a level whose seeds agree keeps its first seeds; the score is the mean
    over levels of each level's share."""
    spec = replace(TINY, levels=3, seeds=2, seeds_mixed=5, entries=TINY.entries[:1], criteria=("q_noise",))
    doc, rows, _ = run_leaderboard(spec, tmp_path, workers=1, progress=False)
    by_level = {}
    for r in rows:
        if r["criterion"] == "q_noise":
            by_level.setdefault((r["task"], r["level"]), []).append((r["seed"], r["success"]))
    sizes = set()
    for got in by_level.values():
        first = [ok for seed, ok in got if seed < 2]
        mixed = any(first) and not all(first)
        assert sorted(seed for seed, _ in got) == list(range(5 if mixed else 2))
        sizes.add(len(got))
    assert sizes == {2, 5}  # the fake's digests give both kinds
    for task in doc["scores"]:
        shares = [
            sum(ok for _, ok in by_level[(task, lv)]) / len(by_level[(task, lv)]) for lv in doc["levels"]["q_noise"]
        ]
        assert doc["scores"][task]["ctc-pd/paper"]["q_noise"]["score"] == pytest.approx(100 * sum(shares) / 3, abs=0.05)


def test_readme_section_is_rendered_from_the_json(tmp_path, fake):
    from irp6_mj.studies.docs import SECTIONS, leaderboard_section, replace_section

    doc, _, _ = run_leaderboard(TINY, tmp_path, workers=1, progress=False)
    (tmp_path / "leaderboard").mkdir()
    (tmp_path / "leaderboard" / "leaderboard.json").write_text(json.dumps(doc))
    text = leaderboard_section(tmp_path)
    row = next(ln for ln in text.splitlines() if ln.startswith("| 1 | ctc-pd/paper"))
    assert f"| {doc['scores']['reach']['ctc-pd/paper']['overall']['score']:.0f}" in row
    assert "(videos/figures/leaderboard.png)" in text and doc["success_rule"] in text
    assert "[fast_reach](videos/figures/leaderboard-fast_reach.png)" in text
    assert SECTIONS["leaderboard"] is leaderboard_section
    readme = "a\n<!-- BEGIN leaderboard -->\nold\n<!-- END leaderboard -->\nb\n"
    assert "old" not in replace_section(readme, "leaderboard", text)


# ---------------------------------------------------------------- records that cannot lie
def _plant_nan(r):
    r["summary"]["rms_error_rad"] = float("nan")
    return json.dumps(r)


BAD_RECORDS = {
    "truncated": (lambda r: json.dumps(r)[:-40], "unreadable or truncated JSON"),
    "key": (lambda r: json.dumps({**r, "key": "0" * 32}), "key = '00000000"),
    "schema": (lambda r: json.dumps({**r, "schema": 1}), "schema = 1: expected 3"),
    "type": (lambda r: json.dumps({**r, "summary": {**r["summary"], "rms_error_rad": "garbage"}}),
             "summary.rms_error_rad = 'garbage': expected a number"),
    "status": (lambda r: json.dumps({**r, "summary": {**r["summary"], "status": 12345}}),
               "summary.status = 12345: expected one of"),
    "nan": (_plant_nan, "summary.rms_error_rad = nan: expected a finite number"),
    "range": (lambda r: json.dumps({**r, "summary": {**r["summary"], "settle_error_rad": -1.0}}),
              "summary.settle_error_rad = -1.0: expected a number in [0, inf]"),
    "fields": (lambda r: json.dumps({**r, "summary": {k: v for k, v in r["summary"].items() if k != "status"}}),
               "summary fields: missing ['status']"),
    "edited": (lambda r: json.dumps({**r, "summary": {**r["summary"], "settle_error_rad": 0.0}}),
               "digest does not match"),
    "spec": (lambda r: json.dumps({**r, "spec": {**r["spec"], "controller": "mpc"}}), "spec does not give the key"),
    "fingerprint": (lambda r: json.dumps({**r, "fingerprint": {**r["fingerprint"], "source": "x"}}),
                    "fingerprint or version differ"),
    "wall_time": (lambda r: json.dumps({**r, "wall_time_s": "slow"}), "wall_time_s = 'slow': expected"),
}  # fmt: skip


@pytest.mark.parametrize("kind", sorted(BAD_RECORDS))
def test_a_bad_record_is_named_on_stderr_and_run_again(kind, tmp_path, fake, capsys):
    """A planted bad record of each kind is named with what is wrong, run again (never used),
    and the leaderboard ends as if it had never been there."""
    clean, _, _ = run_leaderboard(TINY, tmp_path, workers=1, progress=False)
    runs, _, _ = plan(TINY)
    victim = next(r for r in runs if r.controller == "ctc-pd" and r.setup != Setup())
    path = tmp_path / "runs" / f"{victim.key}.json"
    plant, message = BAD_RECORDS[kind]
    path.write_text(plant(json.loads(path.read_text())))
    fake.clear()
    capsys.readouterr()
    again, _, ex = run_leaderboard(TINY, tmp_path, workers=1, progress=False)
    err = capsys.readouterr().err
    assert fake == [victim.key] and ex["ran"] == 1
    assert f"bad record {path}" in err and message in err and err.count("\n") == 1
    assert again == clean
    assert lb_records.check_record(json.loads(path.read_text()), victim.key, victim.spec) is None


def test_a_fingerprint_change_reruns_every_run(tmp_path, fake, monkeypatch, capsys):
    """Records of other code (another source fingerprint) are never used: every run is run
    again, and leaderboard.json records the fingerprint it was made with."""
    run_leaderboard(TINY, tmp_path, workers=1, progress=False)
    n = len(fake)
    other = {**lb_records.fingerprint(), "source": "f" * 64}
    monkeypatch.setattr(lb_records, "fingerprint", lambda: other)
    doc, _, ex = run_leaderboard(TINY, tmp_path, workers=1, progress=False)
    assert ex["ran"] == ex["runs"] == n and len(fake) == 2 * n
    assert doc["fingerprint"] == other
    assert f"{n} records in {tmp_path / 'runs'} belong to no planned run" in capsys.readouterr().err


def test_tree_digest_changes_with_any_source_file(tmp_path):
    (tmp_path / "a.py").write_text("x = 1\n")
    (tmp_path / "sub").mkdir()
    (tmp_path / "sub" / "b.json").write_text("{}")
    d0 = tree_digest(tmp_path, ("*.py", "*.json"))
    assert tree_digest(tmp_path, ("*.py", "*.json")) == d0
    (tmp_path / "sub" / "b.json").write_text("{ }")
    d1 = tree_digest(tmp_path, ("*.py", "*.json"))
    (tmp_path / "sub" / "b.json").rename(tmp_path / "b.json")
    assert len({d0, d1, tree_digest(tmp_path, ("*.py", "*.json"))}) == 3
    (tmp_path / "notes.txt").write_text("ignored")
    assert tree_digest(tmp_path, ("*.py", "*.json")) == tree_digest(tmp_path, ("*.json", "*.py"))


def test_an_interrupted_sweep_keeps_whole_records_and_resumes_to_the_same_document(tmp_path, monkeypatch):
    monkeypatch.setattr(lb_tasks, "execute_task", fake_execute_task)
    full, _, _ = run_leaderboard(TINY, tmp_path / "full", workers=1, progress=False)
    calls = []

    def interrupted(run):
        if len(calls) == 7:
            raise KeyboardInterrupt
        calls.append(run.key)
        return fake_execute_task(run)

    monkeypatch.setattr(lb_tasks, "execute_task", interrupted)
    with pytest.raises(KeyboardInterrupt):
        run_leaderboard(TINY, tmp_path / "part", workers=1, progress=False)
    saved = sorted(p.stem for p in (tmp_path / "part" / "runs").glob("*.json"))
    assert saved == sorted(calls) and not list((tmp_path / "part").rglob("*.tmp*"))
    rerun = []
    monkeypatch.setattr(lb_tasks, "execute_task", lambda r: rerun.append(r.key) or fake_execute_task(r))
    part, _, _ = run_leaderboard(TINY, tmp_path / "part", workers=1, progress=False)
    assert not set(rerun) & set(calls) and part == full


# ---------------------------------------------------------------- the CLI and the pool
@pytest.mark.parametrize(
    "argv, message",
    [
        (["--workers", "-1"], "workers = -1 is outside"),
        (["--workers", "0"], "workers = 0 is outside"),
        (["--workers", "1000"], f"workers = 1000 is more than this machine's {available_cores()} cores"),
        (["--workers", "two"], "invalid int value"),
        (["--seeds", "0"], "expected a positive integer, got '0'"),
        (["--levels", "x"], "expected a positive integer, got 'x'"),
        (["--backend", "mpi"], "invalid choice"),
        (["--address", "auto"], "only used with backend 'ray'"),
        (["--out", "FILE"], "is a file; expected a folder"),
        (["--out", "FILE/sub"], "is not a writable folder"),
        (["--out", "MINE"], "holds files irp6 did not write"),
    ],
)
def test_bad_input_one_line_exit_2_nothing_written(argv, message, tmp_path, capsys, monkeypatch):
    def must_not_run(run):
        raise AssertionError("a simulation started")

    monkeypatch.setattr(lb_tasks, "execute_task", must_not_run)
    (tmp_path / "FILE").write_text("x")
    (tmp_path / "MINE").mkdir()  # a folder of the user's own files
    (tmp_path / "MINE" / "notes.txt").write_text("mine")
    argv = [str(tmp_path / a) if a.startswith(("FILE", "MINE")) else a for a in argv]
    out = [] if "--out" in argv else ["--out", str(tmp_path / "o")]
    try:
        rc = main(["leaderboard", "--quick", *argv, *out])
    except SystemExit as exc:  # argparse's own errors (a non-integer, an unknown choice)
        rc = exc.code
    assert rc == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and message in err and "Traceback" not in err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["FILE", "MINE"] and (tmp_path / "FILE").read_text() == "x"
    assert [p.name for p in (tmp_path / "MINE").iterdir()] == ["notes.txt"]  # nothing written beside the user's file


SHORT = Task("short", "irp6", IRP6_TASKS[0].q_start, tuple(x + 0.05 for x in IRP6_TASKS[0].q_start), 0.3, 0.9)
"""A move small and short enough for tests that run real simulations (both controllers pass it at nominal)."""
SMALL = replace(TINY, tasks=(SHORT,), entries=(Entry("ctc-pd/paper", "ctc-pd", "paper"),
                Entry("mpc/paper", "mpc", "paper")), criteria=("payload", "delay", "torque_noise"))  # fmt: skip


@pytest.mark.slow  # seconds of runs; CI runs it, -m 'not slow' skips it
def test_pool_and_serial_give_the_same_leaderboard(tmp_path):
    serial, rows1, ex1 = run_leaderboard(SMALL, tmp_path / "serial", workers=1, progress=False)
    pooled, rows2, ex2 = run_leaderboard(SMALL, tmp_path / "pool", workers=2, progress=False)
    assert ex1["ran"] == ex2["ran"] == 2 * 9  # per controller: nominal, 2 payloads, 2 delays, 2 x 2 noise seeds
    assert serial == pooled and rows1 == rows2
    assert len({json.dumps([r["rms_error_rad"] for r in rows1])}) == 1 and len({r["rms_error_rad"] for r in rows1}) > 2


def _live_members(pgid: int) -> list[int]:
    """Processes of the group ``pgid`` that are not zombies (Linux's /proc)."""
    out = []
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(fields[2]) == pgid and fields[0] != "Z":
            out.append(int(stat.parent.name))
    return out


_SWEEP = """
import sys
from dataclasses import replace
from irp6_mj.cli.common import signals_raise
from irp6_mj.studies.leaderboard import IRP6_TASKS, LeaderboardSpec, Entry, Task, run_leaderboard
start = IRP6_TASKS[0].q_start
task = Task("short", "irp6", start, tuple(x + 0.05 for x in start), 0.3, 2.0)
spec = LeaderboardSpec(tasks=(task,), levels=30, seeds=30, seeds_mixed=30, entries=(Entry("ctc-pd/paper", "ctc-pd", "paper"),),
                       criteria=("q_noise",))
with signals_raise():
    run_leaderboard(spec, sys.argv[1], workers=2, progress=False)
"""


@pytest.mark.slow  # seconds: the workers start, run, and are stopped
@pytest.mark.parametrize("how", ["sigterm", "ctrl-c"])
def test_sigterm_or_ctrl_c_stops_the_pool_within_5_s_keeping_whole_records(how, tmp_path):
    """SIGTERM to the sweep, or Ctrl-C (SIGINT to its whole process group, as a terminal sends
    it) mid-sweep: it exits within 5 s, no worker is left, every record written is whole
    and checks, and no temporary file remains."""
    out = tmp_path / "lb"
    proc = subprocess.Popen([sys.executable, "-c", _SWEEP, str(out)], stderr=subprocess.PIPE, text=True,
                            start_new_session=True)  # fmt: skip
    try:
        deadline = time.monotonic() + 120
        while len([f for f in (out / "runs").glob("*.json") if not f.name.startswith(".")]) < 3:  # not a temporary
            assert proc.poll() is None and time.monotonic() < deadline, "the sweep never got going"
            time.sleep(0.05)
        t0 = time.monotonic()
        if how == "sigterm":
            proc.send_signal(signal.SIGTERM)
        else:
            os.killpg(proc.pid, signal.SIGINT)
        proc.wait(timeout=10)
        stopped = time.monotonic() - t0
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    assert stopped < 5.0 and proc.returncode != 0
    assert ("Terminated" if how == "sigterm" else "KeyboardInterrupt") in proc.stderr.read()
    while _live_members(proc.pid) and time.monotonic() - t0 < 5.0:  # a worker may still be on its way out
        time.sleep(0.05)
    assert _live_members(proc.pid) == []  # within 5 s no worker of the sweep is left (a zombie waits for init)
    runs, _, _ = plan(LeaderboardSpec(tasks=(replace(SHORT, duration_s=2.0),), levels=30, seeds=30, seeds_mixed=30,
                                      entries=(Entry("ctc-pd/paper", "ctc-pd", "paper"),), criteria=("q_noise",)))  # fmt: skip
    spec_of = {r.key: r.spec for r in runs}
    files = list((out / "runs").iterdir())
    assert 3 <= len(files) < len(runs) and not [f for f in files if f.suffix != ".json" or ".tmp" in f.name]
    for f in files:
        assert lb_records.check_record(json.loads(f.read_text()), f.stem, spec_of[f.stem]) is None


class _DiesWhenUnpickled:
    """A "run" that kills the worker process that unpickles it (exit status 3)."""

    def __reduce__(self):
        return (os._exit, (3,))


@pytest.mark.slow  # a second: two workers start
def test_a_worker_that_dies_stops_the_sweep_with_one_error_not_a_hang():
    """A dead worker is noticed and named (its run would otherwise never come back)."""
    from irp6_mj.studies.leaderboard.pool import WorkerError, run_all

    t0 = time.monotonic()
    with pytest.raises(WorkerError, match=r"a worker process died \(exit status 3\)"):
        run_all([_DiesWhenUnpickled(), _DiesWhenUnpickled()], lambda record: None, workers=2, progress=False)
    assert time.monotonic() - t0 < 30


@pytest.mark.slow
def test_ray_gives_the_same_leaderboard_as_the_pool(tmp_path):
    ray = pytest.importorskip("ray", reason="ray is not installed (optional extra: pip install -e '.[ray]')")
    small = replace(SMALL, criteria=("payload",))
    on_ray, _, _ = run_leaderboard(small, tmp_path / "ray", backend="ray", workers=2, progress=False)
    pooled, _, _ = run_leaderboard(small, tmp_path / "pool", workers=2, progress=False)
    assert not ray.is_initialized()
    assert on_ray == pooled

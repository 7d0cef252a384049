"""Run records that prove where they came from, and refuse to be used when they do not check.

Every run's record (``DIR/runs/<key>.json``) carries:

* ``key``: a content key, the SHA-256 of the run's full specification (arm, task,
  controller and every parameter it ran with, the perturbations) together with the
  package version and :func:`fingerprint` (the package source and the model files), so
  a run of other code, or of another run, never has the key a plan looks for;
* ``schema``: :data:`SCHEMA`, the record's layout;
* ``spec``, ``version`` and ``fingerprint``: what the key was made from;
* ``summary``: the figures the success rule reads (:data:`SUMMARY_FIELDS`), and
  ``digest``, the SHA-256 of the key and the summary, so a record edited afterwards (or
  cut short) does not check.

:func:`check_record` says what is wrong with a record (its key, schema, types, finiteness,
ranges, digest), :func:`load_records` reads the planned records, naming every bad one on
stderr (it is run again, never used), :func:`save_record` writes one atomically (a
record is whole or absent).
"""

from __future__ import annotations

import hashlib
import json
import math
import sys
from functools import lru_cache
from pathlib import Path
from typing import Any

SCHEMA = 3
"""Layout of a run record."""

STATUSES = ("ok", "diverged", "error")
"""A run's possible ``status``."""

SUMMARY_FIELDS: dict[str, tuple[float, float]] = {
    "final_error_rad": (0.0, math.inf),
    "settle_error_rad": (0.0, math.inf),
    "limit_violation_rad": (0.0, math.inf),
    "rms_error_rad": (0.0, math.inf),
}
"""The summary's errors [rad] and their allowed range (``None``: not finite, a failure)."""


def _canonical(obj: Any) -> bytes:
    return json.dumps(obj, sort_keys=True, separators=(",", ":"), allow_nan=False).encode()


def tree_digest(root: Path, patterns: tuple[str, ...]) -> str:
    """SHA-256 (hex) of the files under ``root`` matching ``patterns`` (their relative paths
    and contents, in sorted order; ``__pycache__`` left out)."""
    h = hashlib.sha256()
    files = sorted({p for pat in patterns for p in root.rglob(pat) if "__pycache__" not in p.parts})
    for p in files:
        h.update(str(p.relative_to(root)).encode() + b"\0" + p.read_bytes() + b"\0")
    return h.hexdigest()


@lru_cache(maxsize=1)
def fingerprint() -> dict[str, str]:
    """``{"version", "source", "model"}``: the package version, :func:`tree_digest` of the
    package's source (``*.py``, ``*.json``) and of the model files (``*.xml``)."""
    import irp6_mj
    from irp6_mj.model.mjcf import MODEL_DIR

    package = Path(irp6_mj.__file__).resolve().parent
    return {"version": irp6_mj.__version__, "source": tree_digest(package, ("*.py", "*.json")),
            "model": tree_digest(MODEL_DIR, ("*.xml",))}  # fmt: skip


def content_key(spec: dict[str, Any], prints: dict[str, str] | None = None) -> str:
    """The run's content key: SHA-256 (hex, 32 digits) of ``spec`` and the fingerprint."""
    prints = fingerprint() if prints is None else prints
    return hashlib.sha256(_canonical({"spec": spec, "fingerprint": prints})).hexdigest()[:32]


def summary_digest(key: str, summary: dict[str, Any]) -> str:
    """SHA-256 (hex) of ``key`` and ``summary`` (canonical JSON)."""
    return hashlib.sha256(key.encode() + b"\0" + _canonical(summary)).hexdigest()


def make_record(key: str, spec: dict[str, Any], summary: dict[str, Any], wall_time_s: float) -> dict[str, Any]:
    """A run's record (``wall_time_s`` [s] is kept for timing, outside the digest)."""
    prints = fingerprint()
    return {"schema": SCHEMA, "key": key, "version": prints["version"], "fingerprint": prints, "spec": spec,
            "summary": summary, "digest": summary_digest(key, summary), "wall_time_s": wall_time_s}  # fmt: skip


def _number_problem(name: str, value: Any, lo: float, hi: float) -> str | None:
    if value is None:
        return None
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return f"summary.{name} = {value!r}: expected a number or null"
    if not math.isfinite(value):
        return f"summary.{name} = {value!r}: expected a finite number"
    if not lo <= value <= hi:
        return f"summary.{name} = {value!r}: expected a number in [{lo:g}, {hi:g}]"
    return None


def check_summary(summary: Any) -> str | None:
    """What is wrong with a run summary (``None``: nothing)."""
    if not isinstance(summary, dict):
        return f"summary = {summary!r}: expected an object"
    expected = {"status", "qp_fallbacks", *SUMMARY_FIELDS}
    missing, extra = expected - set(summary), set(summary) - expected - {"error", "diverged_reason"}
    if missing or extra:
        return f"summary fields: missing {sorted(missing)}, unexpected {sorted(extra)}"
    if summary["status"] not in STATUSES:
        return f"summary.status = {summary['status']!r}: expected one of {list(STATUSES)}"
    n = summary["qp_fallbacks"]
    if isinstance(n, bool) or not isinstance(n, int) or n < 0:
        return f"summary.qp_fallbacks = {n!r}: expected an integer >= 0"
    for name, (lo, hi) in SUMMARY_FIELDS.items():
        problem = _number_problem(name, summary[name], lo, hi)
        if problem:
            return problem
    if summary["status"] == "ok" and any(summary[name] is None for name in SUMMARY_FIELDS):
        return "summary: status ok with a missing (non-finite) error; expected finite errors"
    for name in ("error", "diverged_reason"):
        if name in summary and not isinstance(summary[name], str):
            return f"summary.{name} = {summary[name]!r}: expected a string"
    return None


def check_record(record: Any, key: str, spec: dict[str, Any]) -> str | None:
    """What is wrong with ``record`` as the record of the run ``key`` of ``spec`` (``None``: nothing)."""
    if not isinstance(record, dict):
        return f"expected a JSON object, got {type(record).__name__}"
    if record.get("schema") != SCHEMA:
        return f"schema = {record.get('schema')!r}: expected {SCHEMA}"
    if record.get("key") != key:
        return f"key = {record.get('key')!r}: expected {key!r} (the file's name)"
    if record.get("fingerprint") != fingerprint() or record.get("version") != fingerprint()["version"]:
        return "fingerprint or version differ from this package's"
    if record.get("spec") != json.loads(json.dumps(spec)) or content_key(record["spec"], record["fingerprint"]) != key:
        return "spec does not give the key: expected the planned run's specification"
    problem = check_summary(record.get("summary"))
    if problem:
        return problem
    if record.get("digest") != summary_digest(key, record["summary"]):
        return "digest does not match the key and summary (edited after it was written)"
    wall = record.get("wall_time_s")
    if isinstance(wall, bool) or not isinstance(wall, (int, float)) or not (math.isfinite(wall) and wall >= 0):
        return f"wall_time_s = {wall!r}: expected a finite number of seconds >= 0"
    return None


def load_records(runs_dir: Path, planned: dict[str, dict[str, Any]], warn=None) -> dict[str, dict[str, Any]]:
    """The good records in ``runs_dir`` of the ``planned`` runs (key -> spec).

    Every bad record (unreadable or truncated JSON, or one :func:`check_record` rejects)
    is named on stderr (or passed to ``warn``) with what is wrong, and left out, so it is
    run again; its file is overwritten when the run finishes. Records of runs not planned
    (other code, whose keys differ) are counted in one line and left alone.
    """

    def say(line: str) -> None:
        (warn or (lambda s: print(s, file=sys.stderr, flush=True)))(line)

    out = {}
    for key, spec in planned.items():
        path = runs_dir / f"{key}.json"
        if not path.is_file():
            continue
        try:
            record = json.loads(path.read_text())
        except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
            say(f"leaderboard: bad record {path}: unreadable or truncated JSON ({exc}); running it again")
            continue
        problem = check_record(record, key, spec)
        if problem:
            say(f"leaderboard: bad record {path}: {problem}; running it again")
            continue
        out[key] = record
    if runs_dir.is_dir():
        other = sum(1 for p in runs_dir.glob("*.json") if p.stem not in planned)
        if other:
            say(f"leaderboard: {other} records in {runs_dir} belong to no planned run (other code, model or "
                "specification); ignored")  # fmt: skip
    return out


def save_record(runs_dir: Path, record: dict[str, Any]) -> None:
    """Write ``record`` as ``runs_dir/<key>.json`` atomically (whole or not at all)."""
    from irp6_mj.io import write_text

    text = json.dumps(record, allow_nan=False)
    write_text(runs_dir / f"{record['key']}.json", text + "\n")

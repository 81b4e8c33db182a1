"""A job's files in the shared data directory `D`, and how the spec and the outcome are read and written.

    D/jobs/<id>/spec.json       the validated, defaults-filled spec: the API writes it at submission
    D/jobs/<id>/outcome.json    the terminal outcome, written once and last, by the worker that ends
                                the job or by the API for a job no worker will end; the first wins
    D/jobs/<id>/checkpoint.h5   the running job's saved state (worker)
    D/jobs/<id>/deliveries      how many times a worker started the job (worker)
    D/jobs/<id>/trace.jsonl     every progress report of the run, appended (worker; contract.progress)
    D/results/<id>.h5           the result file (worker), kept only beside a `succeeded` outcome

An outcome is a JSON object: `status` (one of `contract.states.TERMINAL`), `summary` (the result
summary, or null), `error` (text, or null), `attempt` (the delivery that ended the job),
`finished` (ISO 8601, UTC), and whatever the writer adds (`resumed`, `written_by`, ...). Its JSON is
plain (`jsonable`): NaN and infinities are null, so every JSON reader can load it.
"""

from __future__ import annotations

import json
import math
import re
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

from contract.atomic import atomic_write
from contract.states import FAILED, TERMINAL

#: A job id is a plain name, checked before it becomes a path: no message or request can point
#: outside the data directory.
JOB_ID_RE = re.compile(r"[A-Za-z0-9][A-Za-z0-9_-]{0,127}")


class BadJobId(ValueError):
    """A job id that is not a plain name: never turned into a path."""


@dataclass(frozen=True)
class JobFiles:
    """The paths of one job's files (the layout of the module docstring); build it with `JobFiles.of`."""

    dir: Path
    spec: Path
    outcome: Path
    checkpoint: Path
    deliveries: Path
    result: Path
    trace: Path

    @classmethod
    def of(cls, data: Path, job_id: str) -> JobFiles:
        """The files of job `job_id` under the data directory `data`; BadJobId for an id that is not
        a plain name."""
        if not isinstance(job_id, str) or not JOB_ID_RE.fullmatch(job_id):
            raise BadJobId(f"invalid job id {job_id!r}")
        d = Path(data) / "jobs" / job_id
        return cls(dir=d, spec=d / "spec.json", outcome=d / "outcome.json", checkpoint=d / "checkpoint.h5",
                   deliveries=d / "deliveries", result=Path(data) / "results" / f"{job_id}.h5",
                   trace=d / "trace.jsonl")


def jsonable(value: Any) -> Any:
    """Plain JSON: numpy scalars and arrays to Python, NaN and infinities to null, other objects to text."""
    if isinstance(value, dict):
        return {str(k): jsonable(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [jsonable(v) for v in value]
    if hasattr(value, "tolist") and not isinstance(value, str | bytes):
        return jsonable(value.tolist())
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, bool | int | float | str) or value is None:
        return value
    return str(value)


def write_spec(path: Path, spec: dict[str, Any]) -> None:
    """The spec file (replaced if present: a spec is written once, at submission)."""
    atomic_write(path, json.dumps(spec, sort_keys=True, indent=1, allow_nan=False))


def read_spec(path: Path) -> Any:
    return json.loads(path.read_text(encoding="utf-8"))


def write_outcome(path: Path, status: str, *, summary: dict[str, Any] | None = None, error: str | None = None,
                  attempt: int, finished: datetime | None = None, **extra: Any) -> dict[str, Any] | None:
    """Write the job's terminal outcome unless one is there already (the first writer wins: a job ends
    once). Returns the outcome written, or None when another writer decided first."""
    if status not in TERMINAL:
        raise ValueError(f"an outcome's status is one of {TERMINAL}, not {status!r}")
    outcome = {"status": status, "summary": None if summary is None else jsonable(summary), "error": error,
               "attempt": int(attempt),
               "finished": (finished or datetime.now(UTC)).isoformat(timespec="seconds"), **jsonable(extra)}
    written = atomic_write(path, json.dumps(outcome, allow_nan=False, indent=1), replace=False)
    return outcome if written else None


def read_deliveries(path: Path) -> int:
    """How many times a worker started the job (0 before the first start or for an unreadable file)."""
    try:
        return int(path.read_text().strip() or 0)
    except (FileNotFoundError, NotADirectoryError, ValueError):
        return 0


def bump_deliveries(path: Path) -> int:
    """Count one more start of the job (the caller holds the job lock); the new count."""
    n = read_deliveries(path) + 1
    atomic_write(path, f"{n}\n")
    return n


def read_outcome(path: Path) -> dict[str, Any] | None:
    """The job's outcome, or None while none is written.

    A file that is not a JSON object with a terminal status reads as a `failed` outcome that says so:
    the file is written whole (`atomic_write`), so such a file is a broken writer, never a write in
    progress, and the API and the workers must agree that the job is over. Other read errors
    (permissions, a failing disk) are raised."""
    try:
        raw = path.read_bytes()
    except (FileNotFoundError, NotADirectoryError):
        return None
    try:
        outcome = json.loads(raw.decode("utf-8"))
    except ValueError:  # UnicodeDecodeError included
        return {"status": FAILED, "summary": None, "error": f"unreadable outcome file {path.name}"}
    if not isinstance(outcome, dict):
        return {"status": FAILED, "summary": None, "error": "outcome file is not a JSON object"}
    if outcome.get("status") not in TERMINAL:
        return {**outcome, "status": FAILED, "summary": None,
                "error": f"worker reported an unknown outcome status {outcome.get('status')!r}"}
    return outcome
